// Path cost over the ground map (docs/design.md §6): one Dijkstra from the robot's cell gives the cost
// of reaching every cell of C_free, so every candidate view is costed by one lookup.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include <surfront/planner/ground_map.h>

namespace surfront {

// The cost of the shortest path from one cell to every cell of a ground map's C_free, and the paths.
// It keeps a pointer to the ground map, which must outlive it and stay where it is. Immutable once
// built.
class PathCostField {
 public:
  // A field over no map: nothing is reachable.
  PathCostField() = default;
  // Dijkstra, 8-connected over the cells in C_free (ground.inCFree(., radius_m)), edge costs res and
  // sqrt(2) res, from `start` (a cell of the grid; it need not be in C_free itself, so a robot parked
  // a little too close to a wall can still leave). Diagonal moves need both side cells in C_free, so a
  // path never cuts an obstacle's corner. Ties in the queue go to the lower cell index: the parents, and
  // so the extracted paths, are deterministic. A start outside the grid reaches nothing.
  PathCostField(const GroundMap& ground, const Eigen::Vector2i& start, double radius_m);

  // Whether the cell is reachable from the start (a finite cost).
  [[nodiscard]] bool reachable(int cx, int cy) const;
  // Metres; +infinity when unreachable or outside the grid.
  [[nodiscard]] double cost(int cx, int cy) const;
  // Cell centres from the start to (cx, cy), both included; empty when unreachable.
  [[nodiscard]] std::vector<Eigen::Vector2d> path(int cx, int cy) const;
  // The start cell.
  [[nodiscard]] const Eigen::Vector2i& start() const { return start_; }
  // Every cell's cost, by GroundMap::linear().
  [[nodiscard]] const std::vector<double>& costs() const { return cost_; }

 private:
  const GroundMap* ground_ = nullptr;
  Eigen::Vector2i start_ = Eigen::Vector2i::Zero();
  std::vector<double> cost_;
  std::vector<std::int32_t> parent_;  // linear index of the predecessor; -1 at the start / unreached
};

// The path costs between every pair of `cells`, for a tour over them (planner/tour.h): the n x n
// row-major matrix whose entry i * n + j is PathCostField(ground, cells[i], radius_m).cost(cells[j]),
// metres, +infinity where unreachable; the diagonal is 0. Like the field's, a row's start need not be in
// C_free (it can leave a cell no path enters, so the matrix is then asymmetric) and a row whose start is
// outside the grid is +infinity off the diagonal. One Dijkstra per row, the rows in parallel when
// `threaded`; the same matrix for any thread count.
[[nodiscard]] std::vector<double> pathCostMatrix(const GroundMap& ground, std::span<const Eigen::Vector2i> cells,
                                                 double radius_m, bool threaded = true);

}  // namespace surfront
