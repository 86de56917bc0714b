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
#include <unordered_map>


#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/planner/path_cost.h>
#include <surfront/planner/tour.h>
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
  v.push_back(param("ground.seen_floor", "bool",
                    "true: a column whose floor was seen with nothing on it is traversable though its band was not "
                    "all seen (the sensor sees the floor metres farther than the band above it)",
                    0, 1, &P::seen_floor_traversable));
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
  v.push_back(param("sampling.feasible_distance", "bool",
                    "true: l only where the target is in range and in the vertical FOV (a floor target is below it "
                    "nearer than 1.3 m); false: all of [r_min, r_max], the paper's",
                    0, 1, &S::feasible_distance));
  v.push_back(param("utility.gamma", "1", "0.35: the paper's value", 0, 1, &P::gamma));
  v.push_back(param("ff.ray_spacing_rad", "rad", "2 deg: rays 0.12 m apart at 3.5 m, about one voxel", 1e-4, std::numbers::pi,
                    &P::ray_spacing_rad));
  v.push_back(choiceParam<P>("planner.gain", {"paper", "probes"},
                             "probes: the Unknown cells beyond the frontiers a view's rays reach, which a view that "
                             "grazes a frontier does not (paper: Eq. 1's visible frontier length)",
                             &P::gain));
  v.push_back(choiceParam<P>("planner.mode", {"greedy", "tour"},
                             "tour: the first stop of a tour over the target clusters, so none near the robot is "
                             "left for a long trip back (greedy: the best U, the paper's)",
                             &P::mode));
  v.push_back(param("planner.min_gain", "cells", "3: a view predicted to reveal fewer cells is not worth the trip; the last percent of a room needs views of 3 or 4", 0,
                    1e9, &P::min_gain));
  v.push_back(param("planner.min_gain_per_m", "cells/m",
                    "0.5 per metre: the tail of a mission otherwise drives across the map for a few cells", 0, 1e9,
                    &P::min_gain_per_m));
  v.push_back(param("planner.tour_cluster_radius_m", "m",
                    "1 m: targets one view can see together (a third of the sensor's range) are one stop", 1e-3, 1e3,
                    &P::tour_cluster_radius_m));
  auto probe = [&](std::string name, std::string unit, std::string reason, double min, double max, auto member) {
    v.push_back(nestedParam(memberParam<ProbeGainParams>(std::move(name), std::move(unit), std::move(reason), min,
                                                         max, member),
                            &P::probe));
  };
  probe("gain.depth_m", "m", "0.4 m: the continuation one look at a frontier maps at the sensor's range", 1e-3, 10,
        &ProbeGainParams::depth_m);
  probe("gain.across", "count", "3: probes at the middle and both ends of a representative's piece", 1, 64,
        &ProbeGainParams::across);
  probe("gain.max_incidence_rad", "rad", "80 deg: a ray more grazing than this returns too few points to map a surface",
        1e-3, std::numbers::pi / 2, &ProbeGainParams::max_incidence_rad);
  probe("gain.max_unknown_m", "m",
        "3.5 m, the range: the Unknown space between a view and a frontier is mostly free", 0, 100,
        &ProbeGainParams::max_unknown_m);
  probe("gain.open_weight", "1",
        "0.3: a probe with no mapped surface behind it may be open air, whose ray returns nothing and maps nothing",
        0, 1, &ProbeGainParams::open_weight);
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

// NbvResult::approaches: per target without a view, the reachable C_free cell nearest to it.
std::vector<NbvResult::Approach> approaches(const NbvSetup::State& s, const std::vector<ViewTarget>& targets,
                                            const std::vector<std::uint32_t>& viewless) {
  const GroundMap& g = s.ground;
  const double radius = s.params.sampler.robot_radius_m;
  std::vector<Eigen::Vector2i> cells;
  for (int cy = 0; cy < g.height(); ++cy) {
    for (int cx = 0; cx < g.width(); ++cx) {
      if (s.paths.reachable(cx, cy) && g.inCFree(cx, cy, radius)) cells.emplace_back(cx, cy);
    }
  }
  std::vector<NbvResult::Approach> out;
  if (cells.empty()) return out;
  std::unordered_map<std::uint32_t, std::size_t> index_of;
  for (std::size_t i = 0; i < targets.size(); ++i) index_of.emplace(targets[i].id, i);
  for (std::uint32_t id : viewless) {
    const ViewTarget& t = targets[index_of.at(id)];
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector2i at = cells.front();
    for (const Eigen::Vector2i& c : cells) {
      const double d2 = (g.cellCentre(c.x(), c.y()) - t.p.head<2>()).squaredNorm();
      if (d2 < best) {
        best = d2;
        at = c;
      }
    }
    NbvResult::Approach a;
    a.target_id = id;
    a.target_p = t.p;
    const Eigen::Vector2d xy = g.cellCentre(at.x(), at.y());
    const Eigen::Vector2d to = t.p.head<2>() - xy;
    a.pose.position_m = Eigen::Vector3d(xy.x(), xy.y(), g.floorZ() + s.params.sampler.sensor_height_m);
    a.pose.yaw_rad = to.squaredNorm() > 0 ? std::atan2(to.y(), to.x()) : s.pose.yaw_rad;
    a.cost_m = s.paths.cost(at.x(), at.y());
    a.distance_m = std::sqrt(best);
    out.push_back(a);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const NbvResult::Approach& a, const NbvResult::Approach& b) { return a.cost_m < b.cost_m; });
  constexpr std::size_t kMaxApproaches = 32;
  if (out.size() > kMaxApproaches) out.resize(kMaxApproaches);
  for (NbvResult::Approach& a : out) {
    const Eigen::Vector2i c = g.cellOf(a.pose.position_m.x(), a.pose.position_m.y());
    a.path = s.paths.path(c.x(), c.y());
  }
  return out;
}

// kTour: clusters the targets (planner.tour_cluster_radius_m), takes each cluster's best view (the
// largest gain, then the better utility, then the lower index), orders them into an open tour from the
// robot over path costs plus turning, and returns the index (into `valid`) of its first stop. Fills
// r->tour and r->tour_cost_m.
std::size_t tourFirst(const NbvSetup::State& s, const std::vector<ViewTarget>& targets,
                      const std::vector<ScoredView>& valid, NbvResult* r) {
  const NbvParams& params = s.params;
  std::vector<Eigen::Vector3d> points;
  points.reserve(targets.size());
  for (const ViewTarget& t : targets) points.push_back(t.p);
  const std::vector<int> cluster = clusterPoints(points, params.tour_cluster_radius_m);
  const int clusters = cluster.empty() ? 0 : *std::max_element(cluster.begin(), cluster.end()) + 1;
  std::vector<std::ptrdiff_t> best(static_cast<std::size_t>(clusters), -1);
  auto better = [&](std::size_t a, std::size_t b) {
    if (valid[a].info_raw != valid[b].info_raw) return valid[a].info_raw > valid[b].info_raw;
    return valid[a].utility > valid[b].utility;
  };
  for (std::size_t i = 0; i < valid.size(); ++i) {
    std::ptrdiff_t& b = best[static_cast<std::size_t>(cluster[valid[i].target])];
    if (b < 0 || better(i, static_cast<std::size_t>(b))) b = static_cast<std::ptrdiff_t>(i);
  }
  std::vector<std::size_t> stops;
  for (std::ptrdiff_t b : best)
    if (b >= 0) stops.push_back(static_cast<std::size_t>(b));
  if (stops.size() == 1) {
    r->tour = {valid[stops[0]].pose};
    r->tour_cost_m = valid[stops[0]].cost_m;
    return stops[0];
  }
  const GroundMap& g = s.ground;
  std::vector<Eigen::Vector2i> cells{s.paths.start()};
  std::vector<double> yaws{s.pose.yaw_rad};
  for (std::size_t i : stops) {
    cells.push_back(g.cellOf(valid[i].pose.position_m.x(), valid[i].pose.position_m.y()));
    yaws.push_back(valid[i].pose.yaw_rad);
  }
  const std::vector<double> path = pathCostMatrix(g, cells, params.sampler.robot_radius_m, s.threaded);
  // Turning in place costs the distance the robot would have driven meanwhile.
  const double turn_m_per_rad = params.linear_speed_mps / params.angular_speed_radps;
  const std::size_t n = cells.size();
  std::vector<double> cost(n * n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      cost[i * n + j] = path[i * n + j] + turn_m_per_rad * std::abs(std::remainder(yaws[j] - yaws[i], 2.0 * std::numbers::pi));
    }
  }
  const TourResult tour = solveOpenTour(cost, static_cast<int>(stops.size()));
  r->tour_cost_m = tour.cost;
  for (int k : tour.order) r->tour.push_back(valid[stops[static_cast<std::size_t>(k)]].pose);
  return stops[static_cast<std::size_t>(tour.order.front())];
}

NbvResult plan(NbvSetup::State& s, const std::vector<ViewTarget>& targets, std::uint64_t seed,
               std::vector<ViewSample>* samples, const GainFn& gain, const ProbeGain* probe) {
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
  const SensorModel& sensor = params.sampler.sensor;
  const bool probes = probe != nullptr;
  // kPaper: the representatives each view sees (Eq. 1); the probe gain and the baseline's ray-cast gain
  // replace I.
  const TargetGrid in_range(probes ? std::vector<ViewTarget>{} : targets, sensor.range_m);
  // Alg. 1 in batches: each takes the targets not yet processed, in ascending distance, until n_q
  // views. Greedy stops at the first batch with a valid view (the paper's plan, whenever its one batch
  // has one); the tour wants a view for every target it can get, so it goes on until every target is
  // processed. Only when no target has a valid view is the plan empty.
  const std::vector<std::uint32_t> order = GroundViewSampler::order(targets, x);
  std::vector<std::uint8_t> has_view(targets.size(), 0);
  std::size_t processed = 0;  // targets of `order` processed so far
  std::size_t sampled_total = 0, low_gain = 0;
  double best_gain = 0.0;
  std::vector<ScoredView> valid;
  std::vector<std::vector<std::uint32_t>> valid_seen;
  double sampling_ms = 0.0, scoring_ms = 0.0;
  for (std::uint64_t batch = 0; processed < order.size(); ++batch) {
    auto t_batch = Clock::now();
    std::vector<ViewTarget> rest;
    for (std::size_t k = processed; k < order.size(); ++k) rest.push_back(targets[order[k]]);
    std::vector<ViewSample> batch_samples;
    const std::uint64_t batch_seed = batch == 0 ? seed : seed ^ (0x9E3779B97F4A7C15ULL * batch);
    const std::vector<SampledView> sampled =
        sampler.sample(rest, x, batch_seed, samples != nullptr ? &batch_samples : nullptr);
    if (samples != nullptr) {
      for (ViewSample& vs : batch_samples) {
        vs.target = order[processed + vs.target];
        samples->push_back(vs);
      }
    }
    // `rest` is in ascending distance already, so Alg. 1 took it in order: every target of it when it
    // found fewer than n_q views, else those up to the last one with a view.
    std::size_t took = rest.size();
    if (sampled.size() >= static_cast<std::size_t>(params.sampler.n_q)) {
      took = 0;
      for (const SampledView& sv : sampled) took = std::max<std::size_t>(took, sv.target + 1);
    }
    sampling_ms += msSince(t_batch);
    t_batch = Clock::now();
    std::vector<ScoredView> scored(sampled.size());
    auto score = [&](std::size_t i) {
      ScoredView& sv = scored[i];
      sv.pose = sampled[i].pose;
      sv.target = order[processed + sampled[i].target];
      if (!probes) {
        sv.visible = visibleTargets(sv.pose, targets, in_range, sensor, visibility);
        sv.info_raw = visibleLength(sv.visible, targets);
      }
      const Eigen::Vector2i c = g.cellOf(sv.pose.position_m.x(), sv.pose.position_m.y());
      sv.cost_m = paths.cost(c.x(), c.y());
    };
    if (threaded) parallelFor(std::size_t{0}, scored.size(), score);
    else for (std::size_t i = 0; i < scored.size(); ++i) score(i);
    std::vector<SensorPose> poses;
    for (const auto& sv : scored) poses.push_back(sv.pose);
    std::vector<std::vector<std::uint32_t>> seen;
    if (probes) {
      const std::vector<double> gains = probe->gains(poses, &seen, threaded);
      for (std::size_t i = 0; i < scored.size(); ++i) {
        scored[i].info_raw = gains[i];
        // The targets whose probes it sees.
        std::vector<std::uint32_t>& vis = scored[i].visible;
        for (std::uint32_t c : seen[i]) {
          for (std::uint32_t ti : probe->targetsOf(c)) vis.push_back(ti);
        }
        std::sort(vis.begin(), vis.end());
        vis.erase(std::unique(vis.begin(), vis.end()), vis.end());
      }
    } else if (gain) {
      const std::vector<double> gains = gain(poses);
      for (std::size_t i = 0; i < scored.size(); ++i) scored[i].info_raw = gains[i];
    }
    // Views predicted to reveal too little are not valid (the probe and ray-cast gains count cells).
    const bool filter = (probes || gain) && (params.min_gain > 0.0 || params.min_gain_per_m > 0.0);
    for (std::size_t i = 0; i < scored.size(); ++i) {
      best_gain = std::max(best_gain, scored[i].info_raw);
      if (filter && (scored[i].info_raw < params.min_gain ||
                     scored[i].info_raw < params.min_gain_per_m * scored[i].cost_m)) {
        ++low_gain;
        continue;
      }
      has_view[scored[i].target] = 1;
      valid.push_back(std::move(scored[i]));
      valid_seen.push_back(probes ? std::move(seen[i]) : std::vector<std::uint32_t>{});
    }
    scoring_ms += msSince(t_batch);
    sampled_total += sampled.size();
    processed += took;
    if (took == 0) break;  // cannot happen (n_q >= 1), but never loop without progress
    if (params.mode == NbvMode::kGreedy && !valid.empty()) break;
  }
  r.timings.sampling_ms = sampling_ms;
  r.low_gain_views = low_gain;
  for (std::size_t k = 0; k < processed; ++k)
    if (!has_view[order[k]]) r.viewless.push_back(targets[order[k]].id);
  std::sort(r.viewless.begin(), r.viewless.end());
  if (sampled_total == 0) {
    r.reason = "no reachable view: none of the " + std::to_string(targets.size()) +
               " frontier targets has a sampled view in C_free reachable from the pose";
  } else if (valid.empty()) {
    r.reason = "no view worth a trip: of the " + std::to_string(sampled_total) + " views sampled for the " +
               std::to_string(targets.size()) + " targets the best is predicted to reveal " + formatValue(best_gain) +
               " cells, and none reveals planner.min_gain (" + formatValue(params.min_gain) +
               ") cells and planner.min_gain_per_m (" + formatValue(params.min_gain_per_m) + ") per metre of its path";
  }
  t = Clock::now();
  if (valid.empty()) {
    r.approaches = approaches(s, targets, r.viewless);
    r.timings.utility_ms = scoring_ms;
    finish();
    return r;
  }
  // Ranked best first; the seen probes follow their views.
  std::vector<std::size_t> rank(valid.size());
  for (std::size_t i = 0; i < rank.size(); ++i) rank[i] = i;
  {
    std::vector<ScoredView> tagged = valid;
    for (std::size_t i = 0; i < tagged.size(); ++i) tagged[i].target = static_cast<std::uint32_t>(i);
    rankViews(tagged, params.gamma);
    for (std::size_t i = 0; i < tagged.size(); ++i) {
      rank[i] = tagged[i].target;
      valid[rank[i]].info = tagged[i].info;
      valid[rank[i]].cost = tagged[i].cost;
      valid[rank[i]].utility = tagged[i].utility;
    }
  }
  r.timings.utility_ms = scoring_ms + msSince(t);
  if (params.mode == NbvMode::kTour && valid.size() > 1) {
    const auto t_tour = Clock::now();
    const std::size_t first = tourFirst(s, targets, valid, &r);
    // The tour's first stop leads, the rest keep their rank.
    std::stable_partition(rank.begin(), rank.end(), [&](std::size_t i) { return i == first; });
    r.timings.tour_ms = msSince(t_tour);
  }
  for (std::size_t i : rank) {
    const ScoredView& sv = valid[i];
    NbvView v;
    v.pose = sv.pose;
    v.target_id = targets[sv.target].id;
    v.info = sv.info;
    v.cost = sv.cost;
    v.utility = sv.utility;
    v.info_raw = sv.info_raw;
    v.cost_m = sv.cost_m;
    for (std::uint32_t k : sv.visible) v.visible.push_back(targets[k].id);
    for (std::uint32_t c : valid_seen[i]) v.seen_cells.push_back(probe->probes()[c]);
    r.views.push_back(std::move(v));
  }
  const Eigen::Vector2i best = g.cellOf(r.views[0].pose.position_m.x(), r.views[0].pose.position_m.y());
  r.path = paths.path(best.x(), best.y());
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
  probe.validate();
}

GroundMapParams NbvParams::ground() const {
  GroundMapParams g;
  g.floor_z_m = floor_z_m;
  g.estimate_floor = estimate_floor;
  g.unknown_clearance_m = unknown_clearance_m;
  g.seen_floor_traversable = seen_floor_traversable;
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
    t.normal = r.n;
    t.tangent = r.f_grad;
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
    t.normal = p.n;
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
  const std::vector<ViewTarget> targets = representativeTargets(*s.store, frontiers.representatives);
  if (s.params.gain == NbvGain::kPaper) return plan(s, targets, seed, samples, nullptr, nullptr);
  const ProbeGain probe(*s.store, targets, s.params.sampler.sensor, s.params.probe);
  return plan(s, targets, seed, samples, nullptr, &probe);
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
  return plan(s, patchTargets(patches), seed, samples, gain, nullptr);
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
