#include "surfront/engine/planner.h"

#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tbb/task_arena.h>

#include "surfront/engine/error.h"
#include "surfront/engine/free_space_pipeline.h"
#include "surfront/engine/path_cost.h"
#include "surfront/engine/pipeline.h"
#include "surfront/io/atomic_file.h"
#include "test_utils.h"

namespace surfront {
namespace {

constexpr double kRes = 0.1;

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
  NbvParams params;
  params.n_w = 1000;
  params.n_w_test = 1000;  // one frontier: let Alg. 1 find the way round the corner
  std::vector<ViewSample> samples;
  const NbvResult r = planNextBestView(scene.store, scene.frontiers, poseAt(0.5, -1.0), params, 3, &samples);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  const Visibility vis(scene.store);
  const SensorModel sensor = params.sensor();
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
  EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.robot_radius_m));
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
  NbvParams params;
  params.n_w_test = 50;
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
  const NbvResult r = planNextBestView(store, FrontierResult{}, poseAt(0.05, 0.05), NbvParams{});
  EXPECT_TRUE(r.views.empty());
  EXPECT_NE(r.reason.find("no frontier"), std::string::npos) << r.reason;
  const NbvResult ff = planNextBestView(store, std::vector<FrontierPatch>{}, poseAt(0.05, 0.05), NbvParams{});
  EXPECT_TRUE(ff.views.empty());
  EXPECT_FALSE(ff.reason.empty());
}

TEST(Nbv, NoReachableViewGivesAnEmptyResultWithAReason) {
  // The robot is shut in a 1.6 m square pen; the frontier lies outside it, viewed from outside.
  VoxelStore store = openFloor(Index3(-40, -40, 0), Index3(40, 40, 0));
  store.fillBox(Index3(-10, -10, 1), Index3(10, 10, 10), VoxelState::kOccupied);
  store.fillBox(Index3(-9, -9, 1), Index3(9, 9, 10), VoxelState::kFree);
  store.refreshExposed();
  FrontierResult f;
  f.representatives.push_back(rep(0, Index3(30, 0, 0), Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(0, 0, 1)));
  const NbvResult r = planNextBestView(store, f, poseAt(0.05, 0.05), NbvParams{});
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
  NbvParams bad;
  bad.r_min_m = 3.0;
  bad.r_max_m = 2.0;
  EXPECT_THROW((void)planNextBestView(scene.store, scene.frontiers, poseAt(0.5, -1.0), bad), ParameterError);
}

TEST(Nbv, ParametersAreSettableAndChecked) {
  NbvParams p;
  setNbvParam(p, "sensor.range_m=5");
  EXPECT_DOUBLE_EQ(p.range_m, 5);
  setNbvParam(p, "ground.estimate_floor=false");
  EXPECT_FALSE(p.estimate_floor);
  setNbvParam(p, "sampling.n_q=7");
  EXPECT_EQ(p.n_q, 7);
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
  NbvParams params;
  std::vector<ViewSample> samples;
  const RobotPose pose = poseAt(0.05, 0.05);
  const NbvResult r = planNextBestView(store, fr, pose, params, 5, &samples);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  EXPECT_LE(r.views.size(), static_cast<std::size_t>(params.n_q));
  const std::vector<ViewTarget> targets = representativeTargets(store, fr.representatives);
  const Visibility vis(store);
  const SensorModel sensor = params.sensor();
  const Eigen::Vector2i start = r.ground.cellOf(pose.position_m.x(), pose.position_m.y());
  const PathCostField paths(r.ground, start, params.robot_radius_m);
  std::map<std::uint32_t, int> drawn, tested, accepted;
  for (const ViewSample& s : samples) {
    const ViewTarget& f = targets[s.target];
    ++drawn[s.target];
    const Eigen::Vector2d off = (s.w - f.p).head<2>();
    EXPECT_GE(off.norm(), params.r_min_m - 1e-9);
    EXPECT_LE(off.norm(), params.r_max_m + 1e-9);
    const Eigen::Vector2d dir = f.view_dir.head<2>().normalized();
    EXPECT_LE(std::acos(std::clamp(off.normalized().dot(dir), -1.0, 1.0)), params.theta_b_rad + 1e-9);
    EXPECT_NEAR(s.w.z(), r.ground.floorZ() + params.sensor_height_m, 1e-12);
    const Eigen::Vector2i c = r.ground.cellOf(s.w.x(), s.w.y());
    if (s.outcome == ViewSample::Outcome::kTooClose) {
      EXPECT_TRUE(!r.ground.inside(c.x(), c.y()) || r.ground.clearance(c.x(), c.y()) < params.robot_radius_m);
      continue;
    }
    ++tested[s.target];
    EXPECT_GE(r.ground.clearance(c.x(), c.y()), params.robot_radius_m);
    if (s.outcome == ViewSample::Outcome::kNotVisible) continue;
    EXPECT_TRUE(inRange(s.w, f.p, sensor));
    EXPECT_TRUE(inVerticalFov(s.w, f.p, sensor));
    EXPECT_TRUE(vis.visible(s.w.cast<float>(), f.voxel));
    if (s.outcome == ViewSample::Outcome::kNotFree) continue;
    ++accepted[s.target];
    EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.robot_radius_m));
    EXPECT_TRUE(paths.reachable(c.x(), c.y()));
    EXPECT_TRUE(inHorizontalFov(SensorPose{s.w, s.yaw_rad}, f.p, sensor));
  }
  for (const auto& [t, n] : drawn) EXPECT_LE(n, params.n_w);
  for (const auto& [t, n] : tested) EXPECT_LE(n, params.n_w_test);
  for (const auto& [t, n] : accepted) EXPECT_EQ(n, 1);
  std::size_t total = 0;
  for (const auto& [t, n] : accepted) total += n;
  EXPECT_EQ(total, r.views.size());
  // The best view's path runs through C_free from the robot to it.
  ASSERT_FALSE(r.path.empty());
  for (std::size_t i = 1; i < r.path.size(); ++i) {
    const Eigen::Vector2i c = r.ground.cellOf(r.path[i].x(), r.path[i].y());
    EXPECT_TRUE(r.ground.inCFree(c.x(), c.y(), params.robot_radius_m));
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
      r = surface ? planNextBestView(store, fr, poseAt(0.05, 0.05), NbvParams{}, seed)
                  : planNextBestView(store, ff.patches, poseAt(0.05, 0.05), NbvParams{}, seed);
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
  const NbvResult r = planNextBestView(store, ff.patches, poseAt(0.05, 0.05), NbvParams{}, 9);
  ASSERT_FALSE(r.views.empty()) << r.reason;
  RayGainParams rg;
  for (const NbvView& v : r.views) EXPECT_EQ(v.info_raw, static_cast<double>(rayCastGain(store, v.pose, rg)));
  EXPECT_DOUBLE_EQ(std::max_element(r.views.begin(), r.views.end(),
                                    [](const NbvView& a, const NbvView& b) { return a.info < b.info; })
                       ->info,
                   1.0);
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

}  // namespace
}  // namespace surfront
