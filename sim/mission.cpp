#include <surfront/sim/mission.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>
#include <unordered_map>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/kernels/free_space_tracker.h>
#include <surfront/kernels/frontier_tracker.h>
#include <surfront/visibility/visibility.h>

namespace surfront {
namespace {

using Clock = std::chrono::steady_clock;

double wrapYaw(double a) {
  a = std::fmod(a + std::numbers::pi, 2 * std::numbers::pi);
  if (a < 0) a += 2 * std::numbers::pi;
  return a - std::numbers::pi;
}

std::uint64_t stepSeed(std::uint64_t seed, std::uint64_t step) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ULL + step + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::size_t countVoxels(const VoxelSet& s) { return s.voxels.size(); }

// Ranks from 1, ties given their mean rank.
std::vector<double> ranks(const std::vector<double>& v) {
  std::vector<std::size_t> order(v.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return v[a] < v[b]; });
  std::vector<double> r(v.size());
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i;
    while (j + 1 < order.size() && v[order[j + 1]] == v[order[i]]) ++j;
    const double mean = 0.5 * static_cast<double>(i + j) + 1.0;
    for (std::size_t k = i; k <= j; ++k) r[order[k]] = mean;
    i = j + 1;
  }
  return r;
}

}  // namespace

double spearman(const std::vector<double>& x, const std::vector<double>& y) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (x.size() != y.size() || x.size() < 3) return nan;
  const std::vector<double> rx = ranks(x), ry = ranks(y);
  const double n = static_cast<double>(x.size());
  const double mean = 0.5 * (n + 1.0);
  double sxy = 0, sxx = 0, syy = 0;
  for (std::size_t i = 0; i < rx.size(); ++i) {
    sxy += (rx[i] - mean) * (ry[i] - mean);
    sxx += (rx[i] - mean) * (rx[i] - mean);
    syy += (ry[i] - mean) * (ry[i] - mean);
  }
  if (!(sxx > 0 && syy > 0)) return nan;
  return sxy / std::sqrt(sxx * syy);
}

double longestNoGain(const std::vector<TrajectoryPoint>& trajectory, double rise, double until) {
  // Two pointers over the scans, whose coverage never falls: for each start i, the farthest scan j
  // before coverage reaches `until` whose coverage is less than `rise` above i's.
  double longest = 0.0;
  std::size_t j = 0;
  for (std::size_t i = 0; i < trajectory.size(); ++i) {
    if (trajectory[i].coverage >= until) break;
    j = std::max(j, i);
    while (j + 1 < trajectory.size() && trajectory[j + 1].coverage < until &&
           trajectory[j + 1].coverage - trajectory[i].coverage < rise) {
      ++j;
    }
    longest = std::max(longest, trajectory[j].distance_m - trajectory[i].distance_m);
  }
  return longest;
}

namespace {

// One mission's state: the robot, the simulated clock and the map.
class Runner {
 public:
  Runner(const World& world, const WorldTracer& tracer, const GroundTruth& truth, const MissionParams& p)
      : world_(world), tracer_(tracer), truth_(truth), p_(p), mapper_(MapperOptions{p.resolution_m, p.clear_max_range, p.record_scans}),
        spec_(p.sensor()), lifecycle_(p.lifecycle), sf_tracker_(p.pipeline),
        ff_tracker_(p.free_space) {
    result_.world = world.name;
    result_.method = p.method;
    result_.seed = p.seed;
    result_.observable = truth.observable().size();
    result_.sensor_height_m = p.nbv.sampler.sensor_height_m;
    xy_ = world.start;
    yaw_ = world.start_yaw;
    // The centres of the first and last layer of the ground map's band, for clearing the robot's
    // footprint layer by layer.
    const auto [z_lo, z_hi] = bandLayers(world.floor_z, p.nbv.step_height_m, p.nbv.robot_height_m, p.resolution_m);
    band_lo_ = (z_lo + 0.5) * p.resolution_m;
    band_hi_ = (z_hi + 0.5) * p.resolution_m;
    plan_radius_ = p.nbv.sampler.robot_radius_m + p.safety_margin_m;
  }

  MissionResult run(const MissionProgress& progress, Mapper* final_map) {
    checkCollision(xy_);
    // The area the robot is placed in is known free, as exploration planners assume at the start
    // (the sensor cannot see the band below it within about a metre): the robot's band is cleared
    // within start_clear_radius_m, in the columns the world leaves free (whose whole cell is clear of
    // its geometry), so that a start in a corridor knows the corridor around it too.
    const double cell_half_diagonal = 0.5 * std::sqrt(2.0) * p_.resolution_m;
    mapper_.clearCylinder(xy_, p_.start_clear_radius_m, band_lo_, band_hi_, [&](const Eigen::Vector2d& c) {
      return truth_.clearance(c) > cell_half_diagonal;
    });
    scan();
    // The mission starts with one full turn in place.
    rotateBy(2 * std::numbers::pi);
    int quiet_steps = 0;
    for (int step = 0;; ++step) {
      if (step >= p_.max_steps) {
        finish("max_steps", "reached " + std::to_string(p_.max_steps) + " decision steps");
        break;
      }
      if (t_ >= p_.max_time_s) {
        finish("max_time", "reached " + std::to_string(p_.max_time_s) + " s of simulated time");
        break;
      }
      StepRecord rec;
      if (!(p_.method == ExploreMethod::kOracle ? visitOracleView(step, rec) : decide(step, rec))) break;
      result_.steps.push_back(rec);
      if (progress) progress(result_.steps.back(), result_);
      quiet_steps = rec.changed < p_.min_change ? quiet_steps + 1 : 0;
      if (quiet_steps >= p_.no_progress_steps) {
        finish("no_progress", std::to_string(quiet_steps) + " consecutive steps changed fewer than " +
                                  std::to_string(p_.min_change) + " map voxels");
        break;
      }
    }
    mapper_.refresh(p_.threaded);
    result_.coverage = truth_.coverage(mapper_.store());
    for (const Landmark& l : world_.landmarks) {
      LandmarkCoverage lc;
      lc.name = l.name;
      lc.sides = truth_.coverageBySide(mapper_.store(), l.box, &lc.coverage);
      result_.landmarks.push_back(lc);
    }
    result_.distance_m = dist_;
    result_.time_s = t_;
    std::vector<double> predicted, realised;
    for (const StepRecord& st : result_.steps) {
      if (st.views == 0) continue;  // the last decision, which found nothing to do
      predicted.push_back(st.predicted_gain);
      realised.push_back(static_cast<double>(st.new_covered));
    }
    result_.gain_rank_correlation = spearman(predicted, realised);
    result_.longest_no_gain_m = longestNoGain(result_.trajectory, 0.01, 0.95);
    result_.distance_after_95_m = std::numeric_limits<double>::quiet_NaN();
    for (const TrajectoryPoint& tp : result_.trajectory) {
      if (tp.coverage >= 0.95) {
        result_.distance_after_95_m = dist_ - tp.distance_m;
        break;
      }
    }
    for (const TargetSite& site : lifecycle_.sites()) {
      if (!site.unresolvable) continue;
      result_.unresolvable_sites.push_back(site);
      result_.unresolvable_reasons.push_back(lifecycle_.reason(site));
    }
    result_.compute_s = compute_ms_ / 1000.0;
    if (final_map != nullptr) *final_map = std::move(mapper_);
    return std::move(result_);
  }

 private:
  void finish(const std::string& why, const std::string& detail) {
    result_.termination = why;
    result_.termination_detail = detail;
  }

  Eigen::Vector3d sensorOrigin() const {
    return {xy_.x(), xy_.y(), world_.floor_z + p_.nbv.sampler.sensor_height_m};
  }

  void checkCollision(const Eigen::Vector2d& xy) {
    // One body-grid cell of tolerance: the rasterised world is conservative by up to that much.
    if (truth_.collides(xy, truth_.params().collision_cell_m)) {
      if (result_.collisions == 0) {
        std::ostringstream s;
        s << "at t = " << t_ << " s, (" << xy.x() << ", " << xy.y() << "): clearance " << truth_.clearance(xy)
          << " m < robot radius " << p_.nbv.sampler.robot_radius_m << " m";
        result_.first_collision = s.str();
      }
      ++result_.collisions;
    }
  }

  void scan() {
    const auto t0 = Clock::now();
    const DepthScan s = renderDepth(tracer_, spec_, sensorOrigin(), yaw_, 0.0,
                                    stepSeed(p_.seed ^ 0x5CA11ULL, result_.scans), p_.threaded);
    const IntegrateStats st = mapper_.integrate(s, spec_.range_m);
    std::size_t changed = st.changed;
    changed += mapper_.clearCylinder(xy_, p_.nbv.sampler.robot_radius_m, band_lo_, band_hi_);
    step_changed_ += changed;
    ++result_.scans;
    const double ms = msSince(t0);
    step_map_ms_ += ms;
    compute_ms_ += ms;
    TrajectoryPoint tp{t_, Eigen::Vector3d(xy_.x(), xy_.y(), yaw_), dist_, truth_.coverage(mapper_.store())};
    result_.trajectory.push_back(tp);
  }

  // Advances the clock by `duration`, calling `at(fraction)` to place the robot before each scan that
  // falls due and at the end. Returns false when `after_scan` asks to stop (the robot stays where the
  // last scan was taken).
  template <typename At, typename AfterScan>
  bool advance(double duration, At&& at, AfterScan&& after_scan) {
    const double t_start = t_;
    const double t_end = t_ + duration;
    while (next_scan_ <= t_end) {
      t_ = next_scan_;
      at(duration > 0 ? (t_ - t_start) / duration : 1.0);
      scan();
      next_scan_ += p_.scan_interval_s;
      if (!after_scan()) return false;
    }
    t_ = t_end;
    at(1.0);
    return true;
  }

  void rotateBy(double angle) {
    const double yaw0 = yaw_;
    const double duration = std::abs(angle) / p_.nbv.angular_speed_radps;
    advance(duration, [&](double f) { yaw_ = wrapYaw(yaw0 + f * angle); }, [] { return true; });
  }

  void rotateTo(double yaw) { rotateBy(wrapYaw(yaw - yaw_)); }

  // Whether the map now shows an obstacle within the body (with part of the margin) of the rest of
  // the path.
  bool blocked(const std::vector<Eigen::Vector2d>& rest) const {
    const VoxelStore& store = mapper_.store();
    VoxelAccessor acc(store);
    const double res = store.resolution();
    const double r = plan_radius_ - 0.75 * res;
    const int n = static_cast<int>(std::ceil(r / res)) + 1;
    // The ground map's band layers.
    const int z_lo = store.indexOf(Eigen::Vector3d(0, 0, band_lo_)).z();
    const int z_hi = store.indexOf(Eigen::Vector3d(0, 0, band_hi_)).z();
    for (std::size_t i = 0; i + 1 < rest.size(); ++i) {
      const Eigen::Vector2d a = rest[i], b = rest[i + 1];
      const int samples = std::max(1, static_cast<int>(std::ceil((b - a).norm() / res)));
      for (int k = 0; k <= samples; ++k) {
        const Eigen::Vector2d q = a + (b - a) * (static_cast<double>(k) / samples);
        const Index3 c = store.indexOf(Eigen::Vector3d(q.x(), q.y(), band_lo_));
        for (int dy = -n; dy <= n; ++dy) {
          for (int dx = -n; dx <= n; ++dx) {
            const Eigen::Vector3d cc = store.centre(Index3(c.x() + dx, c.y() + dy, 0));
            if ((cc.head<2>() - q).squaredNorm() >= r * r) continue;
            for (int z = z_lo; z <= z_hi; ++z) {
              if (acc.occupied(Index3(c.x() + dx, c.y() + dy, z))) return true;
            }
          }
        }
      }
    }
    return false;
  }

  // Drives along the waypoints (the first is the robot's position), turning in place at each corner.
  // Returns false when a scan on the way showed the rest of the path blocked.
  bool followUnchecked(const std::vector<Eigen::Vector2d>& waypoints) { return follow(waypoints, false); }

  bool follow(const std::vector<Eigen::Vector2d>& waypoints, bool check_blocked = true) {
    for (std::size_t i = 1; i < waypoints.size(); ++i) {
      const Eigen::Vector2d a = xy_, b = waypoints[i];
      const double len = (b - a).norm();
      if (len < 1e-9) continue;
      rotateTo(std::atan2(b.y() - a.y(), b.x() - a.x()));
      const double d0 = dist_;
      double checked = 0.0;  // collision checks every body-grid cell along the segment
      const double check_step = truth_.params().collision_cell_m;
      auto at = [&](double f) {
        const double s = f * len;
        for (; checked <= s; checked += check_step) checkCollision(a + (b - a) * (checked / len));
        xy_ = a + (b - a) * f;
        dist_ = d0 + s;
      };
      auto still_clear = [&] {
        if (!check_blocked) return true;
        std::vector<Eigen::Vector2d> rest{xy_};
        rest.insert(rest.end(), waypoints.begin() + static_cast<std::ptrdiff_t>(i), waypoints.end());
        return !blocked(rest);
      };
      if (!advance(len / p_.nbv.linear_speed_mps, at, still_clear)) return false;
      checkCollision(xy_);
    }
    return true;
  }

  // Brings the store up to date and records the decision's step, clock, distance, coverage and map.
  const VoxelStore& beginStep(int step, StepRecord& rec) {
    mapper_.refresh(p_.threaded);
    const VoxelStore& store = mapper_.store();
    rec.step = step;
    rec.time_s = t_;
    rec.distance_m = dist_;
    rec.coverage = truth_.coverage(store);
    rec.occupied = store.occupiedCount();
    rec.free = store.freeCount();
    rec.exposed = store.exposedVoxels().size();
    return store;
  }

  // Runs `act` (the robot's motion and scans for one step) and records what it did to the map: voxels
  // changed, observable voxels newly covered, the mapping time. The store is up to date afterwards.
  template <class Act>
  void measure(StepRecord& rec, Act&& act) {
    step_changed_ = 0;
    step_map_ms_ = 0.0;
    const std::size_t covered_before = truth_.coveredCount(mapper_.store());
    act();
    rec.changed = step_changed_;
    mapper_.refresh(p_.threaded);
    const std::size_t covered_after = truth_.coveredCount(mapper_.store());
    rec.new_covered = covered_after > covered_before ? covered_after - covered_before : 0;
    rec.map_ms = step_map_ms_;
  }

  // --method oracle: drives to the next view of the clairvoyant tour (planned at the first step) and
  // looks from it. The mission completes when the goal coverage is reached or the tour ends.
  bool visitOracleView(int step, StepRecord& rec) {
    beginStep(step, rec);
    if (!oracle_) {
      const auto t0 = Clock::now();
      oracle_ = planOracle(world_, tracer_, truth_, spec_, p_.nbv.sampler.sensor_height_m, p_.oracle, p_.threaded);
      rec.plan.total_ms = msSince(t0);
      compute_ms_ += rec.plan.total_ms;
    }
    if (rec.coverage >= p_.oracle.coverage_goal) {
      finish("complete", "the oracle reached its goal coverage " + formatValue(p_.oracle.coverage_goal));
      result_.steps.push_back(rec);
      return false;
    }
    if (next_oracle_view_ >= oracle_->views.size()) {
      finish("complete", "the oracle's tour of " + std::to_string(oracle_->views.size()) +
                             " views ended (predicted coverage " + formatValue(oracle_->predicted_coverage) + ")");
      result_.steps.push_back(rec);
      return false;
    }
    const OracleView& v = oracle_->views[next_oracle_view_++];
    rec.views = oracle_->views.size() - next_oracle_view_ + 1;
    rec.predicted_gain = static_cast<double>(v.new_voxels);
    rec.goal = Eigen::Vector3d(v.xy.x(), v.xy.y(), v.yaw_rad);
    const std::vector<Eigen::Vector2d> path = oraclePath(truth_, xy_, v.xy);
    rec.cost_m = 0.0;
    for (std::size_t i = 1; i < path.size(); ++i) rec.cost_m += (path[i] - path[i - 1]).norm();
    measure(rec, [&] {
      // The oracle knows the world: its path runs through free space, so the map is not asked whether
      // it is blocked.
      if (!path.empty() && followUnchecked(path)) {
        rotateTo(v.yaw_rad);
        scan();
        next_scan_ = t_ + p_.scan_interval_s;
      } else {
        ++result_.aborted_paths;
      }
    });
    return true;
  }

  bool decide(int step, StepRecord& rec) {
    const VoxelStore& store = beginStep(step, rec);

    NbvParams np = p_.nbv;
    np.probe.no_return_clears = p_.clear_max_range;
    np.sampler.robot_radius_m = plan_radius_;
    np.estimate_floor = false;
    np.floor_z_m = world_.floor_z;
    np.region = world_.region;
    const RobotPose pose{sensorOrigin(), yaw_};
    const std::uint64_t seed = stepSeed(p_.seed, static_cast<std::uint64_t>(step));

    FrontierResult sf;
    FreeSpaceResult ff;
    const bool surface = p_.method == ExploreMethod::kSurface;
    auto detectSf = [&](DetectorRecord& d) {
      // Incremental: only what the step's scans changed is redone; the result is Pipeline::run's.
      const FrontierUpdate up = sf_tracker_.update(store, p_.threaded);
      sf = sf_tracker_.result();
      d.total_ms = up.total_ms;
      d.stages = up.stages;
      d.frontier_voxels = countVoxels(sf.frontier);
      d.targets = sf.representatives.size();
    };
    auto detectFf = [&](DetectorRecord& d) {
      // Incremental as well; the result is runFreeSpacePipeline's. Its lists are written on the first
      // read after the update, which counts with it.
      const auto t0 = std::chrono::steady_clock::now();
      const FreeSpaceUpdate up = ff_tracker_.update(store, p_.threaded);
      ff = ff_tracker_.result();
      d.total_ms = msSince(t0);
      d.stages = up.stages;
      d.frontier_voxels = ff.frontier.size();
      d.targets = ff.patches.size();
    };
    // The method's detection, and meanwhile the part of the plan that needs no frontier (the ground
    // map, path costs and visibility scene; NbvSetup). Only these count as compute time.
    // One visibility scene for the whole mission, brought up to date with the map at each step: only
    // the chunks holding blocks the scans changed (and their neighbours) are rebuilt. The setup uses
    // it, so it builds none and needs no bound on the targets' offsets.
    std::optional<NbvSetup> setup;
    double scene_ms = 0.0;
    const auto t_detect = Clock::now();
    invokeBoth(
        p_.threaded, [&] { surface ? detectSf(rec.detect) : detectFf(rec.detect); },
        [&] {
          const auto t_scene = Clock::now();
          if (!scene_) {
            VisibilityOptions vo;
            vo.threaded = p_.threaded;
            scene_ = std::make_unique<Visibility>(store, vo);
          } else {
            scene_->update(store);
          }
          scene_ms = msSince(t_scene);
          setup.emplace(store, pose, np, -1.0, p_.threaded, scene_.get());
        });
    compute_ms_ += msSince(t_detect);
    if (p_.compare_detectors) surface ? detectFf(rec.other) : detectSf(rec.other);

    // A ground robot's sensor reaches heights within range * sin(fov_v / 2) of its own, at best:
    // frontiers whose unknown side lies beyond that band (the top rim of the seen part of a tall
    // wall, the top of the free space the sensor has swept) can never be resolved and would draw the
    // robot back forever. Both methods drop them alike.
    const double zs = world_.floor_z + p_.nbv.sampler.sensor_height_m;
    const double reach = p_.nbv.sampler.sensor.range_m * std::sin(p_.nbv.sampler.sensor.fov_v_rad / 2);
    const double res = store.resolution();
    // q is the centre of the voxel beyond the frontier: resolvable when part of it is within reach.
    auto in_reach = [&](const Eigen::Vector3d& q) { return std::abs(q.z() - zs) - 0.5 * res <= reach; };
    // The detector's targets: ids, positions, and the point beyond each on its unknown side.
    std::vector<std::uint32_t> ids;
    std::unordered_map<std::uint32_t, std::size_t> index_of;
    std::vector<Eigen::Vector3d> where, beyond;
    if (surface) {
      for (const Representative& r : sf.representatives) {
        ids.push_back(r.id);
        where.push_back(r.p);
        beyond.push_back(r.p + res * r.s);
      }
    } else {
      for (const FrontierPatch& f : ff.patches) {
        ids.push_back(f.id);
        where.push_back(f.p);
        beyond.push_back(f.p + res * f.n);
      }
    }
    for (std::size_t k = 0; k < ids.size(); ++k) index_of.emplace(ids[k], k);
    // Settle the last step's attempts, then leave out the targets out of reach or at a site given up.
    const std::vector<std::int64_t> site_of = lifecycle_.update(where, store, step);
    for (const TargetSite& site : lifecycle_.sites()) {
      if (site.unresolvable && site.marked_step == step) rec.newly_unresolvable.push_back(site.id);
    }
    result_.unresolvable_count += rec.newly_unresolvable.size();
    std::vector<std::uint8_t> drop(ids.size(), 0);
    std::vector<MissionResult::Remaining> left_out;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      MissionResult::Remaining rem{ids[k], where[k], "", -1};
      if (!in_reach(beyond[k])) {
        rem.reason = "out_of_reach";
        ++rec.out_of_reach;
      } else if (site_of[k] >= 0) {
        rem.reason = "unresolvable";
        rem.site = site_of[k];
        ++rec.unresolvable;
      } else {
        continue;
      }
      drop[k] = 1;
      left_out.push_back(rem);
    }
    auto dropped = [&](std::uint32_t id) { return drop[index_of.at(id)] != 0; };
    // Only the mission's own method's targets: with compare_detectors the other's were detected too.
    if (surface) {
      std::erase_if(sf.representatives, [&](const Representative& r) { return dropped(r.id); });
    } else {
      std::erase_if(ff.patches, [&](const FrontierPatch& f) { return dropped(f.id); });
    }
    rec.active_targets = surface ? sf.representatives.size() : ff.patches.size();
    rec.detect.targets = rec.active_targets;

    const auto t0 = Clock::now();
    NbvResult plan = surface ? planNextBestView(std::move(*setup), sf, seed)
                             : planNextBestView(std::move(*setup), ff.patches, seed);
    compute_ms_ += msSince(t0);
    rec.plan = plan.timings;
    rec.plan.visibility_ms = scene_ms;  // the kept scene's build or update
    rec.plan.total_ms += scene_ms;
    rec.views = plan.views.size();
    rec.viewless = plan.viewless.size();
    rec.tour_cost_m = plan.tour_cost_m;
    // What would remain if the mission ended here.
    result_.remaining = left_out;
    for (std::uint32_t id : plan.viewless) result_.remaining.push_back({id, where[index_of.at(id)], "no_valid_view", -1});
    std::sort(result_.remaining.begin(), result_.remaining.end(),
              [](const MissionResult::Remaining& a, const MissionResult::Remaining& b) { return a.id < b.id; });
    if (plan.views.empty()) {
      // Before giving up, look around once from here: the map near the robot (a door frame, the floor
      // of a narrow passage) may be what keeps the views out of reach, and one turn maps it afresh.
      if (!(last_lookaround_xy_ - xy_).allFinite() || (last_lookaround_xy_ - xy_).norm() > p_.lookaround_distance_m) {
        last_lookaround_xy_ = xy_;
        rec.lookaround = true;
        measure(rec, [&] { rotateBy(2 * std::numbers::pi); });
        ++result_.lookarounds;
        return true;
      }
      // Then drive toward a target no view can be found for, to the reachable spot nearest to it, and
      // look around there: once per region (targets within lookaround_distance_m of one approached
      // before are not approached again).
      for (const NbvResult::Approach& a : p_.approach_targets ? plan.approaches : std::vector<NbvResult::Approach>{}) {
        if ((a.pose.position_m.head<2>() - xy_).norm() <= p_.lookaround_distance_m) continue;
        bool done = false;
        for (const Eigen::Vector3d& q : approached_) {
          done = done || (q - a.target_p).norm() <= p_.lookaround_distance_m;
        }
        if (done) continue;
        approached_.push_back(a.target_p);
        rec.approach = true;
        rec.target = a.target_id;
        rec.cost_m = a.cost_m;
        rec.goal = Eigen::Vector3d(a.pose.position_m.x(), a.pose.position_m.y(), a.pose.yaw_rad);
        std::vector<Eigen::Vector2d> path = a.path;
        if (path.empty() || (path.back() - a.pose.position_m.head<2>()).norm() > 1e-9) {
          path.push_back(a.pose.position_m.head<2>());
        }
        measure(rec, [&] {
          if (follow(shortcutPath(plan.ground, xy_, path, plan_radius_))) {
            last_lookaround_xy_ = xy_;
            rotateBy(2 * std::numbers::pi);
          } else {
            ++result_.aborted_paths;
          }
        });
        ++result_.approaches;
        return true;
      }
      finish("complete", plan.reason.empty() ? "no resolvable target has a valid reachable view" : plan.reason);
      result_.steps.push_back(rec);
      return false;
    }
    const NbvView& best = plan.views.front();
    rec.utility = best.utility;
    rec.info = best.info_raw;
    rec.predicted_gain = best.info_raw;
    rec.cost_m = best.cost_m;
    rec.target = best.target_id;
    rec.seen_targets = best.visible;
    rec.predicted_cells = best.seen_cells.size();
    rec.goal = Eigen::Vector3d(best.pose.position_m.x(), best.pose.position_m.y(), best.pose.yaw_rad);

    std::vector<Eigen::Vector2d> path = plan.path;
    if (path.empty() || (path.back() - best.pose.position_m.head<2>()).norm() > 1e-9) {
      path.push_back(best.pose.position_m.head<2>());
    }
    const std::vector<Eigen::Vector2d> waypoints = shortcutPath(plan.ground, xy_, path, plan_radius_);
    bool reached = false;
    measure(rec, [&] {
      reached = follow(waypoints);
      if (reached) {
        rotateTo(best.pose.yaw_rad);
        // Always look once from the view itself.
        scan();
        next_scan_ = t_ + p_.scan_interval_s;
      } else {
        ++result_.aborted_paths;
      }
    });
    const VoxelStore& after = mapper_.store();
    for (const Index3& c : best.seen_cells) rec.realised_cells += after.state(c) != VoxelState::kUnknown ? 1 : 0;
    if (rec.changed < p_.min_change) ++result_.exhausted_views;
    // The targets this view was to resolve, each with the cells it was predicted to see near it.
    std::vector<TargetAttempt> attempts;
    const double near = p_.lifecycle.radius_m + p_.nbv.probe.depth_m + res;
    for (std::uint32_t id : best.visible) {
      TargetAttempt a;
      a.p = where[index_of.at(id)];
      for (const Index3& c : best.seen_cells) {
        if ((after.centre(c) - a.p).squaredNorm() <= near * near) a.cells.push_back(c);
      }
      attempts.push_back(std::move(a));
    }
    // A view the robot did not reach (its path was found blocked on the way) attempted nothing.
    if (reached) lifecycle_.attempted(attempts, step);
    return true;
  }

  const World& world_;
  const WorldTracer& tracer_;
  const GroundTruth& truth_;
  const MissionParams& p_;
  Mapper mapper_;
  DepthSensorSpec spec_;
  MissionResult result_;
  Eigen::Vector2d xy_;
  double yaw_ = 0.0;
  double t_ = 0.0, next_scan_ = 0.0, dist_ = 0.0;
  double band_lo_ = 0.0, band_hi_ = 0.0, plan_radius_ = 0.0;
  double compute_ms_ = 0.0, step_map_ms_ = 0.0;
  std::size_t step_changed_ = 0;
  TargetLifecycle lifecycle_;
  std::optional<OraclePlan> oracle_;  // --method oracle: the tour, planned at the first step
  std::size_t next_oracle_view_ = 0;
  // Targets approached because no view was valid (NbvResult::approaches).
  std::vector<Eigen::Vector3d> approached_;
  // Where the robot last looked around because no view was valid (NaN: never).
  Eigen::Vector2d last_lookaround_xy_ = Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::unique_ptr<Visibility> scene_;  // over mapper_.store(), updated before each decision
  SurfaceFrontierTracker sf_tracker_;  // the surface frontiers of mapper_.store(), step by step
  FreeSpaceFrontierTracker ff_tracker_;  // the free-space baseline of mapper_.store(), step by step
};

template <class T>
MissionParamInfo own(std::string name, std::string unit, std::string reason, double min, double max,
                     T MissionParams::*member) {
  return memberParam(std::move(name), std::move(unit), std::move(reason), min, max, member);
}

std::vector<MissionParamInfo> buildMissionInfo() {
  using P = MissionParams;
  std::vector<MissionParamInfo> v;
  v.push_back(own("map.resolution_m", "m", "0.1 m: the paper's map resolution", 0.02, 0.5, &P::resolution_m));
  v.push_back(own("map.clear_max_range", "bool", "false: OctoMap's behaviour, no-return rays clear nothing", 0, 1,
                  &P::clear_max_range));
  v.push_back(own("sensor.width_px", "pixels", "160: a Kinect's 640 x 480 subsampled 4x (19200 rays a scan)", 1, 4096,
                  &P::sensor_width));
  v.push_back(own("sensor.height_px", "pixels", "120: see sensor.width_px", 1, 4096, &P::sensor_height));
  v.push_back(own("sensor.noise_m", "m", "0 m: Gazebo's depth camera without a noise model", 0, 1,
                  &P::range_noise_m));
  v.push_back(own("mission.scan_interval_s", "s", "1 s: one map update a second while moving", 0.01, 60,
                  &P::scan_interval_s));
  v.push_back(own("mission.safety_margin_m", "m", "0.1 m: one voxel of room between the body and mapped obstacles",
                  0, 1, &P::safety_margin_m));
  v.push_back(own("mission.max_steps", "count",
                  "1000 decision steps: a safety limit; missions end by themselves (complete) long before", 0, 1e6,
                  &P::max_steps));
  v.push_back(own("mission.max_time_s", "s", "14400 s simulated (4 h): a safety limit, as max_steps", 0, 1e7,
                  &P::max_time_s));
  v.push_back(own("mission.no_progress_steps", "count", "8 steps in a row without map change end the mission", 1,
                  1e6, &P::no_progress_steps));
  v.push_back(own("mission.min_change", "voxels", "20 voxels: less is sensor jitter, not progress", 0, 1e9,
                  &P::min_change));
  v.push_back(own("mission.lookaround_distance_m", "m",
                  "1 m: with no valid view, the robot turns once in place before the mission completes, unless it "
                  "did so within this distance",
                  0, 1e6, &P::lookaround_distance_m));
  v.push_back(own("mission.approach_targets", "bool",
                  "false: with no valid view, the mission completes; true: first the robot drives toward a target it has no view of (costly: few such trips pay)",
                  0, 1, &P::approach_targets));
  v.push_back(own("mission.start_clear_radius_m", "m",
                  "1 m: the sensor's blind band around the start is taken as free (as NBVP does)", 0, 10,
                  &P::start_clear_radius_m));
  auto oracle = [&](std::string name, std::string unit, std::string reason, double min, double max, auto member) {
    v.push_back(nestedParam(memberParam<OracleParams>(std::move(name), std::move(unit), std::move(reason), min, max,
                                                      member),
                            &P::oracle));
  };
  oracle("oracle.coverage_goal", "1", "0.95: the coverage the methods' distances are compared at", 1e-6, 1,
         &OracleParams::coverage_goal);
  oracle("oracle.position_spacing_m", "m", "0.25 m: candidate positions a fraction of the sensor's range apart", 0.01,
         100, &OracleParams::position_spacing_m);
  oracle("oracle.yaws", "count", "12: candidate headings 30 deg apart, half the sensor's horizontal FOV", 1, 360,
         &OracleParams::yaws);
  oracle("oracle.pixel_stride", "count", "2: every other pixel row and column, a quarter of the rays to cast", 1, 4096,
         &OracleParams::pixel_stride);
  auto life = [&](std::string name, std::string unit, std::string reason, double min, double max, auto member) {
    v.push_back(nestedParam(memberParam<LifecycleParams>(std::move(name), std::move(unit), std::move(reason), min,
                                                         max, member),
                            &P::lifecycle));
  };
  life("lifecycle.max_attempts", "count",
       "2 views chosen for a target that leave it a frontier: a third look from where the planner can put the robot "
       "is no likelier to map it",
       1, 1e6, &LifecycleParams::max_attempts);
  life("lifecycle.radius_m", "m", "0.3 m: a frontier resolved by a view moves on by more than this", 1e-3, 100,
       &LifecycleParams::radius_m);
  life("lifecycle.revealed_fraction", "1",
       "0.5: a view that mapped half the cells it was predicted to see for a target made progress on it", 0, 1,
       &LifecycleParams::revealed_fraction);
  for (const auto& s : nbvParamInfo()) v.push_back(nestedParam(s, &P::nbv));
  for (const auto& s : pipelineParamInfo()) v.push_back(nestedParam(s, &P::pipeline));
  MissionParamInfo radius;
  radius.name = "ff.radius_m";
  radius.unit = "m";
  radius.reason = "0.25 m: the paper's free-space patch radius";
  radius.min = 0.01;
  radius.max = 10;
  radius.get = [](const MissionParams& q) { return q.free_space.cluster.radius_m; };
  radius.set = [](MissionParams& q, double x) { q.free_space.cluster.radius_m = x; };
  v.push_back(radius);
  return v;
}

}  // namespace

const std::vector<MissionParamInfo>& missionParamInfo() {
  static const std::vector<MissionParamInfo> info = buildMissionInfo();
  return info;
}

void setMissionParam(MissionParams& params, const std::string& assignment) {
  applyParam(missionParamInfo(), params, assignment, "surfront explore --list-params");
}

const char* methodName(ExploreMethod m) {
  switch (m) {
    case ExploreMethod::kSurface:
      return "sf";
    case ExploreMethod::kFreeSpace:
      return "ff";
    case ExploreMethod::kOracle:
      return "oracle";
  }
  return "?";
}

ExploreMethod parseMethod(const std::string& name) {
  if (name == "sf") return ExploreMethod::kSurface;
  if (name == "ff") return ExploreMethod::kFreeSpace;
  if (name == "oracle") return ExploreMethod::kOracle;
  throw ParameterError("method must be 'sf' (surface frontiers), 'ff' (free-space frontiers) or 'oracle' (the "
                       "clairvoyant reference), not '" + name + "'");
}

void MissionParams::validate() const {
  checkAllParams(missionParamInfo(), *this);
  nbv.validate();
  lifecycle.validate();
  oracle.validate();
  Pipeline check(pipeline);
  (void)check;
  sensor().validate();
  groundTruth().validate();
  auto bad = [](const std::string& m) { throw ParameterError(m); };
  if (!(resolution_m >= 0.02 && resolution_m <= 0.5)) bad("resolution_m must be in [0.02, 0.5] m");
  if (!(scan_interval_s > 0.0 && scan_interval_s <= 60.0)) bad("scan_interval_s must be in (0, 60] s");
  if (!(safety_margin_m >= 0.0 && safety_margin_m <= 1.0)) bad("safety_margin_m must be in [0, 1] m");
  if (max_steps < 0) bad("max_steps must be >= 0");
  if (!(max_time_s >= 0.0)) bad("max_time_s must be >= 0");
  if (no_progress_steps < 1) bad("no_progress_steps must be >= 1");
}

DepthSensorSpec MissionParams::sensor() const {
  DepthSensorSpec s;
  s.fov_h_rad = nbv.sampler.sensor.fov_h_rad;
  s.fov_v_rad = nbv.sampler.sensor.fov_v_rad;
  s.range_m = nbv.sampler.sensor.range_m;
  s.width = sensor_width;
  s.height = sensor_height;
  s.noise_sigma_m = range_noise_m;
  return s;
}

GroundTruthParams MissionParams::groundTruth() const {
  GroundTruthParams g;
  g.resolution_m = resolution_m;
  g.robot_radius_m = nbv.sampler.robot_radius_m;
  g.pose_clearance_m = nbv.sampler.robot_radius_m + safety_margin_m;
  g.sensor_height_m = nbv.sampler.sensor_height_m;
  g.step_height_m = nbv.step_height_m;
  g.robot_height_m = nbv.robot_height_m;
  g.sensor_range_m = nbv.sampler.sensor.range_m;
  g.fov_v_rad = nbv.sampler.sensor.fov_v_rad;
  return g;
}

std::vector<Eigen::Vector2d> shortcutPath(const GroundMap& ground, const Eigen::Vector2d& from,
                                          const std::vector<Eigen::Vector2d>& path, double radius_m) {
  std::vector<Eigen::Vector2d> out{from};
  if (path.empty()) return out;
  auto clear = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const double step = 0.5 * ground.resolution();
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int k = 0; k <= n; ++k) {
      const Eigen::Vector2d q = a + (b - a) * (static_cast<double>(k) / n);
      const Eigen::Vector2i c = ground.cellOf(q.x(), q.y());
      if (!ground.inCFree(c.x(), c.y(), radius_m)) return false;
    }
    return true;
  };
  // Greedy: from the current point, jump to the farthest path point in line of sight. The first
  // path point is the robot's own cell; it may be skipped when the next one is in sight.
  std::size_t i = 0;
  Eigen::Vector2d cur = from;
  while (i < path.size()) {
    std::size_t best = i;
    for (std::size_t j = path.size(); j-- > i + 1;) {
      if (clear(cur, path[j])) {
        best = j;
        break;
      }
    }
    cur = path[best];
    if ((cur - out.back()).norm() > 1e-9) out.push_back(cur);
    i = best + 1;
  }
  return out;
}

MissionResult runMission(const World& world, const WorldTracer& tracer, const GroundTruth& truth,
                         const MissionParams& params, const MissionProgress& progress, Mapper* final_map) {
  params.validate();
  Runner runner(world, tracer, truth, params);
  return runner.run(progress, final_map);
}

}  // namespace surfront
