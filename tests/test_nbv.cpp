#include <surfront/planner/planner.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <utility>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tbb/task_arena.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/planner/path_cost.h>
#include "probe_scenes.h"
#include "test_utils.h"

namespace surfront {
namespace {

// The paper's planner (Eq. 1's visible frontier length, the best utility), which most tests here check
// Alg. 1 and the utility with; the probe gain and the tour have tests of their own below.
NbvParams paperParams() {
  NbvParams p;
  p.gain = NbvGain::kPaper;
  p.mode = NbvMode::kGreedy;
  return p;
}

constexpr double kRes = 0.1;

// Visibility options for rays that start at height z (m), as the planner's views do.
VisibilityOptions raysFromHeight(double z) {
  VisibilityOptions o;
  o.rays_from_z_m = z;
  return o;
}

// A floor (voxels z = 0, top at 0.1 m) with Free space above it over voxel x, y in [lo, hi].
VoxelStore openFloor(const Index3& lo, const Index3& hi) {
  VoxelStore s(kRes);
  s.fillBox(Index3(lo.x(), lo.y(), 0), Index3(hi.x(), hi.y(), 0), VoxelState::kOccupied);
  s.fillBox(Index3(lo.x(), lo.y(), 1), Index3(hi.x(), hi.y(), 20), VoxelState::kFree);
  return s;
}

Eigen::Vector3d centre(const Index3& v) { return (v.cast<double>().array() + 0.5).matrix() * kRes; }

Representative rep(std::uint32_t id, const Index3& voxel, const Eigen::Vector3d& s, const Eigen::Vector3d& n,
                   double length = 0.5) {
  Representative r;
  r.id = id;
  r.p = centre(voxel);
  r.s = s;
  r.n = n;
  r.length = length;
  return r;
}

RobotPose poseAt(double x, double y, double yaw = 0.0) { return RobotPose{Eigen::Vector3d(x, y, 0.6), yaw}; }

// Wall x in [2.0, 2.2) m, y up to 1.0 m; a post at x = 3.0 m behind it whose voxel (30, 0, 3) is the
// frontier, to be viewed from -x (s = +x). The robot stands on the -x side of the wall; the only views
// that see the frontier look around the wall's end.
struct CornerScene {
  VoxelStore store{kRes};
  FrontierResult frontiers;
  Index3 target = Index3(30, 0, 3);
  CornerScene() {
    store = openFloor(Index3(-30, -30, 0), Index3(60, 60, 0));
    store.fillBox(Index3(20, -30, 1), Index3(21, 9, 15), VoxelState::kOccupied);
    store.fillBox(Index3(30, 0, 1), Index3(30, 0, 4), VoxelState::kOccupied);
    store.refreshExposed();
    frontiers.representatives.push_back(rep(7, target, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(-1, 0, 0)));
  }
};

TEST(Nbv, FrontierBehindAWallCornerIsSeenAroundIt) {
  CornerScene scene;
  NbvParams params = paperParams();
  params.sampler.n_w = 1000;
  params.sampler.n_w_test = 1000;  // one frontier: let Alg. 1 find the way round the corner
  std::vector<ViewSample> samples;
  const NbvResult r = planNextBestView(scene.store, scene.frontiers, poseAt(0.5, -1.0), params, 3, &samples);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  const Visibility vis(scene.store);
  const SensorModel& sensor = params.sampler.sensor;
  const ViewTarget t = representativeTargets(scene.store, scene.frontiers.representatives)[0];
  for (const NbvView& v : r.views) {
    // Every candidate that claims the frontier sees it unoccluded, in range and in both FOV angles.
    ASSERT_EQ(v.visible, std::vector<std::uint32_t>{7});
    EXPECT_TRUE(inRange(v.pose.position_m, t.p, sensor));
    EXPECT_TRUE(inVerticalFov(v.pose.position_m, t.p, sensor));
    EXPECT_TRUE(inHorizontalFov(v.pose, t.p, sensor));
    EXPECT_TRUE(vis.visible(v.pose.position_m.cast<float>(), t.voxel));
  }
  const NbvView& best = r.views.front();
  const Eigen::Vector2i c = r.ground.cellOf(best.pose.position_m.x(), best.pose.position_m.y());
  EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.sampler.robot_radius_m));
  // Not behind the wall: past its end or in the gap between the wall and the post.
  EXPECT_TRUE(best.pose.position_m.y() > 1.0 || best.pose.position_m.x() > 2.2);
  ASSERT_FALSE(r.path.empty());
  if (best.pose.position_m.x() > 2.2) {
    double max_y = -1e9;
    for (const auto& p : r.path) max_y = std::max(max_y, p.y());
    EXPECT_GT(max_y, 1.0);  // the path goes round the wall's end
  }
  // Alg. 1 did meet views that see the frontier only through the wall, and turned them down.
  int through_wall = 0;
  for (const ViewSample& s : samples) {
    if (s.outcome == ViewSample::Outcome::kNotVisible && inRange(s.w, t.p, sensor) &&
        inVerticalFov(s.w, t.p, sensor) && s.w.x() < 2.0 && s.w.y() < 0.9)
      ++through_wall;
  }
  EXPECT_GT(through_wall, 0);
  // A pose straight in front of it through the wall: in range and FOV, but it does not see it.
  const SensorPose behind{Eigen::Vector3d(1.0, 0.05, 0.6), 0.0};
  EXPECT_TRUE(inRange(behind.position_m, t.p, sensor) && inHorizontalFov(behind, t.p, sensor) &&
              inVerticalFov(behind.position_m, t.p, sensor));
  EXPECT_FALSE(seesTarget(behind, t, sensor, vis));
}

// Near frontier A (one 0.5 m piece) and far frontier B (one 0.5 m piece) with a second far piece C
// beside B, so the views of the far frontier see twice the length.
FrontierResult nearAndFar() {
  FrontierResult f;
  const Eigen::Vector3d s(1, 0, 0), n(0, 0, 1);
  f.representatives.push_back(rep(0, Index3(25, 5, 0), s, n));
  f.representatives.push_back(rep(1, Index3(95, 5, 0), s, n));
  f.representatives.push_back(rep(2, Index3(95, 10, 0), s, n));
  return f;
}

TEST(Nbv, GammaTradesCostAgainstInformation) {
  VoxelStore store = openFloor(Index3(-20, -40, 0), Index3(140, 40, 0));
  store.refreshExposed();
  const FrontierResult f = nearAndFar();
  NbvParams params = paperParams();
  params.sampler.n_w_test = 50;
  const NbvResult cheap = planNextBestView(store, f, poseAt(0.5, 0.5), params, 11);
  ASSERT_FALSE(cheap.views.empty()) << cheap.reason;
  EXPECT_EQ(cheap.views.front().target_id, 0U);
  EXPECT_EQ(cheap.views.front().visible, std::vector<std::uint32_t>{0});
  params.gamma = 0.99;
  const NbvResult greedy = planNextBestView(store, f, poseAt(0.5, 0.5), params, 11);
  ASSERT_FALSE(greedy.views.empty());
  const std::vector<std::uint32_t> both{1, 2};
  EXPECT_EQ(greedy.views.front().visible, both);
  EXPECT_DOUBLE_EQ(greedy.views.front().info, 1.0);
  // Ranked best first, with U = gamma I - (1 - gamma) C.
  for (std::size_t i = 0; i < greedy.views.size(); ++i) {
    const NbvView& v = greedy.views[i];
    EXPECT_NEAR(v.utility, 0.99 * v.info - 0.01 * v.cost, 1e-12);
    if (i > 0) {
      EXPECT_GE(greedy.views[i - 1].utility, v.utility);
    }
  }
}

TEST(Nbv, NoFrontierGivesAnEmptyResultWithAReason) {
  VoxelStore store = openFloor(Index3(-20, -20, 0), Index3(20, 20, 0));
  store.refreshExposed();
  const NbvResult r = planNextBestView(store, FrontierResult{}, poseAt(0.05, 0.05), paperParams());
  EXPECT_TRUE(r.views.empty());
  EXPECT_NE(r.reason.find("no frontier"), std::string::npos) << r.reason;
  const NbvResult ff = planNextBestView(store, std::vector<FrontierPatch>{}, poseAt(0.05, 0.05), paperParams());
  EXPECT_TRUE(ff.views.empty());
  EXPECT_FALSE(ff.reason.empty());
}

// A floor over voxels x, y in [-40, 40] with the robot's pen on it: walls one voxel thick round the
// square of voxels [-9, 9] (x, y in [-0.9, 1.0) m), Free inside.
VoxelStore penScene() {
  VoxelStore store = openFloor(Index3(-40, -40, 0), Index3(40, 40, 0));
  store.fillBox(Index3(-10, -10, 1), Index3(10, 10, 10), VoxelState::kOccupied);
  store.fillBox(Index3(-9, -9, 1), Index3(9, 9, 10), VoxelState::kFree);
  store.refreshExposed();
  return store;
}

TEST(Nbv, NoReachableViewGivesAnEmptyResultWithAReason) {
  // The robot is shut in its pen; the frontier lies outside it, viewed from outside.
  const VoxelStore store = penScene();
  FrontierResult f;
  f.representatives.push_back(rep(0, Index3(30, 0, 0), Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(0, 0, 1)));
  const NbvResult r = planNextBestView(store, f, poseAt(0.05, 0.05), paperParams());
  EXPECT_TRUE(r.views.empty());
  EXPECT_NE(r.reason.find("no reachable view"), std::string::npos) << r.reason;
}

TEST(Nbv, BadPosesThrowParameterError) {
  CornerScene scene;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, poseAt(nan, 0)), ParameterError);
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, RobotPose{Eigen::Vector3d(0, 0, 0.6), nan}),
               ParameterError);
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, poseAt(100, 0)), ParameterError);
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, poseAt(2.05, -1.0)), ParameterError);  // wall
  NbvParams bad = paperParams();
  bad.sampler.r_min_m = 3.0;
  bad.sampler.r_max_m = 2.0;
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, poseAt(0.5, -1.0), bad), ParameterError);
}

TEST(Nbv, ParametersAreSettableAndChecked) {
  NbvParams p = paperParams();
  setNbvParam(p, "sensor.range_m=5");
  EXPECT_DOUBLE_EQ(p.sampler.sensor.range_m, 5);
  setNbvParam(p, "ground.estimate_floor=false");
  EXPECT_FALSE(p.estimate_floor);
  setNbvParam(p, "sampling.n_q=7");
  EXPECT_EQ(p.sampler.n_q, 7);
  EXPECT_THROW(setNbvParam(p, "sampling.n_q=2.5"), ParameterError);
  EXPECT_THROW(setNbvParam(p, "utility.gamma=1.5"), ParameterError);
  EXPECT_THROW(setNbvParam(p, "sampling.theta_b_rad=2"), ParameterError);
  EXPECT_THROW(setNbvParam(p, "nope=1"), ParameterError);
  EXPECT_THROW(setNbvParam(p, "sensor.range_m=abc"), ParameterError);
  try {
    setNbvParam(p, "robot.radius_m=-1");
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("robot.radius_m"), std::string::npos);
  }
  for (const NbvParamInfo& info : nbvParamInfo()) {
    EXPECT_FALSE(info.reason.empty()) << info.name;
    EXPECT_FALSE(info.unit.empty()) << info.name;
  }
}

// A floor whose rim at x = 6.0 m borders Unknown space: the real pipeline finds its frontier.
VoxelStore rimScene() {
  VoxelStore s(kRes);
  s.fillBox(Index3(-30, -30, -4), Index3(59, 30, 20), VoxelState::kFree);
  s.fillBox(Index3(-30, -30, 0), Index3(59, 30, 0), VoxelState::kOccupied);
  s.fillBox(Index3(10, -5, 1), Index3(14, 5, 8), VoxelState::kOccupied);  // a box in the way
  s.refreshExposed();
  return s;
}

TEST(Nbv, EverySampleSatisfiesWhatItWasCheckedFor) {
  const VoxelStore store = rimScene();
  const FrontierResult fr = Pipeline().run(store);
  ASSERT_GT(fr.representatives.size(), 3U);
  NbvParams params = paperParams();
  std::vector<ViewSample> samples;
  const RobotPose pose = poseAt(0.05, 0.05);
  const NbvResult r = planNextBestView(store, fr, pose, params, 5, &samples);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  EXPECT_LE(r.views.size(), static_cast<std::size_t>(params.sampler.n_q));
  const std::vector<ViewTarget> targets = representativeTargets(store, fr.representatives);
  const Visibility vis(store);
  const SensorModel& sensor = params.sampler.sensor;
  const Eigen::Vector2i start = r.ground.cellOf(pose.position_m.x(), pose.position_m.y());
  const PathCostField paths(r.ground, start, params.sampler.robot_radius_m);
  std::map<std::uint32_t, int> drawn, tested, accepted;
  for (const ViewSample& s : samples) {
    const ViewTarget& f = targets[s.target];
    ++drawn[s.target];
    const Eigen::Vector2d off = (s.w - f.p).head<2>();
    EXPECT_GE(off.norm(), params.sampler.r_min_m - 1e-9);
    EXPECT_LE(off.norm(), params.sampler.r_max_m + 1e-9);
    const Eigen::Vector2d dir = f.view_dir.head<2>().normalized();
    EXPECT_LE(std::acos(std::clamp(off.normalized().dot(dir), -1.0, 1.0)), params.sampler.theta_b_rad + 1e-9);
    EXPECT_NEAR(s.w.z(), r.ground.floorZ() + params.sampler.sensor_height_m, 1e-12);
    const Eigen::Vector2i c = r.ground.cellOf(s.w.x(), s.w.y());
    if (s.outcome == ViewSample::Outcome::kTooClose) {
      EXPECT_TRUE(!r.ground.inside(c.x(), c.y()) ||
                  r.ground.clearance(c.x(), c.y()) < params.sampler.robot_radius_m);
      continue;
    }
    ++tested[s.target];
    EXPECT_GE(r.ground.clearance(c.x(), c.y()), params.sampler.robot_radius_m);
    if (s.outcome == ViewSample::Outcome::kNotVisible) continue;
    EXPECT_TRUE(inRange(s.w, f.p, sensor));
    EXPECT_TRUE(inVerticalFov(s.w, f.p, sensor));
    EXPECT_TRUE(vis.visible(s.w.cast<float>(), f.voxel));
    if (s.outcome == ViewSample::Outcome::kNotFree) continue;
    ++accepted[s.target];
    EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.sampler.robot_radius_m));
    EXPECT_TRUE(paths.reachable(c.x(), c.y()));
    EXPECT_TRUE(inHorizontalFov(SensorPose{s.w, s.yaw_rad}, f.p, sensor));
  }
  for (const auto& [t, n] : drawn) EXPECT_LE(n, params.sampler.n_w);
  for (const auto& [t, n] : tested) EXPECT_LE(n, params.sampler.n_w_test);
  for (const auto& [t, n] : accepted) EXPECT_EQ(n, 1);
  std::size_t total = 0;
  for (const auto& [t, n] : accepted) total += n;
  EXPECT_EQ(total, r.views.size());
  // The best view's path runs through C_free from the robot to it.
  ASSERT_FALSE(r.path.empty());
  for (std::size_t i = 1; i < r.path.size(); ++i) {
    const Eigen::Vector2i c = r.ground.cellOf(r.path[i].x(), r.path[i].y());
    EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.sampler.robot_radius_m));
  }
}

void expectSameViews(const NbvResult& a, const NbvResult& b) {
  ASSERT_EQ(a.views.size(), b.views.size());
  for (std::size_t i = 0; i < a.views.size(); ++i) {
    EXPECT_EQ(a.views[i].pose.position_m, b.views[i].pose.position_m) << i;
    EXPECT_EQ(a.views[i].pose.yaw_rad, b.views[i].pose.yaw_rad) << i;
    EXPECT_EQ(a.views[i].utility, b.views[i].utility) << i;
    EXPECT_EQ(a.views[i].visible, b.views[i].visible) << i;
  }
  EXPECT_EQ(a.path, b.path);
}

TEST(Nbv, SameSeedSameViewsForOneAndTwoThreads) {
  const VoxelStore store = rimScene();
  const FrontierResult fr = Pipeline().run(store);
  const FreeSpaceResult ff = runFreeSpacePipeline(store);
  auto plan = [&](int threads, std::uint64_t seed, bool surface) {
    tbb::task_arena arena(threads);
    NbvResult r;
    arena.execute([&] {
      r = surface ? planNextBestView(store, fr, poseAt(0.05, 0.05), paperParams(), seed)
                  : planNextBestView(store, ff.patches, poseAt(0.05, 0.05), paperParams(), seed);
    });
    return r;
  };
  for (bool surface : {true, false}) {
    const NbvResult one = plan(1, 42, surface), two = plan(2, 42, surface);
    ASSERT_FALSE(one.views.empty()) << surface << " " << one.reason;
    expectSameViews(one, two);
    const NbvResult other = plan(2, 43, surface);
    EXPECT_NE(other.views.front().pose.position_m, one.views.front().pose.position_m) << surface;
  }
}

TEST(Nbv, FreeSpaceBaselineUsesRayCastGain) {
  const VoxelStore store = rimScene();
  const FreeSpaceResult ff = runFreeSpacePipeline(store);
  ASSERT_FALSE(ff.patches.empty());
  const NbvResult r = planNextBestView(store, ff.patches, poseAt(0.05, 0.05), paperParams(), 9);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  RayGainParams rg;
  for (const NbvView& v : r.views) EXPECT_EQ(v.info_raw, static_cast<double>(rayCastGain(store, v.pose, rg)));
  EXPECT_DOUBLE_EQ(std::max_element(r.views.begin(), r.views.end(),
                                    [](const NbvView& a, const NbvView& b) { return a.info < b.info; })
                       ->info,
                   1.0);
}

// Without `samples` the sampler casts rays only where a view can still be accepted and the scene
// holds only the chunks within reach of the reachable cells; with a kept scene it builds none. All
// three give the views Alg. 1's order (with diagnostics, full scene) gives.
TEST(Nbv, FastPathRestrictedSceneAndKeptSceneGiveTheSameViews) {
  const VoxelStore store = rimScene();
  const FrontierResult fr = Pipeline().run(store);
  const FreeSpaceResult ff = runFreeSpacePipeline(store);
  const Visibility kept(store);
  CornerScene corner;
  const Visibility corner_kept(corner.store);
  for (std::uint64_t seed : {1, 5, 42}) {
    for (bool surface : {true, false}) {
      auto plan = [&](std::vector<ViewSample>* samples, const Visibility* scene) {
        return surface ? planNextBestView(store, fr, poseAt(0.05, 0.05), paperParams(), seed, samples, true, scene)
                       : planNextBestView(store, ff.patches, poseAt(0.05, 0.05), paperParams(), seed, samples, true,
                                          scene);
      };
      std::vector<ViewSample> samples;
      const NbvResult full = plan(&samples, nullptr);
      ASSERT_FALSE(full.views.empty()) << full.reason;
      expectSameViews(full, plan(nullptr, nullptr));
      expectSameViews(full, plan(nullptr, &kept));
    }
    NbvParams params = paperParams();
    params.sampler.n_w = 1000;
    params.sampler.n_w_test = 1000;
    std::vector<ViewSample> samples;
    const NbvResult a = planNextBestView(corner.store, corner.frontiers, poseAt(0.5, -1.0), params, seed, &samples);
    ASSERT_FALSE(a.views.empty());
    expectSameViews(a, planNextBestView(corner.store, corner.frontiers, poseAt(0.5, -1.0), params, seed));
    expectSameViews(a, planNextBestView(corner.store, corner.frontiers, poseAt(0.5, -1.0), params, seed, nullptr,
                                        false, &corner_kept));
  }
}

TEST(Nbv, SceneLeavesOutChunksBeyondReachOfTheReachableCells) {
  // The robot's pen (walls all round) and, 20 m away, a block no ray from inside the pen can reach.
  VoxelStore store = openFloor(Index3(-40, -40, 0), Index3(260, 40, 0));
  store.fillBox(Index3(-30, -30, 1), Index3(30, 30, 10), VoxelState::kOccupied);
  store.fillBox(Index3(-29, -29, 1), Index3(29, 29, 10), VoxelState::kFree);
  store.fillBox(Index3(200, -10, 1), Index3(220, 10, 10), VoxelState::kOccupied);
  store.refreshExposed();
  FrontierResult f;
  f.representatives.push_back(rep(0, Index3(20, 0, 10), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(-1, 0, 0)));
  f.representatives.push_back(rep(1, Index3(210, 0, 11), Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, 1)));
  std::vector<ViewSample> samples;
  const NbvResult full = planNextBestView(store, f, poseAt(0.05, 0.05), paperParams(), 3, &samples);
  const NbvResult fast = planNextBestView(store, f, poseAt(0.05, 0.05), paperParams(), 3);
  // Every chunk, less the faces no ray from the views' height enters first.
  const Visibility all(store, raysFromHeight(full.ground.floorZ() + paperParams().sampler.sensor_height_m));
  EXPECT_EQ(full.scene_quads, all.stats().quads);
  EXPECT_LT(all.stats().quads, Visibility(store).stats().quads);
  EXPECT_LT(fast.scene_quads, full.scene_quads);
  EXPECT_LT(fast.scene_chunks, all.stats().chunks);
  expectSameViews(full, fast);
}

// decideNextBestView builds the ground map, path costs and scene while the detection runs: the same
// views as the detector followed by planNextBestView, for both methods at 1 and 2 threads.
TEST(Nbv, DecisionEqualsTheDetectionThenThePlan) {
  const VoxelStore store = rimScene();
  for (const int threads : {1, 2}) {
    tbb::task_arena arena(threads);
    arena.execute([&] {
      for (const bool surface : {true, false}) {
        const NbvDecision d = decideNextBestView(store, poseAt(0.05, 0.05),
                                                 surface ? NbvMethod::kSurface : NbvMethod::kFreeSpace, paperParams(), 5);
        NbvResult seq;
        if (surface) {
          const FrontierResult fr = Pipeline().run(store);
          EXPECT_EQ(d.frontiers.representatives.size(), fr.representatives.size());
          seq = planNextBestView(store, fr, poseAt(0.05, 0.05), paperParams(), 5);
        } else {
          const FreeSpaceResult ff = runFreeSpacePipeline(store);
          EXPECT_EQ(d.free_space.patches.size(), ff.patches.size());
          seq = planNextBestView(store, ff.patches, poseAt(0.05, 0.05), paperParams(), 5);
        }
        ASSERT_FALSE(d.plan.views.empty()) << d.plan.reason;
        expectSameViews(seq, d.plan);
        EXPECT_GT(d.detection_ms, 0.0);
        EXPECT_GE(d.total_ms, d.detection_ms);
        EXPECT_GT(d.plan.timings.visibility_ms, 0.0);
        // Not threaded: the same, one after the other.
        expectSameViews(seq, decideNextBestView(store, poseAt(0.05, 0.05),
                                                surface ? NbvMethod::kSurface : NbvMethod::kFreeSpace, paperParams(), 5,
                                                false)
                                 .plan);
      }
    });
  }
}

// The offset bounds NbvSetup builds its scene with hold for every target of a real map, and the
// decision there equals the detection followed by the plan.
TEST(Nbv, TargetOffsetBoundsHoldOnARealMapAndTheDecisionMatches) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  const double res = map.store.resolution();
  const RobotPose pose{Eigen::Vector3d(12.36, -0.36, 0.5), 0.0};  // bench_nbv's
  const FrontierResult fr = Pipeline().run(map.store);
  const FreeSpaceResult ff = runFreeSpacePipeline(map.store);
  auto maxOffset = [&](const std::vector<ViewTarget>& targets) {
    double off = 0;
    for (const ViewTarget& t : targets) off = std::max(off, (map.store.centre(t.voxel) - t.p).norm());
    return off;
  };
  const double sf_off = maxOffset(representativeTargets(map.store, fr.representatives));
  const double ff_off = maxOffset(patchTargets(ff.patches));
  EXPECT_GT(sf_off, 0.5 * res);  // the bound is not idle: some targets are the open neighbour
  EXPECT_LE(sf_off, representativeTargetOffset(res));
  EXPECT_LE(ff_off, patchTargetOffset(FreeSpaceParams{}.cluster));
  const NbvDecision sf = decideNextBestView(map.store, pose, NbvMethod::kSurface, paperParams());
  const NbvResult sf_seq = planNextBestView(map.store, fr, pose, paperParams());
  ASSERT_FALSE(sf.plan.views.empty()) << sf.plan.reason;
  expectSameViews(sf_seq, sf.plan);
  // The setup's scene has the chunks of the looser bound: at least those of the plan's own.
  EXPECT_GE(sf.plan.scene_quads, sf_seq.scene_quads);
  // The planner's own scene leaves out the chunks, layers and faces its rays cannot meet first; the
  // full scene, kept, gives the same views for both methods.
  const Visibility full_scene(map.store);
  EXPECT_LT(sf_seq.scene_quads, full_scene.stats().quads / 2);
  expectSameViews(sf_seq, planNextBestView(map.store, fr, pose, paperParams(), 1, nullptr, true, &full_scene));
  expectSameViews(planNextBestView(map.store, ff.patches, pose, paperParams()),
                  planNextBestView(map.store, ff.patches, pose, paperParams(), 1, nullptr, true, &full_scene));
  const NbvDecision fd = decideNextBestView(map.store, pose, NbvMethod::kFreeSpace, paperParams());
  ASSERT_FALSE(fd.plan.views.empty()) << fd.plan.reason;
  expectSameViews(planNextBestView(map.store, ff.patches, pose, paperParams()), fd.plan);
}

// Without recorded samples the sampler skips the targets that have no acceptable cell (clearance,
// C_free, reachable) in the bounding box of the annular sector their samples are drawn from; a plan
// that records samples evaluates every target. On geb079 from bench_nbv's pose: the views are the
// same; every recorded sample lies in its target's sector; and most targets have no acceptable cell
// even within r_max in x and y (a looser box than the sampler's), and no recorded sample of those was
// accepted or landed on an acceptable cell.
TEST(Nbv, SkippedTargetsCouldNotGetAViewOnARealMap) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  const RobotPose pose{Eigen::Vector3d(12.36, -0.36, 0.5), 0.0};  // bench_nbv's
  const FrontierResult fr = Pipeline().run(map.store);
  const NbvParams params = paperParams();
  const GroundSamplerParams& sp = params.sampler;
  const NbvResult fast = planNextBestView(map.store, fr, pose, params, 3);
  std::vector<ViewSample> samples;
  const NbvResult full = planNextBestView(map.store, fr, pose, params, 3, &samples);
  ASSERT_FALSE(full.views.empty()) << full.reason;
  expectSameViews(full, fast);

  // The rule, by a scan over the cells of each target's box.
  const GroundMap& g = full.ground;
  const PathCostField paths(g, g.cellOf(pose.position_m.x(), pose.position_m.y()), sp.robot_radius_m);
  auto acceptable = [&](int cx, int cy) {
    return g.inside(cx, cy) && paths.reachable(cx, cy) && g.clearance(cx, cy) >= sp.robot_radius_m &&
           g.inCFree(cx, cy, sp.robot_radius_m);
  };
  const std::vector<ViewTarget> targets = representativeTargets(map.store, fr.representatives);
  std::vector<char> hopeless(targets.size(), 1);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const Eigen::Vector3d& p = targets[i].p;
    const Eigen::Vector2i lo = g.cellOf(p.x() - sp.r_max_m, p.y() - sp.r_max_m);
    const Eigen::Vector2i hi = g.cellOf(p.x() + sp.r_max_m, p.y() + sp.r_max_m);
    for (int cy = lo.y() - 1; cy <= hi.y() + 1 && hopeless[i]; ++cy)
      for (int cx = lo.x() - 1; cx <= hi.x() + 1 && hopeless[i]; ++cx)
        if (acceptable(cx, cy)) hopeless[i] = 0;
  }
  const auto n_hopeless = std::count(hopeless.begin(), hopeless.end(), 1);
  EXPECT_GT(n_hopeless, 0);
  EXPECT_LT(n_hopeless, static_cast<std::ptrdiff_t>(targets.size()));
  std::size_t hopeless_samples = 0;
  for (const ViewSample& s : samples) {
    if (!hopeless[s.target]) continue;
    ++hopeless_samples;
    const Eigen::Vector2i c = g.cellOf(s.w.x(), s.w.y());
    EXPECT_FALSE(acceptable(c.x(), c.y())) << "target " << s.target;
    EXPECT_NE(s.outcome, ViewSample::Outcome::kAccepted) << "target " << s.target;
  }
  EXPECT_GT(hopeless_samples, 10'000U);  // the recorded run did evaluate them

  // The sector: distance in [r_min, r_max] and direction within theta_b of the target's view
  // direction on the floor (for the targets that have one; the others use the sensor's direction).
  std::size_t in_sector = 0;
  for (const ViewSample& s : samples) {
    const ViewTarget& t = targets[s.target];
    const Eigen::Vector2d dir = t.view_dir.head<2>();
    if (dir.norm() < 1e-3) continue;
    const Eigen::Vector2d off = s.w.head<2>() - t.p.head<2>();
    EXPECT_GE(off.norm(), sp.r_min_m - 1e-9);
    EXPECT_LE(off.norm(), sp.r_max_m + 1e-9);
    EXPECT_GE(off.normalized().dot(dir.normalized()), std::cos(sp.theta_b_rad) - 1e-9);
    ++in_sector;
  }
  EXPECT_GT(in_sector, samples.size() / 2);
}

// A setup whose bound the targets break, and a plan that records samples, build their own scene:
// still the same views. A setup plans once.
TEST(Nbv, SetupWithATooSmallBoundOrWithSamplesStillGivesTheSameViews) {
  CornerScene corner;  // the target voxel is the open neighbour of p: an offset of one voxel
  const RobotPose pose = poseAt(0.5, -1.0);
  const NbvResult seq = planNextBestView(corner.store, corner.frontiers, pose, paperParams(), 2);
  ASSERT_FALSE(seq.views.empty()) << seq.reason;
  NbvSetup tight(corner.store, pose, paperParams(), 0.0);
  EXPECT_GT(tight.timings().visibility_ms, 0.0);
  const NbvResult a = planNextBestView(std::move(tight), corner.frontiers, 2);
  expectSameViews(seq, a);
  EXPECT_EQ(a.scene_quads, seq.scene_quads);  // rebuilt for the targets, not the setup's
  EXPECT_THROW((void)planNextBestView(std::move(tight), corner.frontiers, 2), ParameterError);  // NOLINT: used
  EXPECT_THROW((void)tight.ground(), ParameterError);  // NOLINT: used
  std::vector<ViewSample> samples;
  const NbvResult b = planNextBestView(
      NbvSetup(corner.store, pose, paperParams(), representativeTargetOffset(kRes)), corner.frontiers, 2, &samples);
  expectSameViews(seq, b);
  EXPECT_FALSE(samples.empty());
  const Visibility all(corner.store, raysFromHeight(b.ground.floorZ() + paperParams().sampler.sensor_height_m));
  EXPECT_EQ(b.scene_quads, all.stats().quads);
}

TEST(Nbv, DecisionWithABadPoseThrowsAfterTheDetectionFinishes) {
  CornerScene corner;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const bool threaded : {true, false}) {
    for (const NbvMethod m : {NbvMethod::kSurface, NbvMethod::kFreeSpace}) {
      EXPECT_THROW((void)decideNextBestView(corner.store, poseAt(nan, 0), m, paperParams(), 1, threaded),
                   ParameterError);
      EXPECT_THROW((void)decideNextBestView(corner.store, poseAt(2.05, -1.0), m, paperParams(), 1, threaded),
                   ParameterError);  // in the wall
    }
  }
  PipelineParams bad;
  bad.contours.d_merge_m = -1.0;
  EXPECT_THROW((void)decideNextBestView(corner.store, poseAt(0.5, -1.0), NbvMethod::kSurface, paperParams(), 1, true,
                                        bad),
               ParameterError);
}

// invokeBoth runs both functions to their end even when one throws (TBB would cancel the other's
// nested loops), and rethrows f's exception first.
TEST(InvokeBoth, BothFinishAndTheErrorComesBackAfterwards) {
  for (const bool threaded : {true, false}) {
    std::vector<std::uint8_t> done(1 << 16, 0);
    bool f_ran = false;
    try {
      invokeBoth(
          threaded,
          [&] {
            f_ran = true;
            throw ParameterError("from f");
          },
          [&] {
            for (int round = 0; round < 20; ++round) {
              parallelFor(tbb::blocked_range<std::size_t>(0, done.size(), 64),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                            for (std::size_t i = r.begin(); i != r.end(); ++i) done[i] = 1;
                          });
            }
            throw std::runtime_error("from g");
          });
      ADD_FAILURE() << "no exception";
    } catch (const ParameterError& e) {
      EXPECT_STREQ(e.what(), "from f");
    }
    EXPECT_TRUE(f_ran);
    EXPECT_EQ(std::count(done.begin(), done.end(), 1), static_cast<std::ptrdiff_t>(done.size())) << threaded;
    EXPECT_THROW(invokeBoth(threaded, [] {}, [] { throw std::runtime_error("g"); }), std::runtime_error);
  }
}

TEST(TargetGrid, WithinEqualsAScanOverEveryTarget) {
  std::vector<ViewTarget> targets(3000);
  std::uint64_t x = 12345;
  auto next = [&] {
    x = x * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(x >> 11) * 0x1.0p-53;
  };
  for (auto& t : targets) t.p = Eigen::Vector3d(20 * next() - 10, 20 * next() - 10, 4 * next() - 1);
  for (int i = 0; i < 10; ++i) targets[static_cast<std::size_t>(i)].p = targets[0].p;  // duplicates
  for (double radius : {0.1, 1.5, 3.5}) {
    const TargetGrid grid(targets, radius);
    for (int q = 0; q < 200; ++q) {
      const Eigen::Vector3d c = q < 10 ? targets[static_cast<std::size_t>(q)].p
                                       : Eigen::Vector3d(24 * next() - 12, 24 * next() - 12, 6 * next() - 2);
      for (double r : {radius, 0.5 * radius}) {
        std::vector<std::uint32_t> got, want;
        grid.within(c, r * r, &got);
        for (std::uint32_t i = 0; i < targets.size(); ++i)
          if ((targets[i].p - c).squaredNorm() <= r * r) want.push_back(i);
        EXPECT_EQ(got, want);
      }
    }
  }
}

TEST(Nbv, RegionBoundsCFreeAndTheViews) {
  const VoxelStore store = rimScene();
  const FrontierResult fr = Pipeline().run(store);
  NbvParams params = paperParams();
  const NbvResult open = planNextBestView(store, fr, poseAt(0.05, 0.05), params, 5);
  ASSERT_FALSE(open.views.empty());
  double max_x = -1e9;
  for (const NbvView& v : open.views) max_x = std::max(max_x, v.pose.position_m.x());
  ASSERT_GT(max_x, 2.0);  // without a region, views beyond x = 2 m
  setNbvParam(params, "ground.region_max_x_m=2.0");
  setNbvParam(params, "ground.region_min_y_m=-1.0");
  EXPECT_DOUBLE_EQ(params.region.max().x(), 2.0);
  EXPECT_DOUBLE_EQ(params.region.min().y(), -1.0);
  EXPECT_DOUBLE_EQ(params.region.min().x(), -NbvParams::kRegionUnbounded);  // sides not set stay open
  const NbvResult r = planNextBestView(store, fr, poseAt(0.05, 0.05), params, 5);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  for (const NbvView& v : r.views) {
    const Eigen::Vector2i c = r.ground.cellOf(v.pose.position_m.x(), v.pose.position_m.y());
    const Eigen::Vector2d centre = r.ground.cellCentre(c.x(), c.y());
    EXPECT_LE(centre.x(), 2.0);
    EXPECT_GE(centre.y(), -1.0);
  }
  for (const Eigen::Vector2d& p : r.path) EXPECT_TRUE(p.x() <= 2.0 && p.y() >= -1.0);
  for (int cy = 0; cy < r.ground.height(); ++cy) {
    for (int cx = 0; cx < r.ground.width(); ++cx) {
      const Eigen::Vector2d c = r.ground.cellCentre(cx, cy);
      if (c.x() > 2.0 || c.y() < -1.0) {
        EXPECT_FALSE(r.ground.inCFree(cx, cy, params.sampler.robot_radius_m));
      }
      EXPECT_EQ(r.ground.inCFree(cx, cy, params.sampler.robot_radius_m),
                open.ground.inCFree(cx, cy, params.sampler.robot_radius_m) && c.x() <= 2.0 && c.y() >= -1.0);
    }
  }
  // Set in C++ as a box (the mission loop's way); an empty box is unbounded.
  NbvParams boxed = paperParams();
  boxed.region = Eigen::AlignedBox2d(Eigen::Vector2d(-1e9, -1.0), Eigen::Vector2d(2.0, 1e9));
  expectSameViews(r, planNextBestView(store, fr, poseAt(0.05, 0.05), boxed, 5));
  boxed.region = Eigen::AlignedBox2d();
  expectSameViews(open, planNextBestView(store, fr, poseAt(0.05, 0.05), boxed, 5));
  // Inverted or non-finite bounds are errors naming the parameter.
  NbvParams bad = paperParams();
  setNbvParam(bad, "ground.region_min_x_m=3");
  setNbvParam(bad, "ground.region_max_x_m=1");
  try {
    bad.validate();
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("ground.region_min_x_m"), std::string::npos) << e.what();
  }
  EXPECT_THROW(setNbvParam(bad, "ground.region_max_y_m=nan"), ParameterError);
  EXPECT_THROW(setNbvParam(bad, "ground.region_max_y_m=1e10"), ParameterError);
  NbvParams nan_box = paperParams();
  nan_box.region = Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(std::nan(""), 1));
  EXPECT_THROW(nan_box.validate(), ParameterError);
  // A region the robot's surroundings are all outside of: no reachable view, with the reason.
  NbvParams away = paperParams();
  away.region = Eigen::AlignedBox2d(Eigen::Vector2d(-3.0, 2.0), Eigen::Vector2d(-2.0, 3.0));
  const NbvResult none = planNextBestView(store, fr, poseAt(0.05, 0.05), away, 5);
  EXPECT_TRUE(none.views.empty());
  EXPECT_NE(none.reason.find("no reachable view"), std::string::npos) << none.reason;
}

TEST(Nbv, RobotSpeedsAreParameters) {
  NbvParams p = paperParams();
  EXPECT_DOUBLE_EQ(p.linear_speed_mps, 0.5);
  EXPECT_DOUBLE_EQ(p.angular_speed_radps, 1.0);
  setNbvParam(p, "robot.linear_speed_mps=1.2");
  setNbvParam(p, "robot.angular_speed_radps=0.7");
  EXPECT_DOUBLE_EQ(p.linear_speed_mps, 1.2);
  EXPECT_DOUBLE_EQ(p.angular_speed_radps, 0.7);
  for (const char* bad : {"robot.linear_speed_mps=0", "robot.linear_speed_mps=-1", "robot.angular_speed_radps=0",
                          "robot.angular_speed_radps=inf"}) {
    EXPECT_THROW(setNbvParam(p, bad), ParameterError) << bad;
  }
  p.linear_speed_mps = 0;
  EXPECT_THROW(p.validate(), ParameterError);
  std::set<std::string> names;
  for (const NbvParamInfo& info : nbvParamInfo()) names.insert(info.name);
  for (const char* n : {"robot.linear_speed_mps", "robot.angular_speed_radps", "ground.region_min_x_m",
                        "ground.region_min_y_m", "ground.region_max_x_m", "ground.region_max_y_m"}) {
    EXPECT_TRUE(names.count(n)) << n;
  }
}

// rayCastGain's own DDA loop (range test skipped well inside the range, blocks looked up at block
// borders) against the gain spelt out on traverseCastRay, on random scenes with many poses near
// block borders and on the real maps.
std::uint64_t gainOnCastRay(const VoxelStore& store, const SensorPose& pose, const RayGainParams& params) {
  const Eigen::Vector3f origin = pose.position_m.cast<float>();
  std::set<std::array<int, 3>> seen;
  VoxelAccessor acc(store);
  for (const Eigen::Vector3d& d : gainRayDirections(pose.yaw_rad, params)) {
    (void)traverseCastRay(origin, d.cast<float>(), store.resolution(), params.range_m, [&](const Index3& v) {
      const VoxelState s = acc.state(v);
      if (s == VoxelState::kOccupied) return false;
      if (s == VoxelState::kUnknown) seen.insert({v.x(), v.y(), v.z()});
      return true;
    });
  }
  return seen.size();
}

TEST(RayGainTraversal, EqualsTheGainOnTraverseCastRay) {
  std::uint64_t x = 99;
  auto next = [&] {
    x = x * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(x >> 11) * 0x1.0p-53;
  };
  for (double res : {0.05, 0.1}) {
    VoxelStore store(res);
    store.fillBox(Index3(-40, -40, -5), Index3(40, 40, 25), VoxelState::kFree);
    for (int i = 0; i < 300; ++i) {
      const Index3 a(static_cast<int>(next() * 100) - 50, static_cast<int>(next() * 100) - 50,
                     static_cast<int>(next() * 40) - 10);
      store.fillBox(a, a + Index3(static_cast<int>(next() * 4), static_cast<int>(next() * 4), static_cast<int>(next() * 4)),
                    next() < 0.5 ? VoxelState::kOccupied : VoxelState::kUnknown);
    }
    std::vector<SensorPose> poses;
    for (int i = 0; i < 60; ++i) {
      Eigen::Vector3d p(next() * 6 - 3, next() * 6 - 3, next() * 1.5);
      if (i % 3 == 0) p.x() = std::round(p.x() / (8 * res)) * 8 * res;  // on a block border
      poses.push_back(SensorPose{p, next() * 7 - 3.5});
    }
    for (double range : {0.3, 1.0, 3.5}) {
      RayGainParams params;
      params.range_m = range;
      params.ray_spacing_rad = 0.05;
      const std::vector<std::uint64_t> gains = rayCastGains(store, poses, params);
      for (std::size_t i = 0; i < poses.size(); ++i) {
        EXPECT_EQ(gains[i], gainOnCastRay(store, poses[i], params)) << res << " " << range << " pose " << i;
      }
    }
  }
  // Ties: a 3 x 3 grid of rays 45 degrees apart (fields of view of 90 degrees) from voxel centres
  // holds rays along the diagonals of the x-y, x-z and y-z planes (yaws 0 and pi/2), whose
  // components are equal in float. Where the centre's two coordinates round alike (equal indices and
  // direction signs, or mirrored ones), such a ray crosses both axes' borders at the same t at every
  // step, and the tie rule decides every other cell; 24 random centres include such cases for each
  // pair of axes (changing any of the three comparisons fails this). Unknown speckle makes the two
  // cells beside a tie see differently.
  {
    const double res = 0.1;
    VoxelStore store(res);
    store.fillBox(Index3(-45, -45, -45), Index3(45, 45, 45), VoxelState::kFree);
    for (int x = -45; x <= 45; ++x)
      for (int y = -45; y <= 45; ++y)
        for (int z = -45; z <= 45; ++z) {
          const double u = next();
          if (u < 0.3) store.setState(Index3(x, y, z), VoxelState::kUnknown);
          else if (u < 0.31) store.setState(Index3(x, y, z), VoxelState::kOccupied);
        }
    RayGainParams params;
    params.fov_h_rad = std::numbers::pi / 2;
    params.fov_v_rad = std::numbers::pi / 2;
    params.ray_spacing_rad = std::numbers::pi / 4;
    std::vector<SensorPose> poses;
    for (int k = 0; k < 24; ++k) {
      const Eigen::Vector3d p((static_cast<int>(next() * 10) - 5 + 0.5) * res,
                              (static_cast<int>(next() * 10) - 5 + 0.5) * res,
                              (static_cast<int>(next() * 10) - 5 + 0.5) * res);
      poses.push_back(SensorPose{p, (k % 4) * std::numbers::pi / 2});
    }
    const std::vector<std::uint64_t> gains = rayCastGains(store, poses, params);
    for (std::size_t i = 0; i < poses.size(); ++i) {
      EXPECT_EQ(gains[i], gainOnCastRay(store, poses[i], params)) << "tie pose " << i;
    }
  }
  for (const char* name : {"geb079.bt", "fr_078_tidyup.bt"}) {
    SURFRONT_DATA_OR_SKIP(path, std::string("maps/") + name);
    const LoadedMap map = loadMap(path);
    Index3 lo, hi;
    ASSERT_TRUE(map.store.knownBounds(&lo, &hi));
    std::vector<SensorPose> poses;
    for (int i = 0; poses.size() < 12 && i < 100000; ++i) {
      const Index3 v(lo.x() + static_cast<int>(next() * (hi.x() - lo.x())),
                     lo.y() + static_cast<int>(next() * (hi.y() - lo.y())),
                     lo.z() + static_cast<int>(next() * (hi.z() - lo.z())));
      if (map.store.state(v) == VoxelState::kFree) poses.push_back(SensorPose{map.store.centre(v), next() * 6.28});
    }
    const std::vector<std::uint64_t> gains = rayCastGains(map.store, poses, RayGainParams{});
    for (std::size_t i = 0; i < poses.size(); ++i) {
      EXPECT_EQ(gains[i], gainOnCastRay(map.store, poses[i], RayGainParams{})) << name << " pose " << i;
    }
  }
}

// geb079: a free pose in its corridor (found by looking at the ground map: C_free, reachable).
TEST(NbvCli, RealMapWritesViewsAndPng) {
  SURFRONT_DATA_OR_SKIP(map, "maps/geb079.bt");
  test::TempDir d;
  const auto r = test::run(test::cliPath() + " nbv " + map + " --pose 0,0,0.5,0 --seed 3 --out " + d.file("v.json") +
                           " --png " + d.file("v.png"));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(readFile(d.file("v.json")));
  ASSERT_FALSE(j["views"].empty()) << j["reason"];
  for (const auto& v : j["views"]) {
    EXPECT_EQ(v["position"].size(), 3U);
    for (const char* k : {"yaw", "I", "C", "U", "visible"}) EXPECT_TRUE(v.contains(k)) << k;
  }
  EXPECT_FALSE(j["views"][0]["path"].empty());
  EXPECT_EQ(j["views"][0]["path"][0].size(), 2U);
  EXPECT_FALSE(j["representatives"].empty());
  EXPECT_TRUE(j["representatives"][0].contains("id") && j["representatives"][0].contains("p"));
  const std::string png = readFile(d.file("v.png"));
  ASSERT_GT(png.size(), 8U);
  EXPECT_EQ(png.substr(1, 3), "PNG");

  const auto ff = test::run(test::cliPath() + " nbv " + map + " --pose 0,0,0.5,0 --method ff --set sampling.n_q=10");
  EXPECT_EQ(ff.status, 0) << ff.err;
}

TEST(NbvCli, BadPoseExitsTwoWithOneLine) {
  SURFRONT_DATA_OR_SKIP(map, "maps/geb079.bt");
  for (const char* pose : {"1,2", "nan,0,0.5,0", "1000,0,0.5,0", "a,b,c,d"}) {
    const auto r = test::run(test::cliPath() + " nbv " + map + " --pose " + pose);
    EXPECT_EQ(r.status, 2) << pose << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  const auto bad_set = test::run(test::cliPath() + " nbv " + map + " --pose 0,0,0.5,0 --set utility.gamma=2");
  EXPECT_EQ(bad_set.status, 2);
}


// ---- the probe gain's planner rules: planner.min_gain, Alg. 1 in batches, the tour, approaches ----

using test::edgeFloor;
using test::floorRep;

// The probe planner of tests/probe_scenes.h.
NbvParams probeParams(NbvMode mode = NbvMode::kGreedy) { return test::probePlannerParams(mode); }

// planner.min_gain: views predicted to reveal fewer probe cells are not valid. At the best view's gain
// the best view stays (the bound is inclusive); above it no view is left, and the plan says so,
// naming the parameter, with every target in `viewless` and an approach for it. Guards: min_gain not
// applied to the probe gain, applied with > instead of <, and viewless not filled when all views fail.
TEST(NbvPlanner, MinGainAboveEveryViewLeavesNoValidView) {
  const VoxelStore store = edgeFloor();
  FrontierResult f;
  f.representatives = {floorRep(4, Index3(19, -3, 0), Eigen::Vector3d(1, 0, 0)),
                       floorRep(9, Index3(19, 3, 0), Eigen::Vector3d(1, 0, 0))};
  NbvParams params = probeParams();
  params.min_gain = 0.0;
  const RobotPose pose = poseAt(0.05, 0.05);
  const NbvResult all = planNextBestView(store, f, pose, params, 7);
  ASSERT_FALSE(all.views.empty()) << all.reason;
  double best = 0;
  for (const NbvView& v : all.views) best = std::max(best, v.info_raw);
  ASSERT_GT(best, 1.0);
  EXPECT_TRUE(all.approaches.empty());

  params.min_gain = best;
  const NbvResult at = planNextBestView(store, f, pose, params, 7);
  ASSERT_FALSE(at.views.empty()) << at.reason;
  for (const NbvView& v : at.views) EXPECT_GE(v.info_raw, best);

  params.min_gain = best + 0.5;
  const NbvResult none = planNextBestView(store, f, pose, params, 7);
  EXPECT_TRUE(none.views.empty());
  EXPECT_TRUE(none.path.empty());
  EXPECT_NE(none.reason.find("planner.min_gain"), std::string::npos) << none.reason;
  EXPECT_EQ(none.viewless, (std::vector<std::uint32_t>{4, 9}));
  EXPECT_GE(none.low_gain_views, all.views.size());
  std::set<std::uint32_t> approached;
  for (const NbvResult::Approach& a : none.approaches) approached.insert(a.target_id);
  EXPECT_EQ(approached, (std::set<std::uint32_t>{4, 9}));
}

// Alg. 1 runs in batches until a valid view: with n_q = 1 the first batch holds only the near target,
// whose one view faces away from the far target's probes and has none of its own to see (its s points
// into the known floor), so it is below min_gain; greedy mode then samples the far target, whose view
// is valid. With min_gain 0 the near target's view is the plan, so the near target did get a view.
// Guards: Alg. 1 run once (greedy would end with no valid view), a batch re-sampling the targets of
// the last one, and the near target missing from viewless.
TEST(NbvPlanner, LaterBatchFindsAFarViewWhenTheNearTargetHasNoValidView) {
  const VoxelStore store = edgeFloor();
  FrontierResult f;
  f.representatives = {floorRep(1, Index3(19, 0, 0), Eigen::Vector3d(1, 0, 0)),     // far: probes beyond the edge
                       floorRep(2, Index3(-5, 0, 0), Eigen::Vector3d(-1, 0, 0))};   // near: none
  NbvParams params = probeParams(NbvMode::kGreedy);
  params.sampler.n_q = 1;
  params.sampler.theta_b_rad = 0.5;
  const RobotPose pose = poseAt(0.05, 0.05);
  for (std::uint64_t seed : {1, 2, 3}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const NbvResult r = planNextBestView(store, f, pose, params, seed);
    ASSERT_EQ(r.views.size(), 1U) << r.reason;
    EXPECT_EQ(r.views[0].target_id, 1U);
    EXPECT_GE(r.views[0].info_raw, params.min_gain);
    EXPECT_EQ(r.viewless, std::vector<std::uint32_t>{2});
    EXPECT_GE(r.low_gain_views, 1U);
    EXPECT_FALSE(r.path.empty());
    NbvParams any = params;
    any.min_gain = 0.0;
    const NbvResult first = planNextBestView(store, f, pose, any, seed);
    ASSERT_EQ(first.views.size(), 1U) << first.reason;
    EXPECT_EQ(first.views[0].target_id, 2U);
    EXPECT_EQ(first.views[0].info_raw, 0.0);
  }
}

// Tour mode: two clusters of targets (three 0.3 m apart on each of two floor edges 4 m apart) give a
// tour of two stops, each the best view (the largest gain) of its cluster, and the plan's first view
// is the tour's first stop. Guards: clusters merged or split (a stop per target), a stop that is not
// its cluster's best view, and the first view left at the best utility instead of the tour's start.
TEST(NbvPlanner, TourHasOneStopPerClusterAndStartsAtTheFirstView) {
  const VoxelStore store = edgeFloor(-20, 19);  // edges at x = -2.0 and x = 2.0
  FrontierResult f;
  for (int k = 0; k < 3; ++k) {
    f.representatives.push_back(floorRep(10 + k, Index3(19, 3 * k - 3, 0), Eigen::Vector3d(1, 0, 0)));
    f.representatives.push_back(floorRep(20 + k, Index3(-20, 3 * k - 3, 0), Eigen::Vector3d(-1, 0, 0)));
  }
  auto cluster = [](std::uint32_t id) { return id < 20 ? 0 : 1; };
  const NbvParams params = probeParams(NbvMode::kTour);
  for (std::uint64_t seed : {1, 4}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const RobotPose pose = poseAt(0.55, 0.05, seed == 1 ? 0.0 : std::numbers::pi);
    const NbvResult r = planNextBestView(store, f, pose, params, seed);
    ASSERT_FALSE(r.views.empty()) << r.reason;
    ASSERT_EQ(r.tour.size(), 2U);
    EXPECT_GT(r.tour_cost_m, 0.0);
    EXPECT_EQ(r.views[0].pose.position_m, r.tour[0].position_m);
    EXPECT_EQ(r.views[0].pose.yaw_rad, r.tour[0].yaw_rad);
    std::set<int> stop_clusters;
    for (const SensorPose& stop : r.tour) {
      const auto it = std::find_if(r.views.begin(), r.views.end(), [&](const NbvView& v) {
        return v.pose.position_m == stop.position_m && v.pose.yaw_rad == stop.yaw_rad;
      });
      ASSERT_NE(it, r.views.end()) << "a stop that is none of the views";
      stop_clusters.insert(cluster(it->target_id));
      for (const NbvView& v : r.views) {
        if (cluster(v.target_id) == cluster(it->target_id)) {
          EXPECT_LE(v.info_raw, it->info_raw);
        }
      }
    }
    EXPECT_EQ(stop_clusters, (std::set<int>{0, 1}));
    // Greedy on the same scene: no tour.
    const NbvResult g = planNextBestView(store, f, pose, probeParams(NbvMode::kGreedy), seed);
    EXPECT_TRUE(g.tour.empty());
  }
}

// When no view is valid, each target without one gets an approach: the reachable C_free cell nearest
// to it in x, y (checked against every cell of the ground map), a pose there at the sensor's height
// facing it, its path cost and a path from the robot ending there, cheapest first. A plan with a view
// has none. Guards: an unreachable or non-C_free cell chosen (the pen's outside is nearer), the
// nearest cell by path cost instead of distance, the yaw facing away, and the order.
TEST(NbvPlanner, ApproachesPointAtTheReachableCellsNearestTheTargets) {
  // The robot is shut in its pen; the targets lie outside it, east and south-west.
  const VoxelStore store = penScene();
  FrontierResult f;
  f.representatives.push_back(rep(5, Index3(30, 2, 0), Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(0, 0, 1)));
  f.representatives.push_back(rep(6, Index3(-25, -33, 0), Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(0, 0, 1)));
  NbvParams params = paperParams();
  params.sampler.robot_radius_m = 0.3;
  params.sampler.sensor_height_m = 0.5;
  const RobotPose pose = poseAt(-0.35, 0.25);
  const NbvResult r = planNextBestView(store, f, pose, params);
  ASSERT_TRUE(r.views.empty());
  EXPECT_EQ(r.viewless, (std::vector<std::uint32_t>{5, 6}));
  ASSERT_EQ(r.approaches.size(), 2U);
  const GroundMap& g = r.ground;
  const PathCostField paths(g, g.cellOf(pose.position_m.x(), pose.position_m.y()), params.sampler.robot_radius_m);
  const std::vector<ViewTarget> targets = representativeTargets(store, f.representatives);
  for (std::size_t i = 0; i < r.approaches.size(); ++i) {
    const NbvResult::Approach& a = r.approaches[i];
    SCOPED_TRACE("target " + std::to_string(a.target_id));
    const ViewTarget& t = targets[a.target_id == 5 ? 0 : 1];
    EXPECT_EQ(a.target_p, t.p);
    const Eigen::Vector2i c = g.cellOf(a.pose.position_m.x(), a.pose.position_m.y());
    ASSERT_TRUE(g.inside(c.x(), c.y()));
    EXPECT_TRUE(paths.reachable(c.x(), c.y()));
    EXPECT_TRUE(g.inCFree(c.x(), c.y(), params.sampler.robot_radius_m));
    EXPECT_EQ(a.pose.position_m.head<2>(), g.cellCentre(c.x(), c.y()));
    EXPECT_NEAR(a.pose.position_m.z(), g.floorZ() + params.sampler.sensor_height_m, 1e-12);
    EXPECT_NEAR(a.distance_m, (a.pose.position_m.head<2>() - t.p.head<2>()).norm(), 1e-9);
    EXPECT_DOUBLE_EQ(a.cost_m, paths.cost(c.x(), c.y()));
    const Eigen::Vector2d to = t.p.head<2>() - a.pose.position_m.head<2>();
    EXPECT_NEAR(std::remainder(a.pose.yaw_rad - std::atan2(to.y(), to.x()), 2 * std::numbers::pi), 0.0, 1e-9);
    ASSERT_FALSE(a.path.empty());
    EXPECT_EQ(g.cellOf(a.path.back().x(), a.path.back().y()), c);
    // No reachable C_free cell lies nearer the target.
    for (int cy = 0; cy < g.height(); ++cy)
      for (int cx = 0; cx < g.width(); ++cx)
        if (paths.reachable(cx, cy) && g.inCFree(cx, cy, params.sampler.robot_radius_m)) {
          EXPECT_GE((g.cellCentre(cx, cy) - t.p.head<2>()).norm(), a.distance_m - 1e-9) << cx << " " << cy;
        }
    // In the pen: not outside, where the nearest traversable cells lie.
    EXPECT_LT(a.pose.position_m.head<2>().cwiseAbs().maxCoeff(), 0.9);
    if (i > 0) {
      EXPECT_LE(r.approaches[i - 1].cost_m, a.cost_m);
    }
  }
  // The east target's cell is at the pen's east side, the south-west one's at its south-west corner.
  for (const NbvResult::Approach& a : r.approaches) {
    if (a.target_id == 5) {
      EXPECT_GT(a.pose.position_m.x(), 0.3);
    } else {
      EXPECT_LT(a.pose.position_m.x(), -0.3);
      EXPECT_LT(a.pose.position_m.y(), -0.3);
    }
  }
  // A plan with views has no approaches.
  CornerScene corner;
  NbvParams wide = paperParams();
  wide.sampler.n_w = 1000;
  wide.sampler.n_w_test = 1000;
  const NbvResult seen = planNextBestView(corner.store, corner.frontiers, poseAt(0.5, -1.0), wide, 3);
  ASSERT_FALSE(seen.views.empty()) << seen.reason;
  EXPECT_TRUE(seen.approaches.empty());
}

// planner.gain and planner.mode are choices: set by name, listed by name, a bad name an error listing
// the names. Guards: a choice parsed as a number, the names swapped (gain=paper setting kProbes), and
// an error message without the choices.
TEST(NbvParams, ChoiceParametersTakeAndPrintNames) {
  NbvParams p;
  setNbvParam(p, "planner.gain=paper");
  EXPECT_EQ(p.gain, NbvGain::kPaper);
  setNbvParam(p, "planner.gain=probes");
  EXPECT_EQ(p.gain, NbvGain::kProbes);
  setNbvParam(p, "planner.mode=greedy");
  EXPECT_EQ(p.mode, NbvMode::kGreedy);
  setNbvParam(p, "planner.mode=tour");
  EXPECT_EQ(p.mode, NbvMode::kTour);
  struct Bad {
    const char* assignment;
    const char* names;
  };
  for (const Bad& b : {Bad{"planner.gain=best", "paper|probes"}, Bad{"planner.gain=1", "paper|probes"},
                       Bad{"planner.gain=", "paper|probes"}, Bad{"planner.mode=random", "greedy|tour"},
                       Bad{"planner.mode=Greedy", "greedy|tour"}}) {
    try {
      setNbvParam(p, b.assignment);
      ADD_FAILURE() << "no error for " << b.assignment;
    } catch (const ParameterError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(std::string(b.assignment).substr(0, 12)), std::string::npos) << what;
      EXPECT_NE(what.find(b.names), std::string::npos) << what;
    }
  }
  EXPECT_EQ(p.mode, NbvMode::kTour);  // a failed assignment leaves the value
  // The table: unit "choice", the names, and the value as the index of the name.
  for (const NbvParamInfo& info : nbvParamInfo()) {
    if (info.name != "planner.gain" && info.name != "planner.mode") continue;
    EXPECT_EQ(info.unit, "choice");
    const std::vector<std::string> want = info.name == "planner.gain" ? std::vector<std::string>{"paper", "probes"}
                                                                      : std::vector<std::string>{"greedy", "tour"};
    EXPECT_EQ(info.choices, want);
    NbvParams q;
    setNbvParam(q, info.name + "=" + want[1]);
    EXPECT_EQ(info.get(q), 1.0);
    EXPECT_EQ(paramText(info.get(q), info.choices), want[1]);
    setNbvParam(q, info.name + "=" + want[0]);
    EXPECT_EQ(paramText(info.get(q), info.choices), want[0]);
  }
  // choiceParam on its own: an enum member named by three choices.
  struct Toy {
    enum class Shape { kDot, kLine, kBox } shape = Shape::kDot;
  };
  const std::vector<ParamSpec<Toy>> table{
      choiceParam<Toy>("toy.shape", {"dot", "line", "box"}, "dot: the simplest", &Toy::shape)};
  EXPECT_EQ(table[0].unit, "choice");
  EXPECT_TRUE(table[0].integer);
  EXPECT_EQ(table[0].min, 0.0);
  EXPECT_EQ(table[0].max, 2.0);
  Toy toy;
  applyParam(table, toy, "toy.shape=box", "toy --list");
  EXPECT_EQ(toy.shape, Toy::Shape::kBox);
  EXPECT_EQ(table[0].get(toy), 2.0);
  applyParam(table, toy, "toy.shape=line", "toy --list");
  EXPECT_EQ(toy.shape, Toy::Shape::kLine);
  EXPECT_THROW(applyParam(table, toy, "toy.shape=2", "toy --list"), ParameterError);
  EXPECT_EQ(parseParamValue("toy.shape", "choice", "line", table[0].choices), 1.0);
  try {
    (void)parseParamValue("toy.shape", "choice", "cube", table[0].choices);
    ADD_FAILURE() << "no error";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("toy.shape"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("dot|line|box"), std::string::npos) << e.what();
  }
  const std::vector<std::string> names{"a", "b"};
  EXPECT_EQ(paramText(0, names), "a");
  EXPECT_EQ(paramText(1, names), "b");
  EXPECT_EQ(paramText(2, names), "2");      // not a choice's index: the number
  EXPECT_EQ(paramText(0.5, names), "0.5");
  EXPECT_EQ(paramText(1, {}), "1");
}

// `surfront nbv --list-params` prints the choices and the value set by name; a bad name exits 2 with
// one line naming the choices. Guards: the value printed as its index, the range printed as numbers.
TEST(NbvCli, ListParamsPrintsChoiceNames) {
  auto line = [](const std::string& out, const std::string& name) {
    std::istringstream in(out);
    for (std::string l; std::getline(in, l);) {
      std::istringstream words(l);
      std::string first;
      words >> first;
      if (first == name) return l;
    }
    return std::string();
  };
  auto words = [](const std::string& l) {
    std::istringstream in(l);
    std::vector<std::string> w;
    for (std::string x; in >> x;) w.push_back(x);
    return w;
  };
  for (const auto& [gain, mode] : {std::pair<std::string, std::string>{"paper", "greedy"}, {"probes", "tour"}}) {
    const auto r = test::run(test::cliPath() + " nbv --set planner.gain=" + gain + " --set planner.mode=" + mode +
                             " --list-params");
    ASSERT_EQ(r.status, 0) << r.err;
    const std::vector<std::string> g = words(line(r.out, "planner.gain"));
    ASSERT_GE(g.size(), 4U) << r.out;
    EXPECT_EQ(g[1], gain);
    EXPECT_EQ(g[2], "choice");
    EXPECT_EQ(g[3], "paper|probes");
    const std::vector<std::string> m = words(line(r.out, "planner.mode"));
    ASSERT_GE(m.size(), 4U) << r.out;
    EXPECT_EQ(m[1], mode);
    EXPECT_EQ(m[3], "greedy|tour");
  }
  const auto bad = test::run(test::cliPath() + " nbv --set planner.gain=bogus --list-params");
  EXPECT_EQ(bad.status, 2);
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
  EXPECT_NE(bad.err.find("paper|probes"), std::string::npos) << bad.err;
  const auto ex = test::run(test::cliPath() + " explore --list-params");
  ASSERT_EQ(ex.status, 0) << ex.err;
  const std::vector<std::string> e = words(line(ex.out, "planner.gain"));
  ASSERT_GE(e.size(), 4U) << ex.out;
  EXPECT_EQ(e[3], "paper|probes");
}

}  // namespace
}  // namespace surfront
