#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "surface_frontier_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/contours.h>
#include <surfront/kernels/representatives.h>
#include <surfront/kernels/segmentation.h>
#include <surfront/kernels/thinning.h>

namespace surfront {
namespace {

constexpr double kRes = 0.1;

struct StageOutputs {
  std::vector<Contour> contours;
  std::vector<Segment> segments;
  std::vector<Representative> reps;
};

StageOutputs runStages(const VoxelStore& store, const VoxelSet& frontier,
                       const RepresentativeParams& rp = {}) {
  StageOutputs r;
  r.contours = extractContours(thinFrontier(frontier), store.resolution(), {});
  r.segments = segmentContours(r.contours, store.resolution(), {});
  r.reps = makeRepresentatives(store, r.contours, r.segments, rp);
  return r;
}

void expectFrame(const Representative& r) {
  EXPECT_NEAR(r.f_grad.norm(), 1.0, 1e-9);
  EXPECT_NEAR(r.n.norm(), 1.0, 1e-9);
  EXPECT_NEAR(r.s.norm(), 1.0, 1e-9);
  EXPECT_NEAR(r.f_grad.dot(r.n), 0.0, 1e-9);
  EXPECT_NEAR(r.s.dot(r.n), 0.0, 1e-9);
  EXPECT_NEAR(r.s.dot(r.f_grad), 0.0, 1e-9);
}

void expectSame(const std::vector<Representative>& a, const std::vector<Representative>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].id, b[i].id);
    EXPECT_EQ(a[i].segment, b[i].segment);
    EXPECT_EQ(a[i].p, b[i].p);
    EXPECT_EQ(a[i].length, b[i].length);
    EXPECT_EQ(a[i].parent_length, b[i].parent_length);
    EXPECT_EQ(a[i].corner_1, b[i].corner_1);
    EXPECT_EQ(a[i].corner_2, b[i].corner_2);
    EXPECT_EQ(a[i].parent_corner_1, b[i].parent_corner_1);
    EXPECT_EQ(a[i].parent_corner_2, b[i].parent_corner_2);
    EXPECT_EQ(a[i].f_grad, b[i].f_grad);
    EXPECT_EQ(a[i].n, b[i].n);
    EXPECT_EQ(a[i].s, b[i].s);
    EXPECT_EQ(a[i].is_floor, b[i].is_floor);
  }
}

TEST(Representatives, HalfMappedFloorRimEveryHalfMetreWithSIntoTheUnknown) {
  const VoxelStore store = test::halfMappedFloor(39, 29);
  for (int width : {1, 2, 3}) {
    const StageOutputs r = runStages(store, test::rimBand(39, width, 0, 29));
    ASSERT_EQ(r.contours.size(), 1u) << "width " << width;
    ASSERT_EQ(r.segments.size(), 1u) << "width " << width;
    const double len = r.contours[0].length_m;
    ASSERT_EQ(r.reps.size(), static_cast<std::size_t>(std::ceil(len / 0.5 - 1e-9)))
        << "width " << width;
    double sum = 0.0;
    for (std::size_t i = 0; i < r.reps.size(); ++i) {
      const Representative& rep = r.reps[i];
      EXPECT_EQ(rep.id, i);
      EXPECT_EQ(rep.segment, 0u);
      EXPECT_LE(rep.length, 0.5 + 1e-12);
      EXPECT_NEAR(rep.parent_length, len, 1e-12);
      sum += rep.length;
      expectFrame(rep);
      EXPECT_GT(rep.n.z(), 0.99) << "n points up";
      // Within ~15 degrees: near the band's ends the thinned line may step sideways by a voxel.
      EXPECT_GT(rep.s.x(), 0.96) << "s points into the unknown half (x > 39)";
      EXPECT_GT(std::abs(rep.f_grad.y()), 0.96) << "the rim runs along y";
      EXPECT_TRUE(rep.is_floor);
      // p is a voxel centre on the contour, near the piece's middle.
      const Index3 v = store.indexOf(rep.p);
      EXPECT_TRUE((store.centre(v) - rep.p).norm() < 1e-9);
      EXPECT_EQ(store.state(v), VoxelState::kOccupied);
      EXPECT_LT((rep.p - 0.5 * (rep.corner_1 + rep.corner_2)).norm(), kRes);
      if (i > 0) {
        EXPECT_NEAR((rep.corner_1 - r.reps[i - 1].corner_2).norm(), 0.0, 1e-12);
        EXPECT_LE((rep.p - r.reps[i - 1].p).norm(), 0.5 + kRes + 1e-9);
      }
    }
    EXPECT_NEAR(sum, len, 1e-9) << "the pieces' lengths add up to the contour's";
    EXPECT_EQ(r.reps.front().corner_1, r.reps.front().parent_corner_1);
    EXPECT_EQ(r.reps.back().corner_2, r.reps.back().parent_corner_2);
  }
}

TEST(Representatives, SFlipsWithTheUnknownSide) {
  // The mirror scene: floor mapped for x >= 0 only, rim at x = 0, unknown at x < 0.
  VoxelStore store(kRes);
  store.fillBox(Index3(0, 0, 1), Index3(30, 29, 6), VoxelState::kFree);
  store.fillBox(Index3(0, 0, 0), Index3(30, 29, 0), VoxelState::kOccupied);
  VoxelSet band;
  for (int y = 0; y <= 29; ++y)
    for (int x = 0; x <= 1; ++x) test::addVoxel(&band, Index3(x, y, 0), Eigen::Vector3f::UnitZ());
  const StageOutputs r = runStages(store, band);
  ASSERT_FALSE(r.reps.empty());
  for (const Representative& rep : r.reps) EXPECT_LT(rep.s.x(), -0.96);
}

TEST(Representatives, WallSegmentAndFloorSegmentOfAnL) {
  const VoxelStore store = test::wallOnFloor(19, 10, 29, 15);
  const StageOutputs r = runStages(store, test::wallOnFloorFrontier(19, 10, 29, 15));
  ASSERT_EQ(r.contours.size(), 1u);
  ASSERT_EQ(r.segments.size(), 2u);
  int wall = 0, floor = 0;
  double sum = 0.0;
  for (const Representative& rep : r.reps) {
    expectFrame(rep);
    sum += rep.length;
    EXPECT_GT(rep.s.x(), 0.99) << "both surfaces continue toward +x, into the unknown";
    if (rep.segment == 0) {
      ++wall;
      EXPECT_FALSE(rep.is_floor);
      EXPECT_GT(rep.n.y(), 0.99) << "the wall's open side";
      EXPECT_GT(std::abs(rep.f_grad.z()), 0.99);
    } else {
      ++floor;
      EXPECT_TRUE(rep.is_floor);
      EXPECT_GT(rep.n.z(), 0.99);
      EXPECT_GT(std::abs(rep.f_grad.y()), 0.99);
    }
  }
  EXPECT_EQ(wall, 3);   // 1.5 m of wall end
  EXPECT_EQ(floor, 4);  // 1.9 m of floor rim
  EXPECT_NEAR(sum, r.contours[0].length_m, 1e-9);
  // Ids follow segment order, then arc position.
  for (std::size_t i = 1; i < r.reps.size(); ++i) {
    EXPECT_EQ(r.reps[i].id, r.reps[i - 1].id + 1);
    EXPECT_GE(r.reps[i].segment, r.reps[i - 1].segment);
  }
}

TEST(Representatives, ClosedRingLengthsAddUp) {
  VoxelStore store(kRes);
  store.fillBox(Index3(0, 0, 0), Index3(13, 13, 0), VoxelState::kOccupied);
  const StageOutputs r = runStages(store, test::squareRing(14, 2));
  ASSERT_EQ(r.contours.size(), 1u);
  ASSERT_TRUE(r.contours[0].closed);
  double sum = 0.0;
  for (const Representative& rep : r.reps) {
    sum += rep.length;
    expectFrame(rep);
    EXPECT_LE(rep.length, 0.5 + 1e-12);
    // The ring's outside is Unknown: s points away from the ring's centre.
    const Eigen::Vector3d out = rep.p - Eigen::Vector3d(0.7, 0.7, rep.p.z());
    EXPECT_GT(rep.s.dot(out), 0.0) << rep.p.transpose();
  }
  EXPECT_NEAR(sum, r.contours[0].length_m, 1e-9);
}

// Serial reference of the piece layout (docs/design.md §3.7): plain loops over the polyline.
TEST(Representatives, PieceLayoutEqualsSerialReferenceAndThreadCountDoesNotMatter) {
  VoxelStore store(kRes);
  store.fillBox(Index3(-10, -10, 0), Index3(130, 130, 0), VoxelState::kOccupied);
  std::vector<Contour> cs;
  for (std::uint32_t seed = 1; seed <= 4; ++seed) {
    const std::vector<Contour> more =
        extractContours(thinFrontier(test::randomFloorBlobs(seed, 40, 120)), kRes, {});
    cs.insert(cs.end(), more.begin(), more.end());
  }
  const std::vector<Segment> segs = segmentContours(cs, kRes, {});
  RepresentativeParams p;
  p.interval_m = 0.35;
  const std::vector<Representative> reps = makeRepresentatives(store, cs, segs, p);
  expectSame(test::inArena(1, [&] { return makeRepresentatives(store, cs, segs, p); }), reps);
  expectSame(test::inArena(2, [&] { return makeRepresentatives(store, cs, segs, p); }), reps);

  std::size_t at = 0;
  for (std::size_t si = 0; si < segs.size(); ++si) {
    const Segment& s = segs[si];
    const Contour& c = cs[s.contour];
    const std::size_t n = c.voxels.size();
    std::vector<Eigen::Vector3d> pts;
    const std::size_t last = (c.closed || s.end < n) ? s.end : s.end - 1;
    for (std::size_t i = s.begin; i <= last; ++i) pts.push_back(store.centre(c.voxels[i % n]));
    std::vector<double> arc{0.0};
    for (std::size_t i = 1; i < pts.size(); ++i)
      arc.push_back(arc.back() + (pts[i] - pts[i - 1]).norm());
    const double len = arc.back();
    std::size_t pieces = 1;
    while (len > pieces * p.interval_m * (1.0 + 1e-9)) ++pieces;
    for (std::size_t q = 0; q < pieces; ++q, ++at) {
      ASSERT_LT(at, reps.size());
      const Representative& rep = reps[at];
      EXPECT_EQ(rep.segment, si);
      EXPECT_NEAR(rep.length, len / pieces, 1e-9);
      EXPECT_NEAR(rep.parent_length, len, 1e-9);
      EXPECT_NEAR(rep.parent_length, s.length_m, 1e-9);
      const double mid = (q + 0.5) * len / pieces;
      std::size_t best = 0;
      for (std::size_t t = 0; t < s.end - s.begin; ++t)
        if (std::abs(arc[t] - mid) < std::abs(arc[best] - mid)) best = t;
      EXPECT_EQ(rep.p, pts[best]);
      EXPECT_EQ(rep.parent_corner_1, pts.front());
      EXPECT_EQ(rep.parent_corner_2, pts.back());
      expectFrame(rep);
    }
  }
  EXPECT_EQ(at, reps.size());
}

TEST(Representatives, BadParametersAndSegmentsThrow) {
  const VoxelStore store = test::halfMappedFloor(39, 29);
  const std::vector<Contour> cs = extractContours(test::rimBand(39, 1, 0, 29), kRes, {});
  const std::vector<Segment> segs = segmentContours(cs, kRes, {});
  const auto expectNamed = [&](const RepresentativeParams& p, const std::string& name) {
    try {
      (void)makeRepresentatives(store, cs, segs, p);
      ADD_FAILURE() << "expected ParameterError for " << name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  RepresentativeParams p;
  p.interval_m = 0.0;
  expectNamed(p, "interval_m");
  p = {};
  p.window_k = 0;
  expectNamed(p, "window_k");
  p = {};
  p.probe_distance_m = -0.1;
  expectNamed(p, "probe_distance_m");
  p = {};
  p.floor_max_angle_rad = 2.0;
  expectNamed(p, "floor_max_angle_rad");
  std::vector<Segment> bad = segs;
  bad[0].contour = 5;
  EXPECT_THROW((void)makeRepresentatives(store, cs, bad, {}), ParameterError);
  bad = segs;
  bad[0].end = static_cast<std::uint32_t>(cs[0].voxels.size() + 1);
  EXPECT_THROW((void)makeRepresentatives(store, cs, bad, {}), ParameterError);
}

}  // namespace
}  // namespace surfront
