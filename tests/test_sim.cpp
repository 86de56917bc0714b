// The simulator: depth sensor against analytic scenes, the mapper following OctoMap, ground truth,
// and whole missions in the tiny world (coverage, collisions, determinism, monotone coverage).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <surfront/map/octomap_io.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/mapper.h>
#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>
#include "test_utils.h"

namespace surfront {
namespace {

// A wall: the plane x = d, 20 x 20 m, facing -x.
TriangleMesh wallAt(double d) {
  TriangleMesh m;
  m.append(makeBoxMesh(Eigen::Vector3d(0.02, 20, 20)),
           Eigen::Isometry3d(Eigen::Translation3d(d + 0.01, 0, 0)));
  return m;
}

TEST(DepthSensor, PlaneAtKnownDistance) {
  const WorldTracer tracer(wallAt(2.0));
  DepthSensorSpec spec;
  const DepthScan s = renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0);
  ASSERT_EQ(s.range.size(), 160u * 120u);
  EXPECT_EQ(s.returns(), s.range.size());  // the plane fills the whole FOV
  for (std::size_t i = 0; i < s.range.size(); ++i) {
    // Along a ray with direction d the plane x = 2 is at 2 / d.x.
    const double expected = 2.0 / s.directions[i].x();
    ASSERT_NEAR(s.range[i], expected, 1e-4) << "pixel " << i;
    ASSERT_NEAR(s.directions[i].norm(), 1.0, 1e-5);
  }
  // The corner pixels see the FOV's edges: horizontal half angle 29 deg (within half a pixel).
  const Eigen::Vector3f left = s.directions[0];
  EXPECT_NEAR(std::atan2(left.y(), left.x()), 29.0 * std::numbers::pi / 180.0, 0.5 * 58.0 / 160 * std::numbers::pi / 180);
  EXPECT_GT(left.z(), 0.0F);  // top row looks up
}

TEST(DepthSensor, RangeLimitAndYaw) {
  const WorldTracer tracer(wallAt(5.0));
  DepthSensorSpec spec;
  EXPECT_EQ(renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0).returns(), 0u);  // 5 m > 3.5 m
  // Turned away from the wall: nothing either, even with a long range.
  spec.range_m = 10.0;
  EXPECT_EQ(renderDepth(tracer, spec, Eigen::Vector3d::Zero(), std::numbers::pi).returns(), 0u);
  EXPECT_GT(renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0).returns(), 0u);
}

TEST(DepthSensor, NoiseIsSeededAndThreadIndependent) {
  const WorldTracer tracer(wallAt(2.0));
  DepthSensorSpec spec;
  spec.noise_sigma_m = 0.01;
  const DepthScan a = renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0, 0.0, 7, true);
  const DepthScan b = renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0, 0.0, 7, false);
  const DepthScan c = renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0, 0.0, 8, true);
  EXPECT_EQ(a.range, b.range);
  EXPECT_NE(a.range, c.range);
  // The noise has the requested spread.
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < a.range.size(); ++i) {
    const double e = a.range[i] - 2.0 / a.directions[i].x();
    sum += e;
    sum2 += e * e;
  }
  const double n = static_cast<double>(a.range.size());
  EXPECT_NEAR(sum / n, 0.0, 0.001);
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.01, 0.001);
}

TEST(DepthSensor, BadSpecIsAnError) {
  const WorldTracer tracer(wallAt(2.0));
  DepthSensorSpec spec;
  spec.width = 0;
  EXPECT_THROW((void)renderDepth(tracer, spec, Eigen::Vector3d::Zero(), 0.0), ParameterError);
  spec = {};
  EXPECT_THROW((void)renderDepth(tracer, spec, Eigen::Vector3d(NAN, 0, 0), 0.0), ParameterError);
}

// The store the mapper keeps equals a conversion of its tree from scratch.
TEST(Mapper, StoreFollowsTheTree) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  Mapper mapper;
  DepthSensorSpec spec;
  const Eigen::Vector3d o(world.start.x(), world.start.y(), world.floor_z + 0.5);
  for (int k = 0; k < 8; ++k) {
    const IntegrateStats st = mapper.integrate(renderDepth(tracer, spec, o, k * std::numbers::pi / 4), 3.5);
    EXPECT_GT(st.points, 0u);
    mapper.refresh();
    const VoxelStore fresh = fromOctree(mapper.tree());
    ASSERT_TRUE(mapper.store().sameStates(fresh)) << "after scan " << k;
  }
  mapper.clearCylinder(world.start, 0.3, world.floor_z + 0.1, world.floor_z + 0.6);
  mapper.refresh();
  EXPECT_TRUE(mapper.store().sameStates(fromOctree(mapper.tree())));
  EXPECT_EQ(mapper.store().state(mapper.store().indexOf(o)), VoxelState::kFree);
}

// The cost of following the tree is the change: a second identical scan changes (almost) nothing.
TEST(Mapper, RepeatedScanChangesLittle) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  Mapper mapper;
  const Eigen::Vector3d o(world.start.x(), world.start.y(), 0.5);
  const DepthScan s = renderDepth(tracer, DepthSensorSpec{}, o, 0.3);
  const IntegrateStats first = mapper.integrate(s, 3.5);
  const IntegrateStats second = mapper.integrate(s, 3.5);
  EXPECT_GT(first.changed, 1000u);
  EXPECT_LT(second.changed, first.changed / 20);
}

// --clear-max-range changes free space only along the rays without a return.
TEST(Mapper, ClearMaxRangeOnlyAlongNoReturnRays) {
  // A wall 2 m ahead fills the left half of the image only (it ends at y = 0).
  TriangleMesh m;
  m.append(makeBoxMesh(Eigen::Vector3d(0.02, 10, 10)), Eigen::Isometry3d(Eigen::Translation3d(2.01, 5.0, 0)));
  const WorldTracer tracer(m);
  const DepthScan s = renderDepth(tracer, DepthSensorSpec{}, Eigen::Vector3d(0, 0, 0.05), 0.0);
  ASSERT_GT(s.returns(), 0u);
  ASSERT_LT(s.returns(), s.range.size());
  Mapper plain(MapperOptions{0.1, false}), clearing(MapperOptions{0.1, true});
  plain.integrate(s, 3.5);
  const IntegrateStats cs = clearing.integrate(s, 3.5);
  EXPECT_EQ(cs.cleared_rays, s.range.size() - s.returns());
  plain.refresh();
  clearing.refresh();
  EXPECT_EQ(plain.store().occupiedCount(), clearing.store().occupiedCount());
  EXPECT_GT(clearing.store().freeCount(), plain.store().freeCount());
  // Every voxel whose state differs is free in the clearing map, and lies on some no-return ray.
  octomap::KeySet no_return;
  // One KeyRay for all rays (computeRayKeys resets it): each one allocates and zeroes room for 100000 keys.
  octomap::KeyRay ray;
  for (std::size_t i = 0; i < s.range.size(); ++i) {
    if (std::isfinite(s.range[i])) continue;
    const Eigen::Vector3d e = s.origin + s.directions[i].cast<double>() * 3.5;
    ASSERT_TRUE(clearing.tree().computeRayKeys(octomap::point3d(0, 0, 0.05),
                                               octomap::point3d(e.x(), e.y(), e.z()), ray));
    for (const auto& k : ray) no_return.insert(k);
  }
  std::size_t differing = 0;
  for (const auto& b : clearing.store().blocks()) {
    for (int l = 0; l < kBlockVoxels; ++l) {
      const Index3 v = b.voxelIndex(l);
      const VoxelState a = plain.store().state(v), c = b.state(l);
      if (a == c) continue;
      ++differing;
      ASSERT_EQ(c, VoxelState::kFree);
      ASSERT_EQ(a, VoxelState::kUnknown);
      const octomap::OcTreeKey k(static_cast<octomap::key_type>(v.x() + kOctomapKeyOffset),
                                 static_cast<octomap::key_type>(v.y() + kOctomapKeyOffset),
                                 static_cast<octomap::key_type>(v.z() + kOctomapKeyOffset));
      ASSERT_TRUE(no_return.count(k)) << "voxel " << v.transpose() << " changed off the no-return rays";
    }
  }
  EXPECT_GT(differing, 100u);
}

TEST(GroundTruth, TinyWorld) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  const GroundTruth a(world, tracer, GroundTruthParams{}, true);
  const GroundTruth b(world, tracer, GroundTruthParams{}, false);
  EXPECT_EQ(a.observable(), b.observable());
  EXPECT_GT(a.observable().size(), 1000u);
  EXPECT_GT(a.sensorPoses(), 10u);
  EXPECT_FALSE(a.collides(world.start));
  EXPECT_TRUE(a.reachable(world.start));
  // Outside the walls: no clearance, not reachable.
  const Eigen::AlignedBox3d bb = world.bounds();
  EXPECT_FALSE(a.reachable(Eigen::Vector2d(bb.max().x() + 1, bb.max().y() + 1)));
  // Every observable voxel is within the sensor's reach of some reachable spot and near a surface:
  // the voxel's centre is within a voxel diagonal of the mesh's bounds.
  for (const Index3& v : a.observable()) {
    const Eigen::Vector3d c = (v.cast<double>() + Eigen::Vector3d::Constant(0.5)) * 0.1;
    ASSERT_TRUE(bb.exteriorDistance(c) < 0.1) << v.transpose();
  }
  // An empty map covers nothing; a map with every observable voxel occupied covers everything.
  VoxelStore empty(0.1), full(0.1);
  for (const Index3& v : a.observable()) full.setState(v, VoxelState::kOccupied);
  EXPECT_EQ(a.coverage(empty), 0.0);
  EXPECT_EQ(a.coverage(full), 1.0);
}

TEST(GroundTruth, CacheRoundTrip) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  test::TempDir dir;
  GroundTruthParams p;
  p.cache_dir = dir.path();
  const GroundTruth first(world, tracer, p);
  EXPECT_FALSE(first.fromCache());
  const GroundTruth second(world, tracer, p);
  EXPECT_TRUE(second.fromCache());
  EXPECT_EQ(first.observable(), second.observable());
  // A different sensor range is a different key.
  p.sensor_range_m = 2.0;
  const GroundTruth third(world, tracer, p);
  EXPECT_FALSE(third.fromCache());
  EXPECT_LT(third.observable().size(), first.observable().size());
}

TEST(GroundTruth, StartInsideAnObstacleIsAnError) {
  World world = makeTinyWorld();
  world.start = Eigen::Vector2d(-50, -50);
  const WorldTracer tracer(world.mesh);
  EXPECT_THROW(GroundTruth(world, tracer, GroundTruthParams{}), ParameterError);
}

MissionResult tinyMission(ExploreMethod method, std::uint64_t seed, bool threaded = true) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  MissionParams p;
  p.method = method;
  p.seed = seed;
  p.threaded = threaded;
  const GroundTruth truth(world, tracer, p.groundTruth());
  return runMission(world, tracer, truth, p);
}

// compare_detectors runs the other method's detector on every step's map too; its targets must not
// be mistaken for the mission's own (they have ids of their own).
TEST(Mission, CompareDetectorsLeavesTheMissionsOwnTargetsAlone) {
  const World world = makeTinyWorld();
  const WorldTracer tracer(world.mesh);
  for (ExploreMethod m : {ExploreMethod::kSurface, ExploreMethod::kFreeSpace}) {
    SCOPED_TRACE(methodName(m));
    MissionParams p;
    p.method = m;
    p.max_steps = 6;
    const GroundTruth truth(world, tracer, p.groundTruth());
    const MissionResult plain = runMission(world, tracer, truth, p);
    p.compare_detectors = true;
    const MissionResult compared = runMission(world, tracer, truth, p);
    ASSERT_EQ(plain.trajectory.size(), compared.trajectory.size());
    for (std::size_t i = 0; i < plain.trajectory.size(); ++i) {
      EXPECT_EQ(plain.trajectory[i].pose, compared.trajectory[i].pose) << "scan " << i;
    }
    for (const StepRecord& st : compared.steps) EXPECT_FALSE(st.other.stages.empty()) << "step " << st.step;
  }
}

TEST(Mission, TinyWorldIsCoveredWithoutCollision) {
  for (ExploreMethod m : {ExploreMethod::kSurface, ExploreMethod::kFreeSpace}) {
    const MissionResult r = tinyMission(m, 1);
    SCOPED_TRACE(methodName(m));
    std::printf("[tiny %s] coverage %.3f, distance %.2f m, time %.1f s, steps %zu, %s (%s)\n", methodName(m),
                r.coverage, r.distance_m, r.time_s, r.steps.size(), r.termination.c_str(),
                r.termination_detail.c_str());
    EXPECT_GT(r.coverage, 0.95);
    EXPECT_EQ(r.collisions, 0u) << r.first_collision;
    EXPECT_FALSE(r.termination.empty());
    EXPECT_NE(r.termination, "max_steps");
    // Coverage and distance never go down, along the scans and along the steps.
    for (std::size_t i = 1; i < r.trajectory.size(); ++i) {
      ASSERT_GE(r.trajectory[i].coverage, r.trajectory[i - 1].coverage - 1e-12);
      ASSERT_GE(r.trajectory[i].distance_m, r.trajectory[i - 1].distance_m);
      ASSERT_GE(r.trajectory[i].time_s, r.trajectory[i - 1].time_s);
    }
    for (std::size_t i = 1; i < r.steps.size(); ++i) ASSERT_GE(r.steps[i].coverage, r.steps[i - 1].coverage - 1e-12);
  }
}

TEST(Mission, DeterministicForASeedAtAnyThreadCount) {
  const MissionResult a = tinyMission(ExploreMethod::kSurface, 3, true);
  MissionResult b;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    b = tinyMission(ExploreMethod::kSurface, 3, true);
  }
  const MissionResult c = tinyMission(ExploreMethod::kSurface, 3, false);
  for (const MissionResult* o : {static_cast<const MissionResult*>(&b), &c}) {
    ASSERT_EQ(a.trajectory.size(), o->trajectory.size());
    for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
      ASSERT_EQ(a.trajectory[i].pose, o->trajectory[i].pose) << "scan " << i;
      ASSERT_EQ(a.trajectory[i].coverage, o->trajectory[i].coverage) << "scan " << i;
    }
    EXPECT_EQ(a.distance_m, o->distance_m);
    EXPECT_EQ(a.termination, o->termination);
  }
}

TEST(Mission, BadParametersAreErrors) {
  MissionParams p;
  EXPECT_THROW(setMissionParam(p, "mission.scan_interval_s=0"), ParameterError);
  EXPECT_THROW(setMissionParam(p, "sensor.width_px=-3"), ParameterError);
  EXPECT_THROW(setMissionParam(p, "no.such=1"), ParameterError);
  setMissionParam(p, "robot.radius_m=0.25");
  EXPECT_EQ(p.nbv.sampler.robot_radius_m, 0.25);
  setMissionParam(p, "ff.radius_m=0.5");
  EXPECT_EQ(p.free_space.cluster.radius_m, 0.5);
  EXPECT_THROW((void)parseMethod("xx"), ParameterError);
  // Every name is unique across the mission, planner and pipeline tables.
  std::set<std::string> names;
  for (const auto& s : missionParamInfo()) EXPECT_TRUE(names.insert(s.name).second) << s.name;
}

TEST(ShortcutPath, StraightLineInOpenSpace) {
  VoxelStore store(0.1);
  // A 4 x 4 m free band 0..0.7 m over a floor layer.
  store.fillBox(Index3(0, 0, 0), Index3(39, 39, 6), VoxelState::kFree);
  store.fillBox(Index3(0, 0, -1), Index3(39, 39, -1), VoxelState::kOccupied);
  store.refreshExposed();
  GroundMapParams gp;
  gp.estimate_floor = false;
  const GroundMap ground(store, gp);
  std::vector<Eigen::Vector2d> path;
  for (int i = 5; i <= 30; ++i) path.emplace_back((i + 0.5) * 0.1, (i + 0.5) * 0.1);
  const auto w = shortcutPath(ground, Eigen::Vector2d(0.52, 0.53), path, 0.3);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w.back(), path.back());
}


// ---- missions that end by themselves, their metrics, and the oracle ----

// A tiny-world mission with every parameter the tests below depend on set here: the method, the
// probe gain and the tour for sf, the lifecycle, and the safety limits, so generous that a mission
// that stops at one has not completed.
MissionParams tinyParams(ExploreMethod method, std::uint64_t seed) {
  MissionParams p;
  p.method = method;
  p.seed = seed;
  p.nbv.gain = NbvGain::kProbes;
  p.nbv.mode = NbvMode::kTour;
  p.lifecycle.max_attempts = 2;
  p.lifecycle.radius_m = 0.3;
  p.lifecycle.revealed_fraction = 0.5;
  p.oracle.coverage_goal = 0.9;
  p.max_steps = 1000;
  p.max_time_s = 14400.0;
  p.no_progress_steps = 8;
  p.min_change = 20;
  return p;
}

// The tiny world, its tracer and ground truth, made once for the tests below.
struct Tiny {
  World world = makeTinyWorld();
  WorldTracer tracer{world.mesh};
  GroundTruth truth{world, tracer, tinyParams(ExploreMethod::kSurface, 1).groundTruth()};
};
const Tiny& tiny() {
  static const Tiny t;
  return t;
}

// A mission on the tiny world with at most `threads` TBB threads.
MissionResult tinyRun(const MissionParams& p, int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
  const Tiny& t = tiny();
  return runMission(t.world, t.tracer, t.truth, p);
}

// The missions several tests look at, run once: sf (probes, tour) and the oracle, at 2 threads.
const MissionResult& surfaceMission() {
  static const MissionResult r = tinyRun(tinyParams(ExploreMethod::kSurface, 5), 2);
  return r;
}
const MissionResult& oracleMission() {
  static const MissionResult r = tinyRun(tinyParams(ExploreMethod::kOracle, 5), 2);
  return r;
}

// A surface mission ends by itself: "complete" (no resolvable target has a valid reachable view), not
// a safety limit, and every target it leaves has a reason that says why it was not visited; the
// given-up sites are listed with their reasons, and the targets left at one name it. Guards: a
// mission that never completes (ending on max_steps or no_progress), a remaining target without a
// known reason, and the sites' count and list disagreeing.
TEST(MissionEnd, SurfaceMissionCompletesWithOnlyUnvisitableTargetsLeft) {
  const MissionResult& r = surfaceMission();
  EXPECT_EQ(r.termination, "complete") << r.termination_detail;
  EXPECT_EQ(r.collisions, 0U) << r.first_collision;
  ASSERT_FALSE(r.steps.empty());
  EXPECT_EQ(r.steps.back().views, 0U);  // the decision that found nothing to do
  EXPECT_EQ(r.unresolvable_count, r.unresolvable_sites.size());
  EXPECT_EQ(r.unresolvable_reasons.size(), r.unresolvable_sites.size());
  std::set<std::int64_t> sites;
  for (const TargetSite& s : r.unresolvable_sites) {
    EXPECT_TRUE(s.unresolvable);
    EXPECT_GE(s.attempts, 2);
    EXPECT_EQ(s.steps.size(), static_cast<std::size_t>(s.attempts));
    EXPECT_GE(s.marked_step, 0);
    sites.insert(s.id);
  }
  std::size_t newly = 0;
  for (const StepRecord& st : r.steps) newly += st.newly_unresolvable.size();
  EXPECT_EQ(newly, r.unresolvable_count);
  const std::set<std::string> reasons{"out_of_reach", "unresolvable", "no_valid_view"};
  for (std::size_t i = 0; i < r.remaining.size(); ++i) {
    const MissionResult::Remaining& t = r.remaining[i];
    EXPECT_TRUE(reasons.count(t.reason)) << "target " << t.id << ": '" << t.reason << "'";
    if (t.reason == "unresolvable") {
      EXPECT_TRUE(sites.count(t.site)) << "target " << t.id << " at site " << t.site;
    } else {
      EXPECT_EQ(t.site, -1) << t.id;
    }
    if (i > 0) {
      EXPECT_LT(r.remaining[i - 1].id, t.id);  // ascending ids, each once
    }
  }
  // The last decision's counts are those of the remaining targets.
  const StepRecord& last = r.steps.back();
  std::map<std::string, std::size_t> by_reason;
  for (const MissionResult::Remaining& t : r.remaining) ++by_reason[t.reason];
  EXPECT_EQ(by_reason["out_of_reach"], last.out_of_reach);
  EXPECT_EQ(by_reason["unresolvable"], last.unresolvable);
  EXPECT_EQ(by_reason["no_valid_view"], last.viewless);
}

// The oracle drives its tour until coverage reaches its goal (0.9 here) and completes. Guards: the
// goal not checked (the whole tour driven), the mission ended on a safety limit, and the oracle's
// steps not recorded.
TEST(MissionEnd, OracleReachesItsGoalAndCompletes) {
  const MissionResult& r = oracleMission();
  EXPECT_EQ(r.method, ExploreMethod::kOracle);
  EXPECT_EQ(r.termination, "complete") << r.termination_detail;
  EXPECT_GE(r.coverage, 0.9);
  EXPECT_EQ(r.collisions, 0U) << r.first_collision;
  ASSERT_GE(r.steps.size(), 2U);
  // Each step before the last was taken below the goal; the last found it reached.
  for (std::size_t i = 0; i + 1 < r.steps.size(); ++i) {
    EXPECT_LT(r.steps[i].coverage, 0.9) << "step " << i;
    EXPECT_GT(r.steps[i].predicted_gain, 0.0) << "step " << i;
  }
  EXPECT_GE(r.steps.back().coverage, 0.9);
  EXPECT_GT(r.distance_m, 0.0);
}

// Spearman's rank correlation on known series. Guards: ranks without the ties' mean rank, the sign,
// and the NaN cases (too short, no variation, lengths that differ).
TEST(MissionMetrics, SpearmanOnKnownSeries) {
  EXPECT_DOUBLE_EQ(spearman({1, 2, 3, 4}, {10, 20, 30, 40}), 1.0);
  EXPECT_DOUBLE_EQ(spearman({1, 2, 3, 4, 5}, {1, 4, 9, 16, 1000}), 1.0);  // ranks, not values
  EXPECT_DOUBLE_EQ(spearman({1, 2, 3, 4}, {4, 3, 2, 1}), -1.0);
  EXPECT_NEAR(spearman({1, 2, 3, 4, 5}, {2, 1, 4, 3, 5}), 0.8, 1e-12);  // 1 - 6 * 4 / (5 * 24)
  // Ties at their mean rank: x ranks 1, 2.5, 2.5, 4 against 1..4, 4.5 / sqrt(4.5 * 5).
  EXPECT_NEAR(spearman({1, 2, 2, 3}, {1, 2, 3, 4}), 4.5 / std::sqrt(22.5), 1e-12);
  EXPECT_NEAR(spearman({3, 1, 2}, {30, 10, 20}), 1.0, 1e-12);  // order of the pairs does not matter
  EXPECT_TRUE(std::isnan(spearman({1, 2}, {1, 2})));
  EXPECT_TRUE(std::isnan(spearman({}, {})));
  EXPECT_TRUE(std::isnan(spearman({1, 1, 1, 1}, {1, 2, 3, 4})));
  EXPECT_TRUE(std::isnan(spearman({1, 2, 3, 4}, {5, 5, 5, 5})));
  EXPECT_TRUE(std::isnan(spearman({1, 2, 3}, {1, 2, 3, 4})));
}

std::vector<TrajectoryPoint> trajectoryOf(const std::vector<std::pair<double, double>>& distance_coverage) {
  std::vector<TrajectoryPoint> t;
  for (const auto& [d, c] : distance_coverage) {
    TrajectoryPoint p;
    p.distance_m = d;
    p.coverage = c;
    t.push_back(p);
  }
  return t;
}

// longestNoGain on a hand-made trajectory: the longest stretch over which coverage rose by less than
// `rise`, among the scans before coverage reached `until`; the 30 m after 95% do not count. Guards:
// stretches after `until` counted, the rise compared with <= (0.02 -> 0.029 is less than 0.01), and a
// stretch measured to the first scan that breaks it instead of the last that does not.
TEST(MissionMetrics, LongestNoGainOnAHandMadeTrajectory) {
  const std::vector<TrajectoryPoint> t = trajectoryOf({{0, 0.0},
                                                       {1, 0.005},
                                                       {2, 0.009},
                                                       {3, 0.02},
                                                       {4, 0.02},
                                                       {5, 0.02},
                                                       {6, 0.025},
                                                       {8, 0.029},
                                                       {9, 0.5},
                                                       {10, 0.96},
                                                       {20, 0.96},
                                                       {40, 0.965}});
  EXPECT_DOUBLE_EQ(longestNoGain(t, 0.01, 0.95), 5.0);  // 3 m to 8 m
  EXPECT_DOUBLE_EQ(longestNoGain(t, 0.01, 1.0), 30.0);  // 10 m to 40 m, now before `until`
  EXPECT_DOUBLE_EQ(longestNoGain(t, 0.5, 0.95), 8.0);   // 0 (or 1) m to 8 (or 9) m: below 0.95 only
  EXPECT_DOUBLE_EQ(longestNoGain(t, 0.001, 0.95), 2.0);  // 3 to 5 m: equal coverage
  EXPECT_DOUBLE_EQ(longestNoGain(t, 0.01, 0.0), 0.0);    // the first scan is already there
  EXPECT_DOUBLE_EQ(longestNoGain({}, 0.01, 0.95), 0.0);
  EXPECT_DOUBLE_EQ(longestNoGain(trajectoryOf({{3, 0.1}}), 0.01, 0.95), 0.0);
}

// A mission's metrics, recomputed from its steps and scans: the rank correlation over the steps that
// chose a view, the longest stretch without a percentage point of coverage before 95% (by brute force
// over every pair of scans), and the distance after the first scan at 95%. Guards: a metric computed
// from other steps (the final one, look-arounds) or another trajectory, and a wrong reference point
// for the distance after 95%.
void expectMetricsConsistent(const MissionResult& r) {
  std::vector<double> predicted, realised;
  for (const StepRecord& st : r.steps) {
    if (st.views == 0) continue;
    predicted.push_back(st.predicted_gain);
    realised.push_back(static_cast<double>(st.new_covered));
  }
  const double rho = spearman(predicted, realised);
  if (std::isnan(rho)) {
    EXPECT_TRUE(std::isnan(r.gain_rank_correlation));
  } else {
    EXPECT_DOUBLE_EQ(r.gain_rank_correlation, rho);
    EXPECT_LE(std::abs(rho), 1.0);
  }
  const std::vector<TrajectoryPoint>& t = r.trajectory;
  ASSERT_FALSE(t.empty());
  std::size_t until = t.size();
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (t[i].coverage >= 0.95) {
      until = i;
      break;
    }
  }
  double longest = 0;
  for (std::size_t i = 0; i < until; ++i)
    for (std::size_t j = i; j < until; ++j)
      if (t[j].coverage - t[i].coverage < 0.01) longest = std::max(longest, t[j].distance_m - t[i].distance_m);
  EXPECT_DOUBLE_EQ(r.longest_no_gain_m, longest);
  if (until == t.size()) {
    EXPECT_TRUE(std::isnan(r.distance_after_95_m));
  } else {
    EXPECT_DOUBLE_EQ(r.distance_after_95_m, r.distance_m - t[until].distance_m);
    EXPECT_GE(r.distance_after_95_m, 0.0);
  }
  EXPECT_GE(r.distance_m, t.back().distance_m);
}

TEST(MissionMetrics, MetricsAreConsistentWithStepsAndTrajectory) {
  {
    SCOPED_TRACE("sf");
    const MissionResult& r = surfaceMission();
    expectMetricsConsistent(r);
    std::size_t chose = 0;
    for (const StepRecord& st : r.steps) chose += st.views > 0 ? 1 : 0;
    EXPECT_GE(chose, 3U);  // enough steps for a correlation
    EXPECT_FALSE(std::isnan(r.gain_rank_correlation));
  }
  {
    SCOPED_TRACE("oracle");
    expectMetricsConsistent(oracleMission());
  }
}

void expectSameMission(const MissionResult& a, const MissionResult& b) {
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
    ASSERT_EQ(a.trajectory[i].pose, b.trajectory[i].pose) << "scan " << i;
    ASSERT_EQ(a.trajectory[i].coverage, b.trajectory[i].coverage) << "scan " << i;
  }
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    EXPECT_EQ(a.steps[i].predicted_gain, b.steps[i].predicted_gain) << "step " << i;
    EXPECT_EQ(a.steps[i].seen_targets, b.steps[i].seen_targets) << "step " << i;
    EXPECT_EQ(a.steps[i].tour_cost_m, b.steps[i].tour_cost_m) << "step " << i;
  }
  EXPECT_EQ(a.distance_m, b.distance_m);
  EXPECT_EQ(a.termination, b.termination);
  EXPECT_EQ(a.remaining.size(), b.remaining.size());
  EXPECT_EQ(a.unresolvable_count, b.unresolvable_count);
}

// The same seed gives the same mission with one thread and two: sf with the tour and the probe gain
// (whose clusters, tours and gains run in parallel), and the oracle (whose candidate poses and tour
// costs do). Guards: a parallel reduction whose result depends on the split, and a tour or cover
// whose ties are broken by the order threads finish in.
TEST(MissionDeterminism, TourProbesAndOracleAtOneAndTwoThreads) {
  {
    SCOPED_TRACE("sf, tour, probes");
    const MissionResult one = tinyRun(tinyParams(ExploreMethod::kSurface, 5), 1);
    expectSameMission(surfaceMission(), one);
    double tour = 0;
    for (const StepRecord& st : one.steps) tour += st.tour_cost_m;
    EXPECT_GT(tour, 0.0);  // the tour did run
  }
  {
    SCOPED_TRACE("oracle");
    expectSameMission(oracleMission(), tinyRun(tinyParams(ExploreMethod::kOracle, 5), 1));
  }
}

}  // namespace
}  // namespace surfront
