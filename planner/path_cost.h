// Path cost over the ground map (DESIGN.md §6): one Dijkstra from the robot's cell gives the cost of
// reaching every cell of C_free, so every candidate view is costed by one lookup.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include <surfront/planner/ground_map.h>

namespace surfront {

class PathCostField {
 public:
  PathCostField() = default;
  // Dijkstra, 8-connected over the cells in C_free (ground.inCFree(., radius_m)), edge costs res and
  // sqrt(2) res, from `start` (a cell of the grid; it need not be in C_free itself, so a robot parked
  // a little too close to a wall can still leave). Diagonal moves need both side cells in C_free, so a
  // path never cuts an obstacle's corner. Ties in the queue go to the lower cell index: the parents, and
  // so the extracted paths, are deterministic.
  PathCostField(const GroundMap& ground, const Eigen::Vector2i& start, double radius_m);

  [[nodiscard]] bool reachable(int cx, int cy) const;
  // Metres; +infinity when unreachable or outside the grid.
  [[nodiscard]] double cost(int cx, int cy) const;
  // Cell centres from the start to (cx, cy), both included; empty when unreachable.
  [[nodiscard]] std::vector<Eigen::Vector2d> path(int cx, int cy) const;
  [[nodiscard]] const Eigen::Vector2i& start() const { return start_; }
  [[nodiscard]] const std::vector<double>& costs() const { return cost_; }

 private:
  const GroundMap* ground_ = nullptr;
  Eigen::Vector2i start_ = Eigen::Vector2i::Zero();
  std::vector<double> cost_;
  std::vector<std::int32_t> parent_;  // linear index of the predecessor; -1 at the start / unreached
};

}  // namespace surfront
