// Scenes for the probe gain, shared by its own tests (test_view_gain) and the planner's (test_nbv): a
// known floor whose far part is Unknown, so that the floor's edge is a frontier whose surface
// continues, unseen, along s; representatives on such an edge; and the probe gain's and the probe
// planner's parameters, every one those tests depend on set here rather than taken from the defaults.
#pragma once

#include <cstdint>
#include <numbers>

#include <Eigen/Core>

#include <surfront/kernels/frontier_types.h>
#include <surfront/map/voxel_store.h>
#include <surfront/planner/planner.h>

namespace surfront::test {

inline constexpr double kEdgeRes = 0.1;

// An occupied floor layer z = 0 (top at 0.1 m) over voxel x in [x_lo, x_hi], y in [-30, 30], known Free
// above it up to z = 20. Past x_hi (the edge at x = (x_hi + 1) * 0.1 m) and before x_lo the floor layer
// is Unknown, and so is everything above it, as a sensor that has not looked there leaves it; with
// `free_beyond` the space above the unseen floor past x_hi (up to voxel x = 59) is known Free instead,
// so that only the floor layer is Unknown there and no ray crosses an Unknown cell before it reaches
// that floor.
inline VoxelStore edgeFloor(int x_lo = -30, int x_hi = 19, bool free_beyond = false) {
  VoxelStore s(kEdgeRes);
  s.fillBox(Index3(x_lo, -30, 0), Index3(x_hi, 30, 0), VoxelState::kOccupied);
  s.fillBox(Index3(x_lo, -30, 1), Index3(x_hi, 30, 20), VoxelState::kFree);
  if (free_beyond) s.fillBox(Index3(x_hi + 1, -30, 1), Index3(59, 30, 20), VoxelState::kFree);
  s.refreshExposed();
  return s;
}

inline Eigen::Vector3d voxelCentre(const Index3& v) { return (v.cast<double>().array() + 0.5).matrix() * kEdgeRes; }

// A representative on the floor voxel `voxel`, its surface continuing along s: normal up, tangent
// along y, 0.5 m of frontier.
inline Representative floorRep(std::uint32_t id, const Index3& voxel, const Eigen::Vector3d& s) {
  Representative r;
  r.id = id;
  r.p = voxelCentre(voxel);
  r.s = s;
  r.n = Eigen::Vector3d(0, 0, 1);
  r.f_grad = Eigen::Vector3d(0, 1, 0);
  r.length = 0.5;
  return r;
}

// The paper's sensor.
inline SensorModel paperSensor() {
  SensorModel m;
  m.fov_h_rad = 58.0 * std::numbers::pi / 180.0;
  m.fov_v_rad = 45.0 * std::numbers::pi / 180.0;
  m.range_m = 3.5;
  return m;
}

// The probe gain's parameters; open_weight 1 makes a gain a count of probes.
inline ProbeGainParams probeGainParams(double max_unknown_m = 3.5,
                                       double max_incidence_rad = 80.0 * std::numbers::pi / 180.0,
                                       double open_weight = 1.0) {
  ProbeGainParams p;
  p.depth_m = 0.4;
  p.across = 3;
  p.max_incidence_rad = max_incidence_rad;
  p.max_unknown_m = max_unknown_m;
  p.open_weight = open_weight;
  p.no_return_clears = false;
  return p;
}

// The planner with the probe gain on these scenes: a view is valid from 1 probe cell (no bound per
// metre of path), the floor at the floor layer's top, Alg. 1's budgets large enough for a handful of
// targets, and views 1.3 to 2.3 m from a floor target (nearer, it is below the vertical field of view;
// farther, the rays meet the floor beyond it too grazing, past 80 degrees, to count).
inline NbvParams probePlannerParams(NbvMode mode) {
  NbvParams p;
  p.gain = NbvGain::kProbes;
  p.mode = mode;
  p.gamma = 0.35;
  p.min_gain = 1.0;
  p.min_gain_per_m = 0.0;
  p.tour_cluster_radius_m = 1.0;
  p.probe = probeGainParams();
  p.sampler.sensor = paperSensor();
  p.sampler.sensor_height_m = 0.5;
  p.sampler.robot_radius_m = 0.3;
  p.sampler.n_q = 50;
  p.sampler.n_w = 100;
  p.sampler.n_w_test = 50;
  p.sampler.theta_b_rad = std::numbers::pi / 3;
  p.sampler.r_min_m = 1.3;
  p.sampler.r_max_m = 2.3;
  p.sampler.feasible_distance = true;
  p.unknown_clearance_m = 0.2;
  p.estimate_floor = false;
  p.floor_z_m = 0.1;
  p.step_height_m = 0.1;
  p.robot_height_m = 0.6;
  return p;
}

}  // namespace surfront::test
