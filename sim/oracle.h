// A clairvoyant reference for exploration missions (docs/design.md §7): knowing the world and its
// observable surface, it picks sensor poses greedily by the observable voxels they newly see until a
// goal coverage is reached, and orders them into a short open tour from the robot's start. Driven by
// the same robot, speeds and path planner as a mission, the tour gives the distance to coverage of the
// exploring methods a scale.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/world.h>

namespace surfront {

// How the oracle samples sensor poses and when it stops choosing them.
struct OracleParams {
  double coverage_goal = 0.95;       // fraction of truth.observable() the chosen views must see
  double position_spacing_m = 0.25;  // grid of candidate sensor positions (multiples of it in x and y)
  int yaws = 12;                     // candidate yaws per position, evenly spaced from 0
  int pixel_stride = 2;              // every pixel_stride-th pixel row and column of the sensor is cast

  // Throws ParameterError naming the field for a value out of range.
  void validate() const;
};

// One chosen sensor pose.
struct OracleView {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
  double yaw_rad = 0.0;
  std::size_t new_voxels = 0;  // observable voxels it saw that the views chosen before it had not
};

// The oracle's answer: the views in visiting order and what they are predicted to achieve.
struct OraclePlan {
  std::vector<OracleView> views;          // in visiting order
  std::vector<std::size_t> greedy_order;  // views[greedy_order[k]] is the k-th view the cover chose
  // Fraction of truth.observable() the chosen views see, by the oracle's own sensor model.
  double predicted_coverage = 0.0;
  std::size_t candidates = 0;  // poses evaluated (positions times yaws)
  // Sum of the path lengths start -> views[0] -> views[1] -> ... (oraclePath's lengths).
  double tour_length_m = 0.0;
};

// Chooses and orders the views of a clairvoyant mission.
//
// Candidate positions are the multiples of position_spacing_m in x and y that are truth.reachable()
// and that the oracle's grid (oraclePath) joins to world.start; each gets params.yaws yaws k 2 pi /
// yaws. A pose sees the observable voxels that the sensor's rays hit (every pixel_stride-th pixel row
// and column of `sensor`, no range noise, pitch 0, at height world.floor_z + sensor_height_m, cast
// against `tracer`; each hit nudged 1e-4 m along its ray into the surface and binned at
// truth.params().resolution_m). The greedy cover then takes, one at a time, the pose that sees the most
// observable voxels not yet seen (ties to the lower candidate index: positions row by row, y then x,
// yaws innermost) until the seen fraction reaches coverage_goal or no pose adds a voxel. The chosen
// poses are ordered by solveOpenTour (planner/tour.h) from world.start over oraclePath's lengths. The
// poses are cast, and the tour's path costs found, in parallel when `threaded`; the same plan for any
// thread count. predicted_coverage stays below the goal when the candidates cannot see enough.
//
// An empty observable set, a start that truth does not reach (a truth of another world), or no
// candidate position gives an empty plan (no views, coverage 0).
// Throws ParameterError for bad params (OracleParams::validate), a bad sensor (DepthSensorSpec::validate)
// or sensor_height_m not positive and finite; LimitError when the candidate grid would exceed a million
// poses.
[[nodiscard]] OraclePlan planOracle(const World& world, const WorldTracer& tracer, const GroundTruth& truth,
                                    const DepthSensorSpec& sensor, double sensor_height_m,
                                    const OracleParams& params, bool threaded = true);

// The shortest path between two reachable points on the oracle's grid, for a mission to drive.
//
// The grid has the map's resolution (truth.params().resolution_m; cell (i, j) covers [i res, (i + 1)
// res) x [j res, (j + 1) res)); a cell is free when its centre is truth.reachable(). Moves are
// 8-connected, a diagonal one only when both side cells are free (no corner is cut). Each endpoint
// joins the grid at the nearest free cell among its own and its four face neighbours (ties in the order
// own, -x, +x, -y, +y), at most 1.6 cells from it. Returns from, the cell centres from the first cell to the
// last, and to (a point equal to the one before it left out); {from} when from == to; empty when either
// endpoint is not truth.reachable(), has no free cell to join, or the two are not connected. Ties
// between equal paths go to the lower cell index, so the path is deterministic.
[[nodiscard]] std::vector<Eigen::Vector2d> oraclePath(const GroundTruth& truth, const Eigen::Vector2d& from,
                                                      const Eigen::Vector2d& to);

}  // namespace surfront
