// A global visit order for the planner's tour mode (docs/design.md §6): the frontier targets are
// grouped into clusters (clusterPoints) and the clusters ordered by an open tour from the robot over
// path costs on the ground map (solveOpenTour, on pathCostMatrix's costs), as FUEL and TARE do.
#pragma once

#include <span>
#include <vector>

#include <Eigen/Core>

namespace surfront {

// Limits of solveOpenTour's improvement.
struct TourOptions {
  // Improvement passes at most (each pass one sweep of 2-opt moves, then one of Or-opt moves); 0
  // keeps the greedy order.
  int max_passes = 50;
};

// An open tour from the robot over n sites.
struct TourResult {
  // Sites 0..n-1 in visiting order: the `reachable` sites first, then the unreachable ones in index
  // order.
  std::vector<int> order;
  // The sum of the legs from the robot through the first `reachable` sites of `order`; the legs into
  // and between the unreachable sites are not counted. +infinity only when the matrix is not closed
  // under shortest paths (a leg can be +infinity while a detour through other sites is finite) and the
  // order found still takes an infinite leg.
  double cost = 0;
  // The same for the greedy nearest-neighbour order the improvement started from; cost <= greedy_cost.
  double greedy_cost = 0;
  // How many sites some chain of finite legs leads to from the robot.
  int reachable = 0;
};

// The shortest open path the local search finds from node 0 (the robot) through sites 1..n, ending
// anywhere. `cost` is the (n + 1) x (n + 1) row-major matrix, cost[i * (n + 1) + j] from node i to node
// j; it may be asymmetric (turning time added by the caller), +infinity means no path, and the diagonal
// is ignored. A site that no chain of finite legs reaches from node 0 is unreachable: those go last, in
// index order, and do not count in the cost (TourResult).
//
// The reachable sites start in greedy nearest-neighbour order (from the last site visited the cheapest
// leg; ties to the lower index), then improve by 2-opt (reverse a run of the order; each leg of the
// reversed run costed in its new direction) and Or-opt (move a run of 1 to 3 consecutive sites to
// another place, in either direction), each move taken only when it lowers the cost by more than a
// relative 1e-9 of the tour, until a pass finds none or options.max_passes passes have run. An infinite
// leg counts more than any finite sum, so the search first removes infinite legs. Deterministic (fixed
// scan order, no random numbers), never worse than the greedy order, O(n) memory beside the matrix and
// O(n^2) time per pass.
//
// Throws ParameterError naming the argument: n < 0, options.max_passes < 0, cost.size() != (n + 1)^2,
// an entry that is NaN or negative.
[[nodiscard]] TourResult solveOpenTour(std::span<const double> cost, int n, const TourOptions& options = {});

// Greedy clustering of points: in index order, each point not yet in a cluster starts a new one, which
// takes every point not yet in a cluster whose distance from it is at most radius_m (squared distances
// compared, as a scan over every point would). Returns each point's cluster id; ids run 0..k-1 in the
// order the clusters were started, so point 0 is in cluster 0. A uniform hash grid (TargetGrid) finds
// each seed's neighbours, so the time grows with the points near each seed rather than with n^2.
// Throws ParameterError for radius_m NaN or <= 0 (+infinity puts every point in one cluster) and for a
// point with a coordinate that is not finite.
[[nodiscard]] std::vector<int> clusterPoints(std::span<const Eigen::Vector3d> points, double radius_m);

}  // namespace surfront
