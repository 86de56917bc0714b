// The probe gain (planner/view_gain.h): where a frontier's probe cells lie, which views see them, and
// how the planner ranks its views with it (NbvParams::gain = kProbes). Hand-made scenes: a known floor
// whose far part is Unknown, so that the floor's edge is a frontier whose surface continues, unseen,
// along s = +x.
#include <surfront/planner/view_gain.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/planner/planner.h>
#include "probe_scenes.h"

namespace surfront {
namespace {

using test::edgeFloor;
using test::floorRep;
using test::paperSensor;
using test::probeGainParams;

constexpr double kRes = test::kEdgeRes;
constexpr double kPi = std::numbers::pi;

// The floor scene (tests/probe_scenes.h): the floor's edge at x = 2.0 m, everything beyond it Unknown
// (`unknown_above`, as a sensor that has not looked there leaves it), or only the floor layer there
// Unknown and the space above it known Free, so that no ray crosses an Unknown cell before its probe.
VoxelStore floorScene(bool unknown_above) { return edgeFloor(-30, 19, !unknown_above); }

Eigen::Vector3d centre(const Index3& v) { return test::voxelCentre(v); }

// A target on the floor's edge voxel (19, y, 0), viewed from -s = -x, normal up, tangent along the edge
// (+y), standing for `length` metres of frontier.
ViewTarget edgeTarget(int y, double length = 0.5, std::uint32_t id = 0) {
  ViewTarget t;
  t.id = id;
  t.p = centre(Index3(19, y, 0));
  t.voxel = Index3(19, y, 1);
  t.view_dir = Eigen::Vector3d(-1, 0, 0);
  t.normal = Eigen::Vector3d(0, 0, 1);
  t.tangent = Eigen::Vector3d(0, 1, 0);
  t.length_m = length;
  return t;
}

// Sensor poses at 0.6 m (0.5 m above the floor's top) around the edge target at (1.95, 0.05).
const SensorPose kFacing{Eigen::Vector3d(-0.05, 0.05, 0.6), 0.0};          // 2 m in front, looking at it
const SensorPose kAway{Eigen::Vector3d(-0.05, 0.05, 0.6), kPi};            // the same place, turned away
const SensorPose kAlong{Eigen::Vector3d(1.95, 2.05, 0.6), -kPi / 2};       // 2 m along the edge, looking back
const SensorPose kNear{Eigen::Vector3d(0.65, 0.05, 0.6), 0.0};             // 1.3 m in front

std::vector<Index3> cellsOf(const ProbeGain& g, const std::vector<std::uint32_t>& ids) {
  std::vector<Index3> out;
  for (std::uint32_t id : ids) out.push_back(g.probes()[id]);
  return out;
}

std::set<std::array<int, 3>> asSet(const std::vector<Index3>& cells) {
  std::set<std::array<int, 3>> s;
  for (const Index3& c : cells) s.insert({c.x(), c.y(), c.z()});
  return s;
}

// The probe cells (x, y, 0) for x in [x0, x1] and the given ys.
std::set<std::array<int, 3>> floorCells(int x0, int x1, const std::vector<int>& ys) {
  std::set<std::array<int, 3>> s;
  for (int x = x0; x <= x1; ++x)
    for (int y : ys) s.insert({x, y, 0});
  return s;
}

// The probe cells of one target.
std::set<std::array<int, 3>> probesOf(const VoxelStore& store, const ViewTarget& t,
                                      const ProbeGainParams& params = probeGainParams()) {
  const std::vector<ViewTarget> targets{t};
  return asSet(ProbeGain(store, targets, paperSensor(), params).probes());
}

struct Gains {
  std::vector<double> gain;
  std::vector<std::vector<std::uint32_t>> seen;
};

Gains gainsOf(const ProbeGain& g, const std::vector<SensorPose>& poses, bool threaded = true) {
  Gains r;
  r.gain = g.gains(poses, &r.seen, threaded);
  return r;
}

// Probes continue the target's surface along s, one per voxel up to depth_m, across its piece along
// the tangent (at most `across`, one for a piece shorter than two voxels or without a tangent), and
// only in Unknown cells. Guards: probes laid along -s (into the known floor, where there are none),
// an off-by-one in the depth, the across spread ignored, known continuation cells kept as probes, and
// the target <-> probe maps (a probe two targets share belongs to both).
TEST(ProbeGain, ProbesLieInUnknownCellsAlongSUpToTheDepth) {
  VoxelStore store = floorScene(true);
  {
    const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
    const ProbeGain g(store, targets, paperSensor(), probeGainParams());
    // 0.4 m deep: x = 20..23; across the 0.5 m piece: offsets -1/6, 0, +1/6 of it, cells y = -2, 0, 2.
    EXPECT_EQ(asSet(g.probes()), floorCells(20, 23, {-2, 0, 2}));
    EXPECT_EQ(g.probes().size(), 12U);
    for (const Index3& c : g.probes()) EXPECT_EQ(store.state(c), VoxelState::kUnknown);
    ASSERT_EQ(g.probesOf(0).size(), 12U);
    for (std::uint32_t i = 0; i < 12; ++i) {
      EXPECT_EQ(g.probesOf(0)[i], i);
      ASSERT_EQ(g.targetsOf(i).size(), 1U);
      EXPECT_EQ(g.targetsOf(i)[0], 0U);
    }
  }
  ProbeGainParams shallow = probeGainParams();
  shallow.depth_m = 0.2;
  EXPECT_EQ(probesOf(store, edgeTarget(0, 0.5), shallow), floorCells(20, 21, {-2, 0, 2}));
  ProbeGainParams one_across = probeGainParams();
  one_across.across = 1;
  EXPECT_EQ(probesOf(store, edgeTarget(0, 0.5), one_across), floorCells(20, 23, {0}));
  // A piece shorter than two voxels, or one without a tangent: one column.
  EXPECT_EQ(probesOf(store, edgeTarget(0, 0.15)), floorCells(20, 23, {0}));
  ViewTarget no_tangent = edgeTarget(0, 0.5);
  no_tangent.tangent = Eigen::Vector3d::Zero();
  EXPECT_EQ(probesOf(store, no_tangent), floorCells(20, 23, {0}));
  // No direction: no probes.
  ViewTarget no_dir = edgeTarget(0, 0.5);
  no_dir.view_dir = Eigen::Vector3d::Zero();
  EXPECT_TRUE(probesOf(store, no_dir).empty());
  // A continuation the map knows is no gain: known cells are left out, the Unknown ones beyond them
  // stay.
  store.setState(Index3(21, 0, 0), VoxelState::kOccupied);
  store.setState(Index3(22, 2, 0), VoxelState::kFree);
  store.refreshExposed();
  {
    const ProbeGain g(store, {edgeTarget(0, 0.5)}, paperSensor(), probeGainParams());
    std::set<std::array<int, 3>> want = floorCells(20, 23, {-2, 0, 2});
    want.erase({21, 0, 0});
    want.erase({22, 2, 0});
    EXPECT_EQ(asSet(g.probes()), want);
  }
  // Two targets sharing a column: the target at y = 2 (one column, x = 20..23 at y = 2) shares it
  // with the wide one at y = 0.
  store = floorScene(true);
  const std::vector<ViewTarget> two{edgeTarget(0, 0.5), edgeTarget(2, 0.0)};
  const ProbeGain g(store, two, paperSensor(), probeGainParams());
  EXPECT_EQ(g.probes().size(), 12U);
  ASSERT_EQ(g.probesOf(1).size(), 4U);
  for (std::uint32_t p : g.probesOf(1)) {
    EXPECT_EQ(g.probes()[p].y(), 2);
    const std::vector<std::uint32_t> both(g.targetsOf(p).begin(), g.targetsOf(p).end());
    EXPECT_EQ(both, (std::vector<std::uint32_t>{0, 1}));
    EXPECT_TRUE(std::binary_search(g.probesOf(0).begin(), g.probesOf(0).end(), p));
  }
}

// The view that faces the edge from its known side sees the probes; the same view turned away sees
// none; a view from the same distance along the edge looks at the probes through the Unknown space
// above the unseen floor for most of its rays, and sees only the few whose Unknown run stays within
// max_unknown_m (1 m here). With max_unknown_m at the sensor's range (the default's reasoning: that
// space is mostly free) it sees them all, as the facing view does: by design the probe gain tells a
// floor edge's views apart by the Unknown their rays cross and by incidence, not by their bearing.
// Guards: the horizontal field of view not checked, and the Unknown run not limited.
TEST(ProbeGain, FacingViewScoresMoreThanOneAlongTheEdgeOrOneTurnedAway) {
  const VoxelStore store = floorScene(true);
  const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
  const ProbeGain g(store, targets, paperSensor(), probeGainParams(1.0));
  const Gains r = gainsOf(g, {kFacing, kAlong, kAway});
  EXPECT_EQ(r.gain[0], 12.0);
  EXPECT_GT(r.gain[1], 0.0);
  EXPECT_LT(r.gain[1], r.gain[0]);
  EXPECT_EQ(r.gain[2], 0.0);
  EXPECT_TRUE(r.seen[2].empty());
  const Gains open = gainsOf(ProbeGain(store, targets, paperSensor(), probeGainParams(3.5)), {kFacing, kAlong});
  EXPECT_EQ(open.gain[0], 12.0);
  EXPECT_EQ(open.gain[1], 12.0);
}

// A view whose rays to the probes cross an occupied wall sees none of them: a wall in known free
// space, and a wall behind a stretch of Unknown cells (a wall the sensor saw from its far side), which
// the first cast stops short of, at the Unknown, and only the second, ignoring Unknown cells, meets.
// Guards: either cast's occluder left out (the first's hit, or the second's).
TEST(ProbeGain, ViewBehindAWallScoresZero) {
  const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
  EXPECT_EQ(gainsOf(ProbeGain(floorScene(false), targets, paperSensor(), probeGainParams()), {kFacing}).gain[0], 12.0);
  VoxelStore walled = floorScene(false);
  walled.fillBox(Index3(1, -30, 1), Index3(2, 30, 15), VoxelState::kOccupied);  // x in [0.1, 0.3), 0.1-1.6 m
  walled.refreshExposed();
  const Gains r = gainsOf(ProbeGain(walled, targets, paperSensor(), probeGainParams()), {kFacing, kNear});
  EXPECT_EQ(r.gain[0], 0.0);
  EXPECT_TRUE(r.seen[0].empty());
  EXPECT_EQ(r.gain[1], 12.0);  // on the edge's side of the wall
  VoxelStore hidden = floorScene(false);
  hidden.fillBox(Index3(1, -30, 1), Index3(2, 30, 15), VoxelState::kUnknown);   // x in [0.1, 0.3): Unknown
  hidden.fillBox(Index3(3, -30, 1), Index3(3, 30, 15), VoxelState::kOccupied);  // then the wall, [0.3, 0.4)
  hidden.refreshExposed();
  const Gains h = gainsOf(ProbeGain(hidden, targets, paperSensor(), probeGainParams()), {kFacing, kNear});
  EXPECT_EQ(h.gain[0], 0.0);
  EXPECT_TRUE(h.seen[0].empty());
  EXPECT_EQ(h.gain[1], 12.0);
  // The Unknown stretch alone hides nothing (within max_unknown_m).
  VoxelStore patch = floorScene(false);
  patch.fillBox(Index3(1, -30, 1), Index3(3, 30, 15), VoxelState::kUnknown);
  patch.refreshExposed();
  EXPECT_EQ(gainsOf(ProbeGain(patch, targets, paperSensor(), probeGainParams()), {kFacing}).gain[0], 12.0);
}

// A probe is seen only when its ray meets the continued surface at most max_incidence_rad from
// head-on. From 2 m the floor's probes are seen at 77-78 degrees from its normal, from 1.3 m at 70-74
// degrees: at 80 degrees both views see all of them, at 1.3 rad (74.5 degrees) only the nearer one.
// Guards: the incidence test missing, or made against the wrong side of the normal.
TEST(ProbeGain, IncidenceLimitDropsGrazingRays) {
  const VoxelStore store = floorScene(false);
  const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
  const Gains wide =
      gainsOf(ProbeGain(store, targets, paperSensor(), probeGainParams(3.5, 80.0 * kPi / 180.0)), {kFacing, kNear});
  EXPECT_EQ(wide.gain, (std::vector<double>{12.0, 12.0}));
  const Gains narrow = gainsOf(ProbeGain(store, targets, paperSensor(), probeGainParams(3.5, 1.3)), {kFacing, kNear});
  EXPECT_EQ(narrow.gain, (std::vector<double>{0.0, 12.0}));
  // A surface facing down (a probe normal pointing away from every view above it) is seen by none.
  ViewTarget under = edgeTarget(0, 0.5);
  under.normal = Eigen::Vector3d(0, 0, -1);
  const std::vector<ViewTarget> under_targets{under};
  const Gains flipped = gainsOf(ProbeGain(store, under_targets, paperSensor(), probeGainParams()), {kFacing, kNear});
  EXPECT_EQ(flipped.gain, (std::vector<double>{0.0, 0.0}));
}

// A ray may cross at most max_unknown_m of Unknown cells before its probe. From the facing view each
// probe one voxel deeper adds about 0.1 m of Unknown above the unseen floor to its ray (0.01, 0.11,
// 0.21 and 0.30 m, compared with half a voxel of slack): max_unknown_m 0 keeps the first column,
// 0.1 m two, 0.3 m all four. With the space above the floor known Free, no ray crosses any Unknown
// cell and 0 keeps them all. Guards: the limit ignored or inverted, and the Unknown run measured from
// the wrong end of the ray.
TEST(ProbeGain, MaxUnknownLimitsTheUnknownARayCrosses) {
  const VoxelStore store = floorScene(true);
  const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
  auto seen = [&](double max_unknown) {
    const Gains r = gainsOf(ProbeGain(store, targets, paperSensor(), probeGainParams(max_unknown)), {kFacing});
    EXPECT_EQ(r.gain[0], static_cast<double>(r.seen[0].size()));
    return asSet(cellsOf(ProbeGain(store, targets, paperSensor(), probeGainParams(max_unknown)), r.seen[0]));
  };
  EXPECT_EQ(seen(0.0), floorCells(20, 20, {-2, 0, 2}));
  EXPECT_EQ(seen(0.1), floorCells(20, 21, {-2, 0, 2}));
  EXPECT_EQ(seen(0.3), floorCells(20, 23, {-2, 0, 2}));
  EXPECT_EQ(seen(3.5), floorCells(20, 23, {-2, 0, 2}));
  const VoxelStore clear = floorScene(false);
  EXPECT_EQ(gainsOf(ProbeGain(clear, targets, paperSensor(), probeGainParams(0.0)), {kFacing}).gain[0], 12.0);
}

// A seen probe counts whole when the map shows a surface behind it along its ray, within range, and
// open_weight otherwise; no_return_clears counts it whole either way. Here the surface behind is a slab
// under the unseen floor: in one store under all of it, in another under y < 0 only (behind the column
// y = -2, not behind y = 0 and 2), in a third nowhere. Guards: the weight not applied, applied to every
// probe, or applied whatever no_return_clears says.
TEST(ProbeGain, OpenWeightScalesProbesWithNothingBehindThem) {
  const std::vector<ViewTarget> targets{edgeTarget(0, 0.5)};
  const VoxelStore open = floorScene(false);
  VoxelStore backed = floorScene(false);
  backed.fillBox(Index3(20, -30, -1), Index3(59, 30, -1), VoxelState::kOccupied);
  backed.refreshExposed();
  VoxelStore half = floorScene(false);
  half.fillBox(Index3(20, -30, -1), Index3(59, -1, -1), VoxelState::kOccupied);
  half.refreshExposed();
  const ProbeGainParams weighted = probeGainParams(3.5, 80.0 * kPi / 180.0, 0.3);
  const Gains a = gainsOf(ProbeGain(open, targets, paperSensor(), weighted), {kFacing});
  const Gains b = gainsOf(ProbeGain(backed, targets, paperSensor(), weighted), {kFacing});
  const Gains h = gainsOf(ProbeGain(half, targets, paperSensor(), weighted), {kFacing});
  ASSERT_EQ(a.seen[0].size(), 12U);
  EXPECT_EQ(a.seen[0], b.seen[0]);  // the slab lies beyond the probes: it hides none
  EXPECT_EQ(a.seen[0], h.seen[0]);
  EXPECT_NEAR(a.gain[0], 12 * 0.3, 1e-12);
  EXPECT_NEAR(b.gain[0], 12.0, 1e-12);
  EXPECT_NEAR(h.gain[0], 4 * 1.0 + 8 * 0.3, 1e-12);
  ProbeGainParams clears = weighted;
  clears.no_return_clears = true;
  EXPECT_NEAR(gainsOf(ProbeGain(open, targets, paperSensor(), clears), {kFacing}).gain[0], 12.0, 1e-12);
  ProbeGainParams zero = weighted;
  zero.open_weight = 0.0;
  const Gains z = gainsOf(ProbeGain(open, targets, paperSensor(), zero), {kFacing});
  EXPECT_EQ(z.gain[0], 0.0);
  EXPECT_NEAR(gainsOf(ProbeGain(half, targets, paperSensor(), zero), {kFacing}).gain[0], 4.0, 1e-12);
}

// Where nothing can block a ray (the space above the unseen floor known Free, no wall), a probe is
// seen exactly when its aim point (the middle of its top face) is in range and in both fields of view
// and the ray meets the face within max_incidence_rad: `seen` lists exactly those, ascending, and the
// gain counts them. Checked by brute force over a grid of poses and yaws around three targets.
// Guards: `seen` out of step with the gain (a probe counted but not listed, or listed twice), and any
// of the frustum tests dropped or loosened.
TEST(ProbeGain, SeenListsExactlyTheProbesInTheFrustumFacingTheView) {
  const VoxelStore store = floorScene(false);
  const std::vector<ViewTarget> targets{edgeTarget(-8, 0.5), edgeTarget(0, 0.5), edgeTarget(8, 0.5)};
  const SensorModel m = paperSensor();
  const ProbeGainParams params = probeGainParams(3.5, 1.35);
  const ProbeGain g(store, targets, m, params);
  ASSERT_EQ(g.probes().size(), 36U);
  std::vector<SensorPose> poses;
  for (double x = -1.6; x <= 1.8; x += 0.34)
    for (double y = -1.5; y <= 1.5; y += 0.3)
      for (int k = 0; k < 8; ++k) poses.push_back({Eigen::Vector3d(x, y, 0.6), -kPi + k * kPi / 4 + 0.1});
  const Gains r = gainsOf(g, poses);
  const double cos_max = std::cos(params.max_incidence_rad);
  std::size_t total = 0;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    std::vector<std::uint32_t> want;
    const Eigen::Vector3d& o = poses[i].position_m;
    for (std::uint32_t p = 0; p < g.probes().size(); ++p) {
      const Eigen::Vector3d c = centre(g.probes()[p]) + Eigen::Vector3d(0, 0, 0.5 * kRes);
      const Eigen::Vector3d d = c - o;
      if (!inRange(o, c, m) || !inVerticalFov(o, c, m) || !inHorizontalFov(poses[i], c, m)) continue;
      if (-d.z() < cos_max * d.norm()) continue;
      want.push_back(p);
    }
    ASSERT_EQ(r.seen[i], want) << "pose " << i << " at " << o.transpose() << " yaw " << poses[i].yaw_rad;
    EXPECT_EQ(r.gain[i], static_cast<double>(want.size()));
    total += want.size();
  }
  EXPECT_GT(total, 500U);  // the grid does see probes, from many poses
  // Without `seen` the same gains.
  EXPECT_EQ(g.gains(poses), r.gain);
}

// The same gains and seen probes with one thread, two threads and none. Guards: per-pose results
// gathered in thread order, or shared scratch between the poses' frustum tasks.
TEST(ProbeGain, SameForOneAndTwoThreads) {
  const VoxelStore store = floorScene(true);
  std::vector<ViewTarget> targets;
  for (int y = -20; y <= 20; y += 4) targets.push_back(edgeTarget(y, 0.5, static_cast<std::uint32_t>(targets.size())));
  const ProbeGain g(store, targets, paperSensor(), probeGainParams(1.0, 80.0 * kPi / 180.0, 0.3));
  std::vector<SensorPose> poses;
  for (double x = -1.5; x <= 1.8; x += 0.3)
    for (double y = -2.5; y <= 2.5; y += 0.25) poses.push_back({Eigen::Vector3d(x, y, 0.6), 0.37 * x - 0.2 * y});
  auto at = [&](int threads) {
    tbb::task_arena arena(threads);
    Gains r;
    arena.execute([&] { r = gainsOf(g, poses); });
    return r;
  };
  const Gains one = at(1), two = at(2), serial = gainsOf(g, poses, false);
  double sum = 0;
  for (double v : one.gain) sum += v;
  EXPECT_GT(sum, 100.0);
  EXPECT_EQ(one.gain, two.gain);
  EXPECT_EQ(one.seen, two.seen);
  EXPECT_EQ(one.gain, serial.gain);
  EXPECT_EQ(one.seen, serial.seen);
}

// Bad parameters are errors naming the parameter (as `--set gain.*` names it), from validate() and
// from the constructor. Guards: a check left out, or a message naming another parameter.
TEST(ProbeGain, BadParametersAreErrorsNamingTheParameter) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    const char* name;
    void (*spoil)(ProbeGainParams&);
  };
  const Case cases[] = {
      {"gain.depth_m", [](ProbeGainParams& p) { p.depth_m = 0.0; }},
      {"gain.depth_m", [](ProbeGainParams& p) { p.depth_m = 11.0; }},
      {"gain.across", [](ProbeGainParams& p) { p.across = 0; }},
      {"gain.across", [](ProbeGainParams& p) { p.across = 65; }},
      {"gain.max_incidence_rad", [](ProbeGainParams& p) { p.max_incidence_rad = 0.0; }},
      {"gain.max_incidence_rad", [](ProbeGainParams& p) { p.max_incidence_rad = 1.6; }},
      {"gain.max_unknown_m", [](ProbeGainParams& p) { p.max_unknown_m = -0.1; }},
      {"gain.open_weight", [](ProbeGainParams& p) { p.open_weight = 1.5; }},
      {"gain.open_weight", [](ProbeGainParams& p) { p.open_weight = -0.5; }},
  };
  const VoxelStore store = floorScene(true);
  const std::vector<ViewTarget> targets{edgeTarget(0)};
  for (const Case& c : cases) {
    ProbeGainParams p = probeGainParams();
    c.spoil(p);
    try {
      p.validate();
      ADD_FAILURE() << "no error for " << c.name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(c.name), std::string::npos) << e.what();
    }
    EXPECT_THROW(ProbeGain(store, targets, paperSensor(), p), ParameterError) << c.name;
  }
  for (double ProbeGainParams::*f : {&ProbeGainParams::depth_m, &ProbeGainParams::max_incidence_rad,
                                     &ProbeGainParams::max_unknown_m, &ProbeGainParams::open_weight}) {
    ProbeGainParams p = probeGainParams();
    p.*f = nan;
    EXPECT_THROW(p.validate(), ParameterError);
  }
  EXPECT_NO_THROW(probeGainParams(0.0, kPi / 2, 0.0).validate());
}

// ---- the planner with the probe gain ----

// The probe planner (tests/probe_scenes.h), greedy, ranking by the gain alone and keeping every view;
// the probes seen across at most 0.3 m of Unknown; Alg. 1 given room to find a view in a narrow sector
// (theta_b 0.3 rad), 1.3 to 2.5 m from its target.
NbvParams probePlanner() {
  NbvParams p = test::probePlannerParams(NbvMode::kGreedy);
  p.gamma = 1.0;
  p.min_gain = 0.0;
  p.min_gain_per_m = 0.0;
  p.probe = probeGainParams(0.3);
  p.sampler.n_w = 300;
  p.sampler.n_w_test = 300;
  p.sampler.theta_b_rad = 0.3;
  p.sampler.r_max_m = 2.5;
  return p;
}

// Each view's probe gain, seen cells and seen targets are ProbeGain's for its pose.
void expectViewsAgreeWithProbeGain(const VoxelStore& store, const std::vector<Representative>& reps,
                                   const NbvParams& params, const NbvResult& r) {
  const std::vector<ViewTarget> targets = representativeTargets(store, reps);
  const ProbeGain g(store, targets, params.sampler.sensor, params.probe);
  std::vector<SensorPose> poses;
  for (const NbvView& v : r.views) poses.push_back(v.pose);
  const Gains want = gainsOf(g, poses);
  for (std::size_t i = 0; i < r.views.size(); ++i) {
    const NbvView& v = r.views[i];
    EXPECT_EQ(v.info_raw, want.gain[i]) << "view " << i;
    EXPECT_EQ(v.seen_cells, cellsOf(g, want.seen[i])) << "view " << i;
    std::vector<std::uint32_t> ids;
    for (std::uint32_t p : want.seen[i])
      for (std::uint32_t t : g.targetsOf(p)) ids.push_back(targets[t].id);
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    EXPECT_EQ(v.visible, ids) << "view " << i;
  }
}

// Two targets on the same edge voxel: A with s = +x (the floor continues, unseen, beyond the edge),
// B with s = +y (as if the floor continued along the edge, where it is known: B has no probes). Alg. 1
// samples A's view in front of the edge and B's along it (theta_b 0.3 rad); with the probe gain A's
// facing view sees A's probes and B's sees few or none through the Unknown above the unseen floor, so
// the facing view ranks first. The views' seen cells, seen targets and gains are ProbeGain's (after the
// ranking). Guards: the planner not using the probe gain (Eq. 1 gives both views both targets' length),
// and the seen cells or targets not following their views through the ranking.
TEST(ProbePlanner, FacingViewRanksFirstAndViewsAgreeWithProbeGain) {
  const VoxelStore store = floorScene(true);
  const std::vector<Representative> reps{floorRep(3, Index3(19, 0, 0), Eigen::Vector3d(1, 0, 0)),
                                         floorRep(8, Index3(19, 0, 0), Eigen::Vector3d(0, 1, 0))};
  FrontierResult f;
  f.representatives = reps;
  const NbvParams params = probePlanner();
  const RobotPose pose{Eigen::Vector3d(0.05, -0.95, 0.6), 0.0};
  for (std::uint64_t seed : {1, 2, 3}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const NbvResult r = planNextBestView(store, f, pose, params, seed);
    ASSERT_EQ(r.views.size(), 2U) << r.reason;
    const NbvView& best = r.views[0];
    EXPECT_EQ(best.target_id, 3U);
    EXPECT_LT(best.pose.position_m.x(), 1.95 - 1.0);  // in front of the edge, not along it
    EXPECT_EQ(r.views[1].target_id, 8U);
    EXPECT_GT(best.info_raw, r.views[1].info_raw);
    EXPECT_GT(best.info_raw, 6.0);
    EXPECT_EQ(best.visible, std::vector<std::uint32_t>{3});  // only A has probes
    EXPECT_DOUBLE_EQ(best.info, 1.0);
    expectViewsAgreeWithProbeGain(store, reps, params, r);
    // The paper's gain: both views see both representatives, the same length.
    NbvParams paper = params;
    paper.gain = NbvGain::kPaper;
    const NbvResult q = planNextBestView(store, f, pose, paper, seed);
    ASSERT_EQ(q.views.size(), 2U) << q.reason;
    EXPECT_EQ(q.views[0].info_raw, q.views[1].info_raw);
    EXPECT_TRUE(q.views[0].seen_cells.empty());
  }
}

}  // namespace
}  // namespace surfront
