// Path cost over the ground map (docs/design.md §6): one Dijkstra from the robot's cell gives the cost
// of reaching every cell of C_free, so every candidate view is costed by one lookup.
#pragma once

#include <cstdint>
#include <limits>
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

}  // namespace surfront
