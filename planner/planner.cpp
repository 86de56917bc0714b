#include <surfront/planner/planner.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>


#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/planner/path_cost.h>
#include <surfront/visibility/ray_gain.h>
#include <surfront/visibility/visibility.h>

namespace surfront {

namespace {


template <class T>
NbvParamInfo param(std::string name, std::string unit, std::string reason, double min, double max,
                   T NbvParams::*member) {
  return memberParam(std::move(name), std::move(unit), std::move(reason), min, max, member);
}

// A member of NbvParams::sampler.
template <class T>
NbvParamInfo param(std::string name, std::string unit, std::string reason, double min, double max,
                   T GroundSamplerParams::*member) {
  return nestedParam(memberParam<GroundSamplerParams>(std::move(name), std::move(unit), std::move(reason), min,
                                                      max, member),
                     &NbvParams::sampler);
}

// A member of NbvParams::sampler.sensor.
template <class T>
NbvParamInfo param(std::string name, std::string unit, std::string reason, double min, double max,
                   T SensorModel::*member) {
  return nestedParam(nestedParam(memberParam<SensorModel>(std::move(name), std::move(unit), std::move(reason),
                                                          min, max, member),
                                 &GroundSamplerParams::sensor),
                     &NbvParams::sampler);
}

std::vector<NbvParamInfo> buildNbvInfo() {
  using P = NbvParams;
  using S = GroundSamplerParams;
  using M = SensorModel;
  std::vector<NbvParamInfo> v;
  v.push_back(param("sensor.fov_h_rad", "rad", "58 deg: the paper's RGB-D sensor", 1e-3, std::numbers::pi, &M::fov_h_rad));
  v.push_back(param("sensor.fov_v_rad", "rad", "45 deg: the paper's RGB-D sensor", 1e-3, std::numbers::pi, &M::fov_v_rad));
  v.push_back(param("sensor.range_m", "m", "3.5 m: the paper's RGB-D sensor", 1e-3, 1000, &M::range_m));
  v.push_back(param("sensor.height_m", "m", "0.5 m above the floor: the paper's Pioneer-mounted sensor", 0, 100,
                    &S::sensor_height_m));
  v.push_back(param("robot.radius_m", "m", "0.3 m: a Pioneer 3-AT's footprint", 0, 100, &S::robot_radius_m));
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
  v.push_back(param("sampling.n_q", "count", "50: the paper's value", 1, 1e6, &S::n_q));
  v.push_back(param("sampling.n_w", "count", "100: the paper's value", 1, 1e6, &S::n_w));
  v.push_back(param("sampling.n_w_test", "count", "10: the paper's value (ray casts per frontier)", 1, 1e6,
                    &S::n_w_test));
  v.push_back(param("sampling.theta_b_rad", "rad", "60 deg: views at most 60 deg off -s still face the frontier",
                    1e-6, std::numbers::pi / 2, &S::theta_b_rad));
  v.push_back(param("sampling.sigma_m", "m", "0.5 m, the representative interval: next neighbours weigh 0.61",
                    1e-3, 100, &S::sigma_m));
  v.push_back(param("sampling.r_min_m", "m", "0.5 m: an RGB-D sensor's minimum range", 0, 1000, &S::r_min_m));
  v.push_back(param("sampling.r_max_m", "m", "3.5 m: the sensor's range", 1e-3, 1000, &S::r_max_m));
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

}  // namespace

struct NbvSetup::State {
  const VoxelStore* store = nullptr;
  RobotPose pose;
  NbvParams params;
  bool threaded = true;
  GroundMap ground;
  PathCostField paths;  // points at `ground`
  const Visibility* kept = nullptr;
  std::unique_ptr<Visibility> built;
  double built_offset_m = -1.0;  // the target offset bound `built` covers
  bool built_all = false;        // `built` holds every chunk
  NbvTimings timings;
};

namespace {

// The planner's scene. All chunks when `all_chunks` (diagnostics: Alg. 1's order casts rays from
// every sample with clearance). Otherwise every ray starts at a view sample in a reachable cell (the
// sampler casts none elsewhere, see GroundViewSampler) and ends at a target voxel's centre, within
// `offset_m` of the target's p, and p within the range of the view: the scene needs only the chunks
// within that reach of the reachable cells, and of their faces only those that face the views within
// that reach.
std::unique_ptr<Visibility> plannerScene(const NbvSetup::State& s, double offset_m, bool all_chunks) {
  const VoxelStore& store = *s.store;
  const GroundMap& g = s.ground;
  VisibilityOptions vo;
  vo.threaded = s.threaded;
  // Every ray starts at a view, at the sensor's height, and ends on the way to a target voxel's
  // centre, within `offset_m` of the target's p, which the sampler and the utility test only within
  // the sensor's range and vertical field of view: no point of a ray lies farther from that height
  // than range sin(fov_v / 2) + offset_m.
  const GroundSamplerParams& sp = s.params.sampler;
  const double view_z = g.floorZ() + sp.sensor_height_m;
  vo.rays_from_z_m = view_z;
  vo.rays_z_reach_m = sp.sensor.range_m * std::sin(std::min(0.5 * sp.sensor.fov_v_rad, std::numbers::pi / 2)) +
                      offset_m + store.resolution();
  if (all_chunks) return std::make_unique<Visibility>(store, vo);
  // Per column of chunks (32 x 32 cells), the bounding box of its reachable cells, in cells.
  constexpr int kChunkBits = Visibility::kChunkVoxelBits;
  struct Column {
    int x0 = INT_MAX, y0 = INT_MAX, x1 = INT_MIN, y1 = INT_MIN;
  };
  std::vector<Column> columns;
  const int kx0 = g.origin().x() >> kChunkBits, ky0 = g.origin().y() >> kChunkBits;
  const int nkx = ((g.origin().x() + g.width() - 1) >> kChunkBits) - kx0 + 1;
  const int nky = ((g.origin().y() + g.height() - 1) >> kChunkBits) - ky0 + 1;
  std::vector<Column> grid(static_cast<std::size_t>(nkx) * nky);
  for (int cy = 0; cy < g.height(); ++cy) {
    for (int cx = 0; cx < g.width(); ++cx) {
      if (!std::isfinite(s.paths.costs()[g.linear(cx, cy)])) continue;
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
  const double res = store.resolution();
  const double reach_m = sp.sensor.range_m + offset_m + res;  // one voxel more than the bound: rounding
  // By value: the scene keeps the function, and calls it again on an update.
  const int ox = g.origin().x(), oy = g.origin().y();
  // The views that can meet a chunk: every reachable cell of the columns within reach of it, as far as
  // it lies within reach of the chunk along x and y. Their box faces the chunk's faces that those
  // views can enter; the others are left out (VisibilityOptions::ray_origins), and so is a chunk no
  // view can reach (an empty box).
  vo.ray_origins = [columns = std::move(columns), view_z, reach_m, res, ox, oy](const Index3& lo, const Index3& hi) {
    Eigen::AlignedBox3d box;  // empty
    // Vertical gap between the views' height and the chunk.
    const double z0 = lo.z() * res, z1 = (hi.z() + 1) * res;
    const double dz = view_z < z0 ? z0 - view_z : (view_z > z1 ? view_z - z1 : 0.0);
    if (!(dz <= reach_m)) return box;
    // In cells between centres: a view lies within res / sqrt(2) of its reachable cell's centre,
    // a point of the chunk within res / sqrt(2) of its own cell's centre.
    const double xy = std::sqrt(reach_m * reach_m - dz * dz) / res + std::sqrt(2.0) + 1.0;
    const double xy2 = xy * xy;
    const int x0 = lo.x() - ox, x1 = hi.x() - ox;
    const int y0 = lo.y() - oy, y1 = hi.y() - oy;
    const auto reach_cells = static_cast<int>(std::ceil(xy));
    Eigen::AlignedBox2i cells;  // empty
    for (const Column& c : columns) {
      // The boxes' gap is at most the gap between any reachable cell of c and any cell of the chunk.
      const double dx = std::max({0, c.x0 - x1, x0 - c.x1}), dy = std::max({0, c.y0 - y1, y0 - c.y1});
      if (dx * dx + dy * dy > xy2) continue;
      cells.extend(Eigen::Vector2i(std::max(c.x0, x0 - reach_cells), std::max(c.y0, y0 - reach_cells)));
      cells.extend(Eigen::Vector2i(std::min(c.x1, x1 + reach_cells), std::min(c.y1, y1 + reach_cells)));
    }
    if (cells.isEmpty()) return box;
    // The views: within a voxel of their cells' centres, at the sensor's height.
    box.extend(Eigen::Vector3d((cells.min().x() + ox - 0.5) * res, (cells.min().y() + oy - 0.5) * res, view_z));
    box.extend(Eigen::Vector3d((cells.max().x() + ox + 1.5) * res, (cells.max().y() + oy + 1.5) * res, view_z));
    return box;
  };
  return std::make_unique<Visibility>(store, vo);
}

NbvResult plan(NbvSetup::State& s, const std::vector<ViewTarget>& targets, std::uint64_t seed,
               std::vector<ViewSample>* samples, const GainFn& gain) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const VoxelStore& store = *s.store;
  const NbvParams& params = s.params;
  const bool threaded = s.threaded;
  NbvResult r;
  r.targets = targets.size();
  r.timings = s.timings;
  const auto finish = [&] {
    r.ground = std::move(s.ground);
    r.timings.total_ms = s.timings.total_ms + msSince(start);
  };
  if (targets.empty()) {
    r.reason = "no frontier: the map has no frontier targets to view";
    finish();
    return r;
  }
  const GroundMap& g = s.ground;
  const PathCostField& paths = s.paths;
  const Visibility* scene = s.kept;
  if (scene == nullptr) {
    // A ray ends on the way to its target voxel's centre, which lies within `off` of the target's p.
    const double res = store.resolution();
    double off = 0;
    for (const ViewTarget& f : targets) {
      const Eigen::Vector3d c = (f.voxel.cast<double>().array() + 0.5).matrix() * res;
      off = std::max(off, (c - f.p).norm());
    }
    const bool all = samples != nullptr;
    if (!s.built || !(s.built_all || (!all && off <= s.built_offset_m))) {
      const auto t = Clock::now();
      s.built = plannerScene(s, off, all);
      s.built_offset_m = off;
      s.built_all = all;
      r.timings.visibility_ms += msSince(t);
    }
    scene = s.built.get();
  }
  const Visibility& visibility = *scene;
  r.scene_quads = visibility.stats().quads;
  r.scene_chunks = visibility.stats().chunks - visibility.stats().excluded_chunks;

  const Eigen::Vector3d& x = s.pose.position_m;
  auto t = Clock::now();
  const GroundViewSampler sampler(g, paths, visibility, params.sampler, threaded);
  const std::vector<SampledView> sampled = sampler.sample(targets, x, seed, samples);
  r.timings.sampling_ms = msSince(t);
  if (sampled.empty()) {
    r.reason = "no reachable view: none of the " + std::to_string(targets.size()) +
               " frontier targets has a sampled view in C_free reachable from the pose";
    finish();
    return r;
  }

  t = Clock::now();
  std::vector<ScoredView> scored(sampled.size());
  const SensorModel& sensor = params.sampler.sensor;
  const TargetGrid in_range(targets, sensor.range_m);
  auto score = [&](std::size_t i) {
    ScoredView& sv = scored[i];
    sv.pose = sampled[i].pose;
    sv.target = sampled[i].target;
    sv.visible = visibleTargets(sv.pose, targets, in_range, sensor, visibility);
    sv.info_raw = visibleLength(sv.visible, targets);
    const Eigen::Vector2i c = g.cellOf(sv.pose.position_m.x(), sv.pose.position_m.y());
    sv.cost_m = paths.cost(c.x(), c.y());
  };
  if (threaded) parallelFor(std::size_t{0}, scored.size(), score);
  else for (std::size_t i = 0; i < scored.size(); ++i) score(i);
  if (gain) {
    std::vector<SensorPose> poses;
    for (const auto& sv : scored) poses.push_back(sv.pose);
    const std::vector<double> gains = gain(poses);
    for (std::size_t i = 0; i < scored.size(); ++i) scored[i].info_raw = gains[i];
  }
  rankViews(scored, params.gamma);
  for (const ScoredView& sv : scored) {
    NbvView v;
    v.pose = sv.pose;
    v.target_id = targets[sv.target].id;
    v.info = sv.info;
    v.cost = sv.cost;
    v.utility = sv.utility;
    v.info_raw = sv.info_raw;
    v.cost_m = sv.cost_m;
    for (std::uint32_t i : sv.visible) v.visible.push_back(targets[i].id);
    r.views.push_back(std::move(v));
  }
  const Eigen::Vector2i best = g.cellOf(r.views[0].pose.position_m.x(), r.views[0].pose.position_m.y());
  r.path = paths.path(best.x(), best.y());
  r.timings.utility_ms = msSince(t);
  finish();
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
  if (sampler.r_min_m > sampler.r_max_m) {
    throw ParameterError("sampling.r_min_m: " + formatValue(sampler.r_min_m) + " m is above sampling.r_max_m (" +
                         formatValue(sampler.r_max_m) + " m)");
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

NbvSetup::NbvSetup(const VoxelStore& store, const RobotPose& pose, const NbvParams& params, double target_offset_m,
                   bool threaded, const Visibility* scene)
    : state_(std::make_unique<State>()) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  params.validate();
  if (std::isnan(target_offset_m)) throw ParameterError("NbvSetup: target_offset_m is NaN");
  State& s = *state_;
  s.store = &store;
  s.pose = pose;
  s.params = params;
  s.threaded = threaded;
  s.kept = scene;
  const Eigen::Vector3d& x = pose.position_m;
  if (!x.allFinite() || !std::isfinite(pose.yaw_rad)) {
    throw ParameterError("pose: every coordinate and the yaw must be finite numbers, got " + formatValue(x.x()) +
                         "," + formatValue(x.y()) + "," + formatValue(x.z()) + "," + formatValue(pose.yaw_rad));
  }
  if (scene != nullptr && scene->resolution() != store.resolution()) {
    throw ParameterError("planNextBestView: the scene's resolution " + formatValue(scene->resolution()) +
                         " m differs from the store's " + formatValue(store.resolution()) + " m");
  }
  auto t = Clock::now();
  s.ground = GroundMap(store, params.ground(), threaded);
  s.timings.ground_ms = msSince(t);
  const GroundMap& g = s.ground;
  const Eigen::Vector2i cell = g.cellOf(x.x(), x.y());
  if (!g.inside(cell.x(), cell.y())) {
    const Eigen::Vector2d lo = g.cellCentre(0, 0), hi = g.cellCentre(g.width() - 1, g.height() - 1);
    throw ParameterError("pose: (" + formatValue(x.x()) + ", " + formatValue(x.y()) +
                         ") lies outside the map's ground grid x in [" + formatValue(lo.x()) + ", " +
                         formatValue(hi.x()) + "], y in [" + formatValue(lo.y()) + ", " + formatValue(hi.y()) + "]");
  }
  if (g.cell(cell.x(), cell.y()) == GroundCell::kObstacle ||
      store.state(store.indexOf(x)) == VoxelState::kOccupied) {
    throw ParameterError("pose: (" + formatValue(x.x()) + ", " + formatValue(x.y()) + ", " + formatValue(x.z()) +
                         ") lies inside an obstacle (floor at z = " + formatValue(g.floorZ()) + " m)");
  }
  t = Clock::now();
  s.paths = PathCostField(g, cell, params.sampler.robot_radius_m);
  s.timings.path_ms = msSince(t);
  if (scene == nullptr && target_offset_m >= 0.0) {
    t = Clock::now();
    s.built = plannerScene(s, target_offset_m, false);
    s.built_offset_m = target_offset_m;
    s.timings.visibility_ms = msSince(t);
  }
  s.timings.total_ms = msSince(start);
}

NbvSetup::~NbvSetup() = default;
NbvSetup::NbvSetup(NbvSetup&&) noexcept = default;
NbvSetup& NbvSetup::operator=(NbvSetup&&) noexcept = default;

namespace {

NbvSetup::State& consume(NbvSetup::State* s) {
  if (s == nullptr) throw ParameterError("planNextBestView: the NbvSetup was already used by a plan");
  return *s;
}

}  // namespace

const GroundMap& NbvSetup::ground() const { return consume(state_.get()).ground; }
const NbvTimings& NbvSetup::timings() const { return consume(state_.get()).timings; }

NbvResult planNextBestView(NbvSetup&& setup, const FrontierResult& frontiers, std::uint64_t seed,
                           std::vector<ViewSample>* samples) {
  const std::unique_ptr<NbvSetup::State> state = std::move(setup.state_);
  NbvSetup::State& s = consume(state.get());
  return plan(s, representativeTargets(*s.store, frontiers.representatives), seed, samples, nullptr);
}

NbvResult planNextBestView(NbvSetup&& setup, const std::vector<FrontierPatch>& patches, std::uint64_t seed,
                           std::vector<ViewSample>* samples) {
  const std::unique_ptr<NbvSetup::State> state = std::move(setup.state_);
  NbvSetup::State& s = consume(state.get());
  const NbvParams& params = s.params;
  RayGainParams rg;
  rg.fov_h_rad = params.sampler.sensor.fov_h_rad;
  rg.fov_v_rad = params.sampler.sensor.fov_v_rad;
  rg.range_m = params.sampler.sensor.range_m;
  rg.ray_spacing_rad = params.ray_spacing_rad;
  validateRayGainParams(rg);
  auto gain = [&](const std::vector<SensorPose>& poses) {
    const std::vector<std::uint64_t> g = rayCastGains(*s.store, poses, rg, s.threaded);
    return std::vector<double>(g.begin(), g.end());
  };
  return plan(s, patchTargets(patches), seed, samples, gain);
}

NbvResult planNextBestView(const VoxelStore& store, const FrontierResult& frontiers, const RobotPose& pose,
                           const NbvParams& params, std::uint64_t seed, std::vector<ViewSample>* samples,
                           bool threaded, const Visibility* scene) {
  return planNextBestView(NbvSetup(store, pose, params, -1.0, threaded, scene), frontiers, seed, samples);
}

NbvResult planNextBestView(const VoxelStore& store, const std::vector<FrontierPatch>& patches, const RobotPose& pose,
                           const NbvParams& params, std::uint64_t seed, std::vector<ViewSample>* samples,
                           bool threaded, const Visibility* scene) {
  return planNextBestView(NbvSetup(store, pose, params, -1.0, threaded, scene), patches, seed, samples);
}

double representativeTargetOffset(double resolution_m) {
  // A hair more than the bound: p's own rounding and the centre's.
  return 1.5 * std::sqrt(3.0) * resolution_m * (1.0 + 1e-6);
}

double patchTargetOffset(const ClusterParams& cluster) {
  // The clustering's relative tolerance is 1e-9; the centroid's sum rounds a little too.
  return cluster.radius_m * (1.0 + 1e-6);
}

NbvDecision decideNextBestView(const VoxelStore& store, const RobotPose& pose, NbvMethod method,
                               const NbvParams& params, std::uint64_t seed, bool threaded,
                               const PipelineParams& pipeline, const FreeSpaceParams& free_space,
                               const Visibility* scene) {
  const auto start = std::chrono::steady_clock::now();
  NbvDecision d;
  d.method = method;
  const bool surface = method == NbvMethod::kSurface;
  const double offset =
      surface ? representativeTargetOffset(store.resolution()) : patchTargetOffset(free_space.cluster);
  std::optional<NbvSetup> setup;
  invokeBoth(
      threaded,
      [&] {
        if (surface) {
          d.frontiers = Pipeline(pipeline).run(store, threaded);
          d.detection_ms = d.frontiers.total_ms;
        } else {
          d.free_space = runFreeSpacePipeline(store, free_space, threaded);
          d.detection_ms = d.free_space.total_ms;
        }
      },
      [&] { setup.emplace(store, pose, params, offset, threaded, scene); });
  d.plan = surface ? planNextBestView(std::move(*setup), d.frontiers, seed)
                   : planNextBestView(std::move(*setup), d.free_space.patches, seed);
  d.total_ms = msSince(start);
  return d;
}

}  // namespace surfront
