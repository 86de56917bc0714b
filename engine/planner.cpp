#include "planner.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>


#include "error.h"
#include "parallel.h"
#include "path_cost.h"
#include "ray_gain.h"
#include "timing.h"
#include "visibility.h"

namespace surfront {

namespace {


template <class T>
NbvParamInfo param(std::string name, std::string unit, std::string reason, double min, double max,
                   T NbvParams::*member) {
  return memberParam(std::move(name), std::move(unit), std::move(reason), min, max, member);
}

std::vector<NbvParamInfo> buildNbvInfo() {
  using P = NbvParams;
  std::vector<NbvParamInfo> v;
  v.push_back(param("sensor.fov_h_rad", "rad", "58 deg: the paper's RGB-D sensor", 1e-3, std::numbers::pi, &P::fov_h_rad));
  v.push_back(param("sensor.fov_v_rad", "rad", "45 deg: the paper's RGB-D sensor", 1e-3, std::numbers::pi, &P::fov_v_rad));
  v.push_back(param("sensor.range_m", "m", "3.5 m: the paper's RGB-D sensor", 1e-3, 1000, &P::range_m));
  v.push_back(param("sensor.height_m", "m", "0.5 m above the floor: the paper's Pioneer-mounted sensor", 0, 100,
                    &P::sensor_height_m));
  v.push_back(param("robot.radius_m", "m", "0.3 m: a Pioneer 3-AT's footprint", 0, 100, &P::robot_radius_m));
  v.push_back(param("robot.height_m", "m", "0.6 m: the sensor at 0.5 m plus its housing", 1e-3, 100,
                    &P::robot_height_m));
  v.push_back(param("robot.step_height_m", "m", "0.1 m: skips the voxel layer on the floor (floor noise, bumps)",
                    0, 100, &P::step_height_m));
  v.push_back(param("ground.floor_z_m", "m", "0 m: a simulated world's floor; used when not estimated", -1e5, 1e5,
                    &P::floor_z_m));
  v.push_back(param("ground.estimate_floor", "bool", "true: real maps do not sit at z = 0", 0, 1,
                    &P::estimate_floor));
  v.push_back(param("ground.unknown_clearance_m", "m",
                    "0.2 m: no path beside a never-seen face (0.3 m strands the robot in ragged maps; 0: off)",
                    0, 100, &P::unknown_clearance_m));
  v.push_back(param("sampling.n_q", "count", "50: the paper's value", 1, 1e6, &P::n_q));
  v.push_back(param("sampling.n_w", "count", "100: the paper's value", 1, 1e6, &P::n_w));
  v.push_back(param("sampling.n_w_test", "count", "10: the paper's value (ray casts per frontier)", 1, 1e6,
                    &P::n_w_test));
  v.push_back(param("sampling.theta_b_rad", "rad", "60 deg: views at most 60 deg off -s still face the frontier",
                    1e-6, std::numbers::pi / 2, &P::theta_b_rad));
  v.push_back(param("sampling.sigma_m", "m", "0.5 m, the representative interval: next neighbours weigh 0.61",
                    1e-3, 100, &P::sigma_m));
  v.push_back(param("sampling.r_min_m", "m", "0.5 m: an RGB-D sensor's minimum range", 0, 1000, &P::r_min_m));
  v.push_back(param("sampling.r_max_m", "m", "3.5 m: the sensor's range", 1e-3, 1000, &P::r_max_m));
  v.push_back(param("utility.gamma", "1", "0.35: the paper's value", 0, 1, &P::gamma));
  v.push_back(param("ff.ray_spacing_rad", "rad", "2 deg: rays 0.12 m apart at 3.5 m, about one voxel", 1e-4, std::numbers::pi,
                    &P::ray_spacing_rad));
  v.push_back(param("robot.linear_speed_mps", "m/s", "0.5 m/s: a Pioneer-like ground robot (used by mission loops)",
                    1e-3, 100, &P::linear_speed_mps));
  v.push_back(param("robot.angular_speed_radps", "rad/s",
                    "1 rad/s: a Pioneer-like ground robot turning in place (used by mission loops)", 1e-3, 100,
                    &P::angular_speed_radps));
  // The region's four sides. Unbounded by default: a side reads +-kRegionUnbounded until it is set, and
  // setting one side leaves the others unbounded.
  static constexpr double kU = P::kRegionUnbounded;
  auto side = [&](std::string name, std::string what, bool is_max, int axis) {
    NbvParamInfo p;
    p.name = std::move(name);
    p.unit = "m";
    p.reason = "unbounded (" + formatValue(is_max ? kU : -kU) + "): " + what +
               " of the exploration region; ground cells whose centre is outside are never in C_free";
    p.min = -kU;
    p.max = kU;
    p.get = [is_max, axis](const NbvParams& q) {
      if (q.region.isEmpty()) return is_max ? kU : -kU;
      return is_max ? q.region.max()[axis] : q.region.min()[axis];
    };
    p.set = [is_max, axis](NbvParams& q, double x) {
      if (q.region.isEmpty()) q.region = Eigen::AlignedBox2d(Eigen::Vector2d(-kU, -kU), Eigen::Vector2d(kU, kU));
      (is_max ? q.region.max() : q.region.min())[axis] = x;
    };
    v.push_back(std::move(p));
  };
  side("ground.region_min_x_m", "lowest x", false, 0);
  side("ground.region_min_y_m", "lowest y", false, 1);
  side("ground.region_max_x_m", "highest x", true, 0);
  side("ground.region_max_y_m", "highest y", true, 1);
  return v;
}

// Gain of each view for the ff method; empty for sf (I is the visible length).
using GainFn = std::function<std::vector<double>(const std::vector<SensorPose>&)>;

NbvResult plan(const VoxelStore& store, const std::vector<ViewTarget>& targets, const RobotPose& pose,
               const NbvParams& params, std::uint64_t seed, std::vector<ViewSample>* samples, bool threaded,
               const GainFn& gain, const Visibility* scene) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  params.validate();
  const Eigen::Vector3d& x = pose.position_m;
  if (!x.allFinite() || !std::isfinite(pose.yaw_rad)) {
    throw ParameterError("pose: every coordinate and the yaw must be finite numbers, got " + formatValue(x.x()) +
                         "," + formatValue(x.y()) + "," + formatValue(x.z()) + "," + formatValue(pose.yaw_rad));
  }
  NbvResult r;
  r.targets = targets.size();
  auto t = Clock::now();
  r.ground = GroundMap(store, params.ground(), threaded);
  r.timings.ground_ms = msSince(t);
  const GroundMap& g = r.ground;
  const Eigen::Vector2i cell = g.cellOf(x.x(), x.y());
  if (!g.inside(cell.x(), cell.y())) {
    const Eigen::Vector2d lo = g.cellCentre(0, 0), hi = g.cellCentre(g.width() - 1, g.height() - 1);
    throw ParameterError("pose: (" + formatValue(x.x()) + ", " + formatValue(x.y()) +
                         ") lies outside the map's ground grid x in [" + formatValue(lo.x()) + ", " +
                         formatValue(hi.x()) + "], y in [" + formatValue(lo.y()) + ", " + formatValue(hi.y()) + "]");
  }
  if (g.cell(cell.x(), cell.y()) == GroundCell::kObstacle || store.state(store.indexOf(x)) == VoxelState::kOccupied) {
    throw ParameterError("pose: (" + formatValue(x.x()) + ", " + formatValue(x.y()) + ", " + formatValue(x.z()) +
                         ") lies inside an obstacle (floor at z = " + formatValue(g.floorZ()) + " m)");
  }
  if (targets.empty()) {
    r.reason = "no frontier: the map has no frontier targets to view";
    r.timings.total_ms = msSince(start);
    return r;
  }
  t = Clock::now();
  const PathCostField paths(g, cell, params.robot_radius_m);
  r.timings.path_ms = msSince(t);
  t = Clock::now();
  VisibilityOptions vo;
  vo.threaded = threaded;
  // Without diagnostics every ray starts at a view sample in a reachable cell (the sampler casts none
  // elsewhere, see GroundViewSampler) and ends at a target within range: the scene needs only the
  // chunks within that reach of the reachable cells. With them, Alg. 1's order casts rays from every
  // sample with clearance, and the scene holds every chunk.
  // Per column of chunks (32 x 32 cells), the bounding box of its reachable cells, in cells.
  constexpr int kChunkBits = Visibility::kChunkVoxelBits;
  struct Column {
    int x0 = INT_MAX, y0 = INT_MAX, x1 = INT_MIN, y1 = INT_MIN;
  };
  std::vector<Column> columns;
  double reach_m = 0;
  const double view_z = g.floorZ() + params.sensor_height_m;
  if (samples == nullptr && scene == nullptr) {
    const int kx0 = g.origin().x() >> kChunkBits, ky0 = g.origin().y() >> kChunkBits;
    const int nkx = ((g.origin().x() + g.width() - 1) >> kChunkBits) - kx0 + 1;
    const int nky = ((g.origin().y() + g.height() - 1) >> kChunkBits) - ky0 + 1;
    std::vector<Column> grid(static_cast<std::size_t>(nkx) * nky);
    for (int cy = 0; cy < g.height(); ++cy) {
      for (int cx = 0; cx < g.width(); ++cx) {
        if (!std::isfinite(paths.costs()[g.linear(cx, cy)])) continue;
        Column& c = grid[static_cast<std::size_t>(((cy + g.origin().y()) >> kChunkBits) - ky0) * nkx +
                         (((cx + g.origin().x()) >> kChunkBits) - kx0)];
        c.x0 = std::min(c.x0, cx);
        c.x1 = std::max(c.x1, cx);
        c.y0 = std::min(c.y0, cy);
        c.y1 = std::max(c.y1, cy);
      }
    }
    for (const Column& c : grid)
      if (c.x0 <= c.x1) columns.push_back(c);
    // A ray ends on the way to its target voxel's centre, which lies within `off` of the target's p,
    // and p within the range of the view.
    const double res = store.resolution();
    double off = 0;
    for (const ViewTarget& f : targets) {
      const Eigen::Vector3d c = (f.voxel.cast<double>().array() + 0.5).matrix() * res;
      off = std::max(off, (c - f.p).norm());
    }
    reach_m = params.range_m + off + res;  // one voxel more than the bound: rounding
    vo.include_chunk = [&](const Index3& lo, const Index3& hi) {
      // Vertical gap between the views' height and the chunk.
      const double z0 = lo.z() * store.resolution(), z1 = (hi.z() + 1) * store.resolution();
      const double dz = view_z < z0 ? z0 - view_z : (view_z > z1 ? view_z - z1 : 0.0);
      if (!(dz <= reach_m)) return false;
      // In cells between centres: a view lies within res / sqrt(2) of its reachable cell's centre,
      // a point of the chunk within res / sqrt(2) of its own cell's centre.
      const double xy = std::sqrt(reach_m * reach_m - dz * dz) / store.resolution() + std::sqrt(2.0) + 1.0;
      const double xy2 = xy * xy;
      const int x0 = lo.x() - g.origin().x(), x1 = hi.x() - g.origin().x();
      const int y0 = lo.y() - g.origin().y(), y1 = hi.y() - g.origin().y();
      for (const Column& c : columns) {
        // The boxes' gap is at most the gap between any reachable cell of c and any cell of the chunk.
        const double dx = std::max({0, c.x0 - x1, x0 - c.x1}), dy = std::max({0, c.y0 - y1, y0 - c.y1});
        if (dx * dx + dy * dy <= xy2) return true;
      }
      return false;
    };
  }
  std::optional<Visibility> built;
  if (scene == nullptr) {
    built.emplace(store, vo);
  } else if (scene->resolution() != store.resolution()) {
    throw ParameterError("planNextBestView: the scene's resolution " + formatValue(scene->resolution()) +
                         " m differs from the store's " + formatValue(store.resolution()) + " m");
  }
  const Visibility& visibility = scene != nullptr ? *scene : *built;
  r.timings.visibility_ms = msSince(t);
  r.scene_quads = visibility.stats().quads;
  r.scene_chunks = visibility.stats().chunks - visibility.stats().excluded_chunks;

  t = Clock::now();
  const GroundViewSampler sampler(g, paths, visibility, params.sampler(), threaded);
  const std::vector<SampledView> sampled = sampler.sample(targets, x, seed, samples);
  r.timings.sampling_ms = msSince(t);
  if (sampled.empty()) {
    r.reason = "no reachable view: none of the " + std::to_string(targets.size()) +
               " frontier targets has a sampled view in C_free reachable from the pose";
    r.timings.total_ms = msSince(start);
    return r;
  }

  t = Clock::now();
  std::vector<ScoredView> scored(sampled.size());
  const SensorModel sensor = params.sensor();
  const TargetGrid in_range(targets, sensor.range_m);
  auto score = [&](std::size_t i) {
    ScoredView& s = scored[i];
    s.pose = sampled[i].pose;
    s.target = sampled[i].target;
    s.visible = visibleTargets(s.pose, targets, in_range, sensor, visibility);
    s.info_raw = visibleLength(s.visible, targets);
    const Eigen::Vector2i c = g.cellOf(s.pose.position_m.x(), s.pose.position_m.y());
    s.cost_m = paths.cost(c.x(), c.y());
  };
  if (threaded) parallelFor(std::size_t{0}, scored.size(), score);
  else for (std::size_t i = 0; i < scored.size(); ++i) score(i);
  if (gain) {
    std::vector<SensorPose> poses;
    for (const auto& s : scored) poses.push_back(s.pose);
    const std::vector<double> gains = gain(poses);
    for (std::size_t i = 0; i < scored.size(); ++i) scored[i].info_raw = gains[i];
  }
  rankViews(scored, params.gamma);
  for (const ScoredView& s : scored) {
    NbvView v;
    v.pose = s.pose;
    v.target_id = targets[s.target].id;
    v.info = s.info;
    v.cost = s.cost;
    v.utility = s.utility;
    v.info_raw = s.info_raw;
    v.cost_m = s.cost_m;
    for (std::uint32_t i : s.visible) v.visible.push_back(targets[i].id);
    r.views.push_back(std::move(v));
  }
  const Eigen::Vector2i best = g.cellOf(r.views[0].pose.position_m.x(), r.views[0].pose.position_m.y());
  r.path = paths.path(best.x(), best.y());
  r.timings.utility_ms = msSince(t);
  r.timings.total_ms = msSince(start);
  return r;
}

}  // namespace

const std::vector<NbvParamInfo>& nbvParamInfo() {
  static const std::vector<NbvParamInfo> info = buildNbvInfo();
  return info;
}

void NbvParams::validate() const {
  // An empty region is unbounded; only the default (null) box is empty on purpose, so an inverted one
  // (min above max) is an error rather than silently unbounded.
  if (region.isEmpty() && region.min() != Eigen::AlignedBox2d().min()) {
    for (int a = 0; a < 2; ++a) {
      const char* axis = a == 0 ? "x" : "y";
      if (!(region.min()[a] <= region.max()[a])) {
        throw ParameterError(std::string("ground.region_min_") + axis + "_m: " + formatValue(region.min()[a]) +
                             " m is above ground.region_max_" + axis + "_m (" + formatValue(region.max()[a]) +
                             " m)");
      }
    }
  }
  checkAllParams(nbvParamInfo(), *this);
  if (r_min_m > r_max_m) {
    throw ParameterError("sampling.r_min_m: " + formatValue(r_min_m) + " m is above sampling.r_max_m (" +
                         formatValue(r_max_m) + " m)");
  }
  if (robot_height_m <= step_height_m) {
    throw ParameterError("robot.height_m: " + formatValue(robot_height_m) + " m must be above robot.step_height_m (" +
                         formatValue(step_height_m) + " m)");
  }
}

GroundMapParams NbvParams::ground() const {
  GroundMapParams g;
  g.floor_z_m = floor_z_m;
  g.estimate_floor = estimate_floor;
  g.unknown_clearance_m = unknown_clearance_m;
  g.step_height_m = step_height_m;
  g.robot_height_m = robot_height_m;
  g.region = region;
  return g;
}

GroundSamplerParams NbvParams::sampler() const {
  GroundSamplerParams s;
  s.sensor = sensor();
  s.sensor_height_m = sensor_height_m;
  s.robot_radius_m = robot_radius_m;
  s.n_q = n_q;
  s.n_w = n_w;
  s.n_w_test = n_w_test;
  s.theta_b_rad = theta_b_rad;
  s.sigma_m = sigma_m;
  s.r_min_m = r_min_m;
  s.r_max_m = r_max_m;
  return s;
}

void setNbvParam(NbvParams& params, const std::string& assignment) {
  applyParam(nbvParamInfo(), params, assignment, "surfront nbv --list-params");
}

std::vector<ViewTarget> representativeTargets(const VoxelStore& store, const std::vector<Representative>& reps) {
  std::vector<ViewTarget> out;
  out.reserve(reps.size());
  for (const Representative& r : reps) {
    ViewTarget t;
    t.id = r.id;
    t.p = r.p;
    // Aim at the open-side neighbour along n: a ray to the surface voxel's own centre meets the
    // coplanar faces of its neighbours first at any grazing angle (a floor rim seen from 0.5 m would
    // never be visible). Without a normal, or where that neighbour is occupied, the voxel itself.
    t.voxel = store.indexOf(r.p);
    if (r.n.squaredNorm() > 0) {
      const Index3 open = t.voxel + Index3(static_cast<int>(std::lround(r.n.x())), static_cast<int>(std::lround(r.n.y())),
                                           static_cast<int>(std::lround(r.n.z())));
      if (store.state(open) != VoxelState::kOccupied) t.voxel = open;
    }
    t.view_dir = -r.s;
    t.length_m = r.length;
    out.push_back(t);
  }
  return out;
}

std::vector<ViewTarget> patchTargets(const std::vector<FrontierPatch>& patches) {
  std::vector<ViewTarget> out;
  out.reserve(patches.size());
  for (const FrontierPatch& p : patches) {
    if (p.voxels.empty()) continue;
    ViewTarget t;
    t.id = p.id;
    t.p = p.p;
    // The seed voxel: a Free frontier voxel of the patch (the centroid may fall in another voxel).
    t.voxel = p.voxels[0];
    t.view_dir = -p.n;
    t.length_m = 0.0;  // unused: the baseline's gain is the ray-cast Unknown count
    out.push_back(t);
  }
  return out;
}

NbvResult planNextBestView(const VoxelStore& store, const FrontierResult& frontiers, const RobotPose& pose,
                           const NbvParams& params, std::uint64_t seed, std::vector<ViewSample>* samples,
                           bool threaded, const Visibility* scene) {
  return plan(store, representativeTargets(store, frontiers.representatives), pose, params, seed, samples, threaded,
              nullptr, scene);
}

NbvResult planNextBestView(const VoxelStore& store, const std::vector<FrontierPatch>& patches, const RobotPose& pose,
                           const NbvParams& params, std::uint64_t seed, std::vector<ViewSample>* samples,
                           bool threaded, const Visibility* scene) {
  params.validate();
  RayGainParams rg;
  rg.fov_h_rad = params.fov_h_rad;
  rg.fov_v_rad = params.fov_v_rad;
  rg.range_m = params.range_m;
  rg.ray_spacing_rad = params.ray_spacing_rad;
  validateRayGainParams(rg);
  auto gain = [&](const std::vector<SensorPose>& poses) {
    const std::vector<std::uint64_t> g = rayCastGains(store, poses, rg, threaded);
    return std::vector<double>(g.begin(), g.end());
  };
  return plan(store, patchTargets(patches), pose, params, seed, samples, threaded, gain, scene);
}

}  // namespace surfront
