// The clairvoyant oracle: its greedy views and tour in the tiny world (goal reached, reachable views,
// greedy gains, tour lengths, the sensor model against renderDepth, thread independence), worlds whose
// answer is known, the grid's paths, and bad parameters.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <surfront/core/error.h>
#include <surfront/map/voxel_store.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/oracle.h>
#include <surfront/sim/world.h>
#include "test_utils.h"

namespace surfront {
namespace {

constexpr double kPi = std::numbers::pi;

// Appends the box [x0, x1] x [y0, y1] x [z0, z1].
void addBox(TriangleMesh& mesh, double x0, double y0, double z0, double x1, double y1, double z1) {
  mesh.append(makeBoxMesh(Eigen::Vector3d(x1 - x0, y1 - y0, z1 - z0)),
              Eigen::Isometry3d(Eigen::Translation3d((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)));
}

// A world of the given boxes (no floor), its region and start.
World boxWorld(const std::string& name, TriangleMesh mesh, const Eigen::AlignedBox2d& region,
               const Eigen::Vector2d& start) {
  World w;
  w.name = name;
  w.mesh = std::move(mesh);
  w.region = region;
  w.start = start;
  return w;
}

// Ground truth cast more coarsely than the default (1 deg rays): enough for boxes of a metre.
GroundTruthParams coarseTruth() {
  GroundTruthParams p;
  p.ray_step_rad = kPi / 180.0;
  return p;
}

// Oracle parameters for the small hand-made worlds: fewer poses and rays, still finer than a voxel.
OracleParams coarseOracle() {
  OracleParams p;
  p.position_spacing_m = 0.5;
  p.yaws = 8;
  p.pixel_stride = 4;
  return p;
}

double pathLength(const std::vector<Eigen::Vector2d>& path) {
  double l = 0;
  for (std::size_t i = 1; i < path.size(); ++i) l += (path[i] - path[i - 1]).norm();
  return l;
}

// Checks a path of oraclePath: from and to at its ends, every point reachable, steps of one cell
// (diagonal at most) between cell centres and at most 1.6 cells onto and off the grid.
void expectValidPath(const GroundTruth& truth, const std::vector<Eigen::Vector2d>& path, const Eigen::Vector2d& from,
                     const Eigen::Vector2d& to) {
  ASSERT_FALSE(path.empty());
  EXPECT_EQ(path.front(), from);
  EXPECT_EQ(path.back(), to);
  const double res = truth.params().resolution_m;
  for (std::size_t i = 0; i < path.size(); ++i) {
    EXPECT_TRUE(truth.reachable(path[i])) << "point " << i << " " << path[i].transpose();
    if (i == 0) continue;
    const double step = (path[i] - path[i - 1]).norm();
    const bool join = i == 1 || i + 1 == path.size();
    EXPECT_LE(step, (join ? 1.6 : std::sqrt(2.0)) * res + 1e-9) << "step " << i;
    EXPECT_GT(step, 0.0);
  }
}

// The tiny world, its tracer and default ground truth, built once for this file's tests.
struct Tiny {
  World world = makeTinyWorld();
  WorldTracer tracer{world.mesh};
  GroundTruth truth{world, tracer, GroundTruthParams{}};
};

const Tiny& tiny() {
  static const Tiny t;
  return t;
}

OraclePlan tinyPlan(const OracleParams& params = {}, bool threaded = true) {
  const Tiny& t = tiny();
  return planOracle(t.world, t.tracer, t.truth, DepthSensorSpec{}, t.truth.params().sensor_height_m, params,
                    threaded);
}

// The plan with the default parameters on two threads, computed once.
const OraclePlan& defaultTinyPlan() {
  static const OraclePlan plan = [] {
    const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    return tinyPlan();
  }();
  return plan;
}

void expectSamePlan(const OraclePlan& a, const OraclePlan& b) {
  EXPECT_EQ(a.candidates, b.candidates);
  EXPECT_EQ(a.predicted_coverage, b.predicted_coverage);
  EXPECT_EQ(a.tour_length_m, b.tour_length_m);
  EXPECT_EQ(a.greedy_order, b.greedy_order);
  ASSERT_EQ(a.views.size(), b.views.size());
  for (std::size_t k = 0; k < a.views.size(); ++k) {
    EXPECT_EQ(a.views[k].xy, b.views[k].xy) << "view " << k;
    EXPECT_EQ(a.views[k].yaw_rad, b.views[k].yaw_rad) << "view " << k;
    EXPECT_EQ(a.views[k].new_voxels, b.views[k].new_voxels) << "view " << k;
  }
}

TEST(Oracle, TinyWorldReachesTheGoalFromReachableViews) {
  const Tiny& t = tiny();
  const OraclePlan& plan = defaultTinyPlan();
  const OracleParams params;
  EXPECT_GE(plan.predicted_coverage, params.coverage_goal);
  EXPECT_LE(plan.predicted_coverage, 1.0);
  ASSERT_FALSE(plan.views.empty());
  EXPECT_GT(plan.candidates, plan.views.size());
  EXPECT_EQ(plan.candidates % static_cast<std::size_t>(params.yaws), 0u);
  std::size_t added = 0;
  for (const OracleView& v : plan.views) {
    EXPECT_TRUE(t.truth.reachable(v.xy)) << v.xy.transpose();
    // On the candidate grid: multiples of the spacing and of 2 pi / yaws.
    EXPECT_NEAR(v.xy.x() / 0.25, std::round(v.xy.x() / 0.25), 1e-9);
    EXPECT_NEAR(v.xy.y() / 0.25, std::round(v.xy.y() / 0.25), 1e-9);
    EXPECT_NEAR(v.yaw_rad / (kPi / 6), std::round(v.yaw_rad / (kPi / 6)), 1e-9);
    EXPECT_GE(v.yaw_rad, 0.0);
    EXPECT_LT(v.yaw_rad, 2 * kPi);
    EXPECT_GT(v.new_voxels, 0u);
    added += v.new_voxels;
  }
  EXPECT_EQ(added, static_cast<std::size_t>(std::llround(plan.predicted_coverage * t.truth.observable().size())));
}

TEST(Oracle, GreedyGainsNeverIncrease) {
  const OraclePlan& plan = defaultTinyPlan();
  ASSERT_EQ(plan.greedy_order.size(), plan.views.size());
  std::vector<std::size_t> sorted = plan.greedy_order;
  std::sort(sorted.begin(), sorted.end());
  for (std::size_t k = 0; k < sorted.size(); ++k) ASSERT_EQ(sorted[k], k) << "greedy_order is not a permutation";
  for (std::size_t k = 1; k < plan.greedy_order.size(); ++k) {
    EXPECT_GE(plan.views[plan.greedy_order[k - 1]].new_voxels, plan.views[plan.greedy_order[k]].new_voxels)
        << "greedy step " << k;
  }
}

TEST(Oracle, LowerGoalChoosesAPrefixOfTheSameGreedySequence) {
  OracleParams p = coarseOracle();
  const OraclePlan full = tinyPlan(p);
  p.coverage_goal = 0.6;
  const OraclePlan part = tinyPlan(p);
  EXPECT_GE(part.predicted_coverage, 0.6);
  EXPECT_LT(part.predicted_coverage, full.predicted_coverage);
  ASSERT_LT(part.views.size(), full.views.size());
  for (std::size_t k = 0; k < part.views.size(); ++k) {
    const OracleView& a = part.views[part.greedy_order[k]];
    const OracleView& b = full.views[full.greedy_order[k]];
    EXPECT_EQ(a.xy, b.xy) << "greedy step " << k;
    EXPECT_EQ(a.yaw_rad, b.yaw_rad);
    EXPECT_EQ(a.new_voxels, b.new_voxels);
  }
}

TEST(Oracle, TourLengthIsTheSumOfItsPaths) {
  const Tiny& t = tiny();
  const OraclePlan& plan = defaultTinyPlan();
  double sum = 0;
  Eigen::Vector2d at = t.world.start;
  for (const OracleView& v : plan.views) {
    const std::vector<Eigen::Vector2d> path = oraclePath(t.truth, at, v.xy);
    if (v.xy == at) {
      EXPECT_EQ(path.size(), 1u);
    } else {
      expectValidPath(t.truth, path, at, v.xy);
    }
    sum += pathLength(path);
    at = v.xy;
  }
  EXPECT_NEAR(plan.tour_length_m, sum, 1e-6);
  EXPECT_GT(plan.tour_length_m, 0.0);
}

// The oracle's own ray loop sees what renderDepth's pixels see: the chosen views rendered with
// renderDepth, every second pixel row and column from the first, see the same observable voxels.
TEST(Oracle, SensorModelMatchesRenderDepth) {
  const Tiny& t = tiny();
  const OraclePlan& plan = defaultTinyPlan();
  const std::vector<Index3>& obs = t.truth.observable();
  const DepthSensorSpec spec;
  std::vector<std::uint8_t> seen(obs.size(), 0);
  for (const OracleView& v : plan.views) {
    const Eigen::Vector3d origin(v.xy.x(), v.xy.y(), t.world.floor_z + t.truth.params().sensor_height_m);
    const DepthScan scan = renderDepth(t.tracer, spec, origin, v.yaw_rad);
    for (int row = 0; row < scan.height; row += 2) {
      for (int col = 0; col < scan.width; col += 2) {
        const std::size_t i = static_cast<std::size_t>(row) * scan.width + col;
        if (!std::isfinite(scan.range[i])) continue;
        const Eigen::Vector3d d = scan.directions[i].cast<double>();
        const Eigen::Vector3d p = origin + d * (static_cast<double>(scan.range[i]) + 1e-4);
        const Index3 k(static_cast<int>(std::floor(p.x() / 0.1)), static_cast<int>(std::floor(p.y() / 0.1)),
                       static_cast<int>(std::floor(p.z() / 0.1)));
        const auto it = std::lower_bound(obs.begin(), obs.end(), k, lexLess);
        if (it != obs.end() && *it == k) seen[it - obs.begin()] = 1;
      }
    }
  }
  std::size_t covered = 0;
  for (std::uint8_t s : seen) covered += s;
  const double predicted = plan.predicted_coverage * static_cast<double>(obs.size());
  // Float ranges and directions may move a hit lying within a micrometre of a voxel face.
  EXPECT_NEAR(static_cast<double>(covered), predicted, 2.0 + 1e-3 * static_cast<double>(obs.size()));
}

TEST(Oracle, SamePlanForAnyThreadCount) {
  {
    const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    expectSamePlan(tinyPlan(), defaultTinyPlan());
  }
  // Unthreaded and threaded, on fewer poses.
  expectSamePlan(tinyPlan(coarseOracle(), false), tinyPlan(coarseOracle(), true));
}

// The hand-made worlds keep their edges off the voxel faces: a hit on a face that ends on a voxel face
// is nudged across it into the empty voxel beyond when it lies within the nudge of the edge, so the
// ground truth holds a few such voxels that only a lucky ray sees.
//
// Two plates of about 1 x 1 m, 6 m apart, just beyond the region's far edge and facing it: only their
// front faces are observable (all in one row of voxels), and a view from a few metres in front sees a
// whole plate. Two views, the nearer plate first.
TEST(Oracle, TwoPlatesFarApartNeedTwoViews) {
  TriangleMesh mesh;
  addBox(mesh, 1.02, 3.31, 0.02, 1.98, 3.39, 0.98);
  addBox(mesh, 7.02, 3.31, 0.02, 7.98, 3.39, 0.98);
  const Eigen::Vector2d start(3.5, 1.0);
  const World world = boxWorld("plates", std::move(mesh), Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(9, 3)),
                               start);
  const WorldTracer tracer(world.mesh);
  const GroundTruth truth(world, tracer, coarseTruth());
  ASSERT_GT(truth.observable().size(), 150u);
  const OraclePlan plan = planOracle(world, tracer, truth, DepthSensorSpec{}, 0.5, coarseOracle());
  ASSERT_EQ(plan.views.size(), 2u);
  EXPECT_GE(plan.predicted_coverage, 0.95);
  // The nearer plate (x 1-2) first, then the other (x 7-8); each view looks towards +y.
  EXPECT_LT(plan.views[0].xy.x(), 4.5);
  EXPECT_GT(plan.views[1].xy.x(), 4.5);
  for (const OracleView& v : plan.views) {
    EXPECT_LE(std::abs(v.yaw_rad - kPi / 2), kPi / 4 + 1e-9) << v.xy.transpose() << " yaw " << v.yaw_rad;
  }
  // Each view saw about half the observable voxels.
  for (const OracleView& v : plan.views) {
    EXPECT_NEAR(static_cast<double>(v.new_voxels), truth.observable().size() / 2.0, 0.1 * truth.observable().size());
  }
  // Open floor: the tour is the straight legs, longer only by the grid's 8 directions (at most 8.3%)
  // and the joins to it.
  const double straight = (plan.views[0].xy - start).norm() + (plan.views[1].xy - plan.views[0].xy).norm();
  EXPECT_GE(plan.tour_length_m, straight - 1e-9);
  EXPECT_LE(plan.tour_length_m, 1.083 * straight + 0.65);
}

// A room of about 4 x 4 m with walls just under 1 m, no floor or ceiling: a few views see it all, never
// a single one (a 58 deg image cannot hold all four walls), nor more than the 12 that one spot at the
// centre needs.
TEST(Oracle, EmptyRoomNeedsFewViews) {
  TriangleMesh mesh;
  addBox(mesh, 0.03, 0.03, 0.02, 3.97, 0.13, 0.97);
  addBox(mesh, 0.03, 3.87, 0.02, 3.97, 3.97, 0.97);
  addBox(mesh, 0.03, 0.13, 0.02, 0.13, 3.87, 0.97);
  addBox(mesh, 3.87, 0.13, 0.02, 3.97, 3.87, 0.97);
  const World world = boxWorld("room", std::move(mesh), Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(4, 4)),
                               Eigen::Vector2d(2, 2));
  const WorldTracer tracer(world.mesh);
  const GroundTruth truth(world, tracer, coarseTruth());
  const OraclePlan plan = planOracle(world, tracer, truth, DepthSensorSpec{}, 0.5, coarseOracle());
  EXPECT_GE(plan.predicted_coverage, 0.95);
  EXPECT_GE(plan.views.size(), 2u);
  EXPECT_LE(plan.views.size(), 12u);
  for (const OracleView& v : plan.views) EXPECT_TRUE(truth.reachable(v.xy));
}

// A 6 x 4 m region split by a wall from y = 0 to 2.6 at x = 3 (0.2 m thick): from one side to the other
// the path goes round the wall's end, keeping the 0.4 m planning clearance.
class OraclePathTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    TriangleMesh mesh;
    addBox(mesh, 2.9, 0.0, 0.0, 3.1, 2.6, 1.0);
    world_ = new World(boxWorld("wall", std::move(mesh),
                                Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(6, 4)), Eigen::Vector2d(1, 1)));
    tracer_ = new WorldTracer(world_->mesh);
    GroundTruthParams p = coarseTruth();
    p.ray_step_rad = 5 * kPi / 180.0;  // the observable set plays no part here
    truth_ = new GroundTruth(*world_, *tracer_, p);
  }
  static void TearDownTestSuite() {
    delete truth_;
    delete tracer_;
    delete world_;
  }
  static World* world_;
  static WorldTracer* tracer_;
  static GroundTruth* truth_;
};
World* OraclePathTest::world_ = nullptr;
WorldTracer* OraclePathTest::tracer_ = nullptr;
GroundTruth* OraclePathTest::truth_ = nullptr;

TEST_F(OraclePathTest, GoesRoundTheWall) {
  const Eigen::Vector2d from(1, 1), to(5, 1);
  const std::vector<Eigen::Vector2d> path = oraclePath(*truth_, from, to);
  expectValidPath(*truth_, path, from, to);
  double top = 0;
  for (const auto& p : path) top = std::max(top, p.y());
  EXPECT_GE(top, 2.6 + 0.4 - 0.05);  // past the wall's end with the clearance (within half a cell)
  // At least the straight legs to the point (3, 3) the path must pass at or above; at most the grid's
  // 8.3% longer than the way round the clearance disc about the wall's end.
  const double lower = 2 * std::sqrt(2.0 * 2.0 + 2.0 * 2.0);
  const double length = pathLength(path);
  EXPECT_GE(length, lower);
  EXPECT_LE(length, 1.083 * 5.9 + 0.35);
  // The same length back (the grid is undirected).
  EXPECT_NEAR(pathLength(oraclePath(*truth_, to, from)), length, 1e-9);
}

TEST_F(OraclePathTest, OpenSpaceIsNearlyStraight) {
  const Eigen::Vector2d from(0.6, 0.7), to(2.2, 3.45);
  const std::vector<Eigen::Vector2d> path = oraclePath(*truth_, from, to);
  expectValidPath(*truth_, path, from, to);
  const double d = (to - from).norm();
  EXPECT_GE(pathLength(path), d);
  EXPECT_LE(pathLength(path), 1.083 * d + 0.35);
}

TEST_F(OraclePathTest, UnreachableEndsGiveNoPath) {
  const Eigen::Vector2d from(1, 1);
  EXPECT_TRUE(oraclePath(*truth_, from, Eigen::Vector2d(3.0, 1.0)).empty());   // inside the wall
  EXPECT_TRUE(oraclePath(*truth_, from, Eigen::Vector2d(2.7, 1.0)).empty());   // too near it
  EXPECT_TRUE(oraclePath(*truth_, from, Eigen::Vector2d(7.0, 1.0)).empty());   // outside the region
  EXPECT_TRUE(oraclePath(*truth_, Eigen::Vector2d(3.0, 1.0), from).empty());
  EXPECT_TRUE(oraclePath(*truth_, from, Eigen::Vector2d(NAN, 1.0)).empty());
  EXPECT_TRUE(oraclePath(GroundTruth(), from, Eigen::Vector2d(1.5, 1.0)).empty());
  const std::vector<Eigen::Vector2d> same = oraclePath(*truth_, from, from);
  ASSERT_EQ(same.size(), 1u);
  EXPECT_EQ(same[0], from);
}

// Runs `f`, expecting a ParameterError whose message names `field`.
template <class F>
void expectParameterError(const F& f, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "no ParameterError for " << field;
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(Oracle, BadParametersAreErrors) {
  auto with = [](auto edit) {
    OracleParams p;
    edit(p);
    return p;
  };
  const std::vector<std::pair<OracleParams, std::string>> bad = {
      {with([](OracleParams& p) { p.coverage_goal = 0.0; }), "coverage_goal"},
      {with([](OracleParams& p) { p.coverage_goal = 1.01; }), "coverage_goal"},
      {with([](OracleParams& p) { p.coverage_goal = NAN; }), "coverage_goal"},
      {with([](OracleParams& p) { p.position_spacing_m = 0.0; }), "position_spacing_m"},
      {with([](OracleParams& p) { p.position_spacing_m = -0.25; }), "position_spacing_m"},
      {with([](OracleParams& p) { p.position_spacing_m = INFINITY; }), "position_spacing_m"},
      {with([](OracleParams& p) { p.yaws = 0; }), "yaws"},
      {with([](OracleParams& p) { p.pixel_stride = 0; }), "pixel_stride"},
  };
  for (const auto& entry : bad) {
    const OracleParams& p = entry.first;
    expectParameterError([&] { p.validate(); }, entry.second);
    expectParameterError([&] { (void)tinyPlan(p); }, entry.second);
  }
  OracleParams{}.validate();

  const Tiny& t = tiny();
  DepthSensorSpec spec;
  spec.width = 0;
  EXPECT_THROW((void)planOracle(t.world, t.tracer, t.truth, spec, 0.5, OracleParams{}), ParameterError);
  for (double h : {0.0, -0.5, double(NAN), double(INFINITY)}) {
    expectParameterError([&] { (void)planOracle(t.world, t.tracer, t.truth, DepthSensorSpec{}, h, OracleParams{}); },
                         "sensor_height_m");
  }
  // A spacing that would give millions of candidate poses.
  for (double spacing : {1e-3, 1e-300}) {
    OracleParams dense;
    dense.position_spacing_m = spacing;
    EXPECT_THROW((void)tinyPlan(dense), LimitError) << spacing;
  }
}

TEST(Oracle, EmptyObservableSetGivesAnEmptyPlan) {
  const Tiny& t = tiny();
  const OraclePlan plan = planOracle(t.world, t.tracer, GroundTruth(), DepthSensorSpec{}, 0.5, OracleParams{});
  EXPECT_TRUE(plan.views.empty());
  EXPECT_TRUE(plan.greedy_order.empty());
  EXPECT_EQ(plan.predicted_coverage, 0.0);
  EXPECT_EQ(plan.candidates, 0u);
  EXPECT_EQ(plan.tour_length_m, 0.0);
}

}  // namespace
}  // namespace surfront
