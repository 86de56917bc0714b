#include <surfront/planner/ground_map.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/core/error.h>

namespace surfront {
namespace {

// O(n^2) reference: the nearest feature by exhaustive search.
std::vector<std::int64_t> bruteForceEdt(const std::vector<std::uint8_t>& f, int w, int h) {
  std::vector<std::int64_t> out(f.size(), -1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u) {
          if (!f[v * w + u]) continue;
          const std::int64_t d = std::int64_t{x - u} * (x - u) + std::int64_t{y - v} * (y - v);
          std::int64_t& o = out[y * w + x];
          if (o < 0 || d < o) o = d;
        }
  return out;
}

TEST(DistanceTransform, EqualsBruteForceOnRandomGrids) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 40; ++trial) {
    const int w = 1 + static_cast<int>(rng() % 37), h = 1 + static_cast<int>(rng() % 29);
    const double density = (trial % 5) * 0.08;  // 0 included: no feature at all
    std::vector<std::uint8_t> f(static_cast<std::size_t>(w) * h);
    for (auto& c : f) c = std::uniform_real_distribution<double>(0, 1)(rng) < density ? 1 : 0;
    const auto ref = bruteForceEdt(f, w, h);
    EXPECT_EQ(squaredDistanceTransform(f, w, h, true), ref) << "trial " << trial << " " << w << "x" << h;
    EXPECT_EQ(squaredDistanceTransform(f, w, h, false), ref) << "trial " << trial;
  }
}

TEST(DistanceTransform, SingleFeatureGivesSquaredOffsets) {
  const int w = 9, h = 7;
  std::vector<std::uint8_t> f(w * h, 0);
  f[3 * w + 4] = 1;
  const auto d = squaredDistanceTransform(f, w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) EXPECT_EQ(d[y * w + x], (x - 4) * (x - 4) + (y - 3) * (y - 3));
}

// Floor voxels at z = 0 (top at 0.1 m) over x, y in [0, 39], Free above up to z = 15 over [2, 37]^2.
VoxelStore roomFloor() {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(39, 39, 0), VoxelState::kOccupied);
  s.fillBox(Index3(2, 2, 1), Index3(37, 37, 15), VoxelState::kFree);
  s.refreshExposed();
  return s;
}

TEST(GroundMap, EstimatesTheFloorFromTheDominantLayer) {
  VoxelStore s = roomFloor();
  s.fillBox(Index3(10, 10, 5), Index3(14, 14, 5), VoxelState::kOccupied);  // a small table top
  double z = 0;
  ASSERT_TRUE(estimateFloorZ(s, &z));
  EXPECT_NEAR(z, 0.1, 1e-12);
  GroundMapParams p;
  const GroundMap g(s, p);
  EXPECT_TRUE(g.floorEstimated());
  EXPECT_NEAR(g.floorZ(), 0.1, 1e-12);
  p.estimate_floor = false;
  p.floor_z_m = -0.4;
  EXPECT_NEAR(GroundMap(s, p).floorZ(), -0.4, 1e-12);
  VoxelStore empty(0.1);
  EXPECT_FALSE(estimateFloorZ(empty, &z));
}

TEST(GroundMap, ClassifiesTheHeightBand) {
  VoxelStore s = roomFloor();
  // Floor at 0.1 m; the band is the layers overlapping (0.2, 0.7]: z indices 2..7 (layer 7, [0.7, 0.8),
  // touches the robot's top at 0.7).
  s.setState(Index3(10, 20, 1), VoxelState::kOccupied);  // [0.1, 0.2): below the step, drivable
  s.setState(Index3(12, 20, 2), VoxelState::kOccupied);  // [0.2, 0.3): obstacle
  s.setState(Index3(14, 20, 7), VoxelState::kOccupied);  // [0.7, 0.8): obstacle, at the robot's top
  s.setState(Index3(16, 20, 8), VoxelState::kOccupied);  // [0.8, 0.9): overhang above the robot
  s.setState(Index3(18, 20, 4), VoxelState::kUnknown);   // a hole in the band: not known free
  s.refreshExposed();
  GroundMapParams band_only;
  band_only.seen_floor_traversable = false;
  const GroundMap g(s, band_only);
  auto at = [&](int x, int y) {
    const Eigen::Vector2i c = g.cellOf((x + 0.5) * 0.1, (y + 0.5) * 0.1);
    return g.cell(c.x(), c.y());
  };
  EXPECT_EQ(at(10, 20), GroundCell::kTraversable);
  EXPECT_EQ(at(12, 20), GroundCell::kObstacle);
  EXPECT_EQ(at(14, 20), GroundCell::kObstacle);
  EXPECT_EQ(at(16, 20), GroundCell::kTraversable);
  EXPECT_EQ(at(18, 20), GroundCell::kUnknown);
  EXPECT_EQ(at(20, 20), GroundCell::kTraversable);
  EXPECT_EQ(at(1, 20), GroundCell::kUnknown);  // floor without known free space above it
  EXPECT_EQ(at(20, 38), GroundCell::kUnknown);
  // Margin: one Unknown cell around the known bounds.
  EXPECT_EQ(g.width(), 42);
  EXPECT_EQ(g.height(), 42);
  EXPECT_EQ(g.cell(0, 0), GroundCell::kUnknown);
  // With seen floors: the hole, and the rim whose floor was seen but whose band was not, are
  // traversable; obstacles and columns without a floor stay what they were.
  const GroundMap seen(s, GroundMapParams{});
  auto seen_at = [&](int x, int y) {
    const Eigen::Vector2i c = seen.cellOf((x + 0.5) * 0.1, (y + 0.5) * 0.1);
    return seen.cell(c.x(), c.y());
  };
  EXPECT_EQ(seen_at(18, 20), GroundCell::kTraversable);
  EXPECT_EQ(seen_at(1, 20), GroundCell::kTraversable);
  EXPECT_EQ(seen_at(20, 38), GroundCell::kTraversable);
  EXPECT_EQ(seen_at(12, 20), GroundCell::kObstacle);
  EXPECT_EQ(seen_at(14, 20), GroundCell::kObstacle);
  EXPECT_EQ(seen.cell(0, 0), GroundCell::kUnknown);  // the margin: no floor
}

TEST(GroundMap, SeenFloorWithAnUnseenBandIsTraversableOnlyWithoutAnObstacle) {
  // Floor at 0.1 m seen everywhere, the band known free only over x < 20: beyond it the sensor saw
  // the floor but not the band above it (farther than the band's lowest layer reaches).
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(39, 9, 0), VoxelState::kOccupied);
  s.fillBox(Index3(0, 0, 1), Index3(19, 9, 8), VoxelState::kFree);
  s.setState(Index3(30, 5, 3), VoxelState::kOccupied);  // something in the unseen band
  s.fillBox(Index3(35, 0, 0), Index3(36, 9, 0), VoxelState::kUnknown);  // floor never seen there
  s.refreshExposed();
  GroundMapParams p;
  p.estimate_floor = false;
  p.floor_z_m = 0.1;
  const GroundMap g(s, p);
  p.seen_floor_traversable = false;
  const GroundMap strict(s, p);
  auto at = [](const GroundMap& m, int x, int y) {
    const Eigen::Vector2i c = m.cellOf((x + 0.5) * 0.1, (y + 0.5) * 0.1);
    return m.cell(c.x(), c.y());
  };
  for (int x = 0; x < 40; ++x) {
    const GroundCell want = x == 30 ? GroundCell::kObstacle
                                    : (x == 35 || x == 36 ? GroundCell::kUnknown : GroundCell::kTraversable);
    EXPECT_EQ(at(g, x, 5), want) << x;
    EXPECT_EQ(at(strict, x, 5), x < 20 ? GroundCell::kTraversable
                                       : (x == 30 ? GroundCell::kObstacle : GroundCell::kUnknown))
        << x;
  }
}

TEST(GroundMap, ClearanceAndCFree) {
  VoxelStore s = roomFloor();
  s.fillBox(Index3(20, 2, 1), Index3(20, 37, 10), VoxelState::kOccupied);  // a wall x = 20
  s.refreshExposed();
  const GroundMap g(s, GroundMapParams{});
  for (int x = 10; x <= 30; ++x) {
    const Eigen::Vector2i c = g.cellOf((x + 0.5) * 0.1, 2.05);
    EXPECT_NEAR(g.clearance(c.x(), c.y()), std::abs(x - 20) * 0.1, 1e-12) << x;
    // Exactly 3 cells (0.3 m) is in C_free for a 0.3 m robot.
    EXPECT_EQ(g.inCFree(c.x(), c.y(), 0.3), std::abs(x - 20) >= 3) << x;
  }
  // Without obstacles the clearance is unbounded.
  const GroundMap open(roomFloor(), GroundMapParams{});
  EXPECT_TRUE(std::isinf(open.clearance(20, 20)));
  EXPECT_TRUE(open.inCFree(20, 20, 0.3));
}

TEST(GroundMap, UnknownClearanceKeepsTheRobotAwayFromUnseenColumns) {
  // The room's free band spans x, y in [2, 37]; beyond it the band is Unknown. A column x = 20,
  // y in [10, 12] whose band was never seen stands in the middle (a crate the sensor drove past).
  VoxelStore s = roomFloor();
  s.fillBox(Index3(20, 10, 1), Index3(20, 12, 10), VoxelState::kUnknown);
  s.refreshExposed();
  GroundMapParams p;
  p.unknown_clearance_m = 0.3;
  p.seen_floor_traversable = false;  // the band rule alone: the crate column's floor is in the store
  const GroundMap g(s, p);
  GroundMapParams lax_params;
  lax_params.seen_floor_traversable = false;
  const GroundMap lax(s, lax_params);  // 0: obstacles only
  for (int x = 12; x <= 28; ++x) {
    const Eigen::Vector2i c = g.cellOf((x + 0.5) * 0.1, 1.15);  // the row y = 11
    EXPECT_EQ(g.cell(c.x(), c.y()), x == 20 ? GroundCell::kUnknown : GroundCell::kTraversable) << x;
    // The nearest Unknown cell is the column itself (the room's Unknown rim is at least 9 cells away).
    EXPECT_NEAR(g.unknownClearance(c.x(), c.y()), std::abs(x - 20) * 0.1, 1e-12) << x;
    EXPECT_TRUE(std::isinf(g.clearance(c.x(), c.y()))) << "no obstacle in the band";
    // Exactly 3 cells (0.3 m) from the column is in C_free.
    EXPECT_EQ(g.inCFree(c.x(), c.y(), 0.3), std::abs(x - 20) >= 3) << x;
    EXPECT_EQ(g.inCFree(c.x(), c.y(), 0.1), std::abs(x - 20) >= 3) << x;
    EXPECT_EQ(lax.inCFree(c.x(), c.y(), 0.3), x != 20) << x;
    EXPECT_TRUE(std::isinf(lax.unknownClearance(c.x(), c.y())));
  }
  // The room's own Unknown rim: the cell two cells inside it is too close.
  const Eigen::Vector2i rim = g.cellOf(3.65, 2.05);  // x = 36, one cell inside the last free x = 37
  EXPECT_NEAR(g.unknownClearance(rim.x(), rim.y()), 0.2, 1e-12);
  EXPECT_FALSE(g.inCFree(rim.x(), rim.y(), 0.3));
  EXPECT_TRUE(lax.inCFree(rim.x(), rim.y(), 0.3));
  GroundMapParams bad;
  bad.unknown_clearance_m = -0.1;
  EXPECT_THROW(validateGroundMapParams(bad), ParameterError);
}

TEST(GroundMap, SameForAnyThreading) {
  VoxelStore s = roomFloor();
  s.fillBox(Index3(5, 5, 1), Index3(9, 30, 4), VoxelState::kOccupied);
  s.refreshExposed();
  const GroundMap a(s, GroundMapParams{}, true), b(s, GroundMapParams{}, false);
  EXPECT_EQ(a.cells(), b.cells());
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) EXPECT_EQ(a.clearanceSquaredCells(x, y), b.clearanceSquaredCells(x, y));
}

TEST(GroundMap, RejectsBadParameters) {
  GroundMapParams p;
  p.robot_height_m = 0.05;
  EXPECT_THROW(validateGroundMapParams(p), ParameterError);
  p = {};
  p.floor_z_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(validateGroundMapParams(p), ParameterError);
}

// Voxel-by-voxel references of what GroundMap computes word by word: the known bounds (as
// VoxelStore::knownBounds), the floor estimate, and the cell classes.
struct ReferenceGround {
  Index3 lo, hi;
  bool floor_found = false;
  double floor_z = 0;
  std::vector<GroundCell> cells;  // over the same grid as GroundMap's
};

ReferenceGround referenceGround(const VoxelStore& s, const GroundMapParams& p) {
  ReferenceGround r;
  EXPECT_TRUE(s.knownBounds(&r.lo, &r.hi));
  std::map<int, int> hist;
  for (int z = r.lo.z(); z <= r.hi.z(); ++z)
    for (int y = r.lo.y(); y <= r.hi.y(); ++y)
      for (int x = r.lo.x(); x <= r.hi.x(); ++x)
        if (s.state(Index3(x, y, z)) == VoxelState::kOccupied && s.state(Index3(x, y, z + 1)) == VoxelState::kFree)
          ++hist[z];
  int best = 0;
  for (const auto& [z, n] : hist) {
    if (n > best) {
      best = n;
      r.floor_z = (z + 1) * s.resolution();
    }
  }
  r.floor_found = best > 0;
  const double floor = p.estimate_floor && r.floor_found ? r.floor_z : p.floor_z_m;
  const double res = s.resolution();
  for (int y = r.lo.y() - 1; y <= r.hi.y() + 1; ++y) {
    for (int x = r.lo.x() - 1; x <= r.hi.x() + 1; ++x) {
      bool obstacle = false, all_free = true, any = false;
      for (int z = r.lo.z() - 2; z <= r.hi.z() + 2; ++z) {
        // The layer overlaps (floor + step, floor + robot height].
        if (!((z + 1) * res > floor + p.step_height_m + 1e-9 * res) || z * res > floor + p.robot_height_m + 1e-9 * res) {
          continue;
        }
        any = true;
        const VoxelState st = s.state(Index3(x, y, z));
        obstacle |= st == VoxelState::kOccupied;
        all_free &= st == VoxelState::kFree;
      }
      // The floor voxel: the one whose top is the floor surface.
      const int zf = static_cast<int>(std::floor(floor / res - 1e-6));
      const bool floor_seen = p.seen_floor_traversable && s.state(Index3(x, y, zf)) == VoxelState::kOccupied;
      r.cells.push_back(obstacle ? GroundCell::kObstacle
                                 : (any && (all_free || floor_seen) ? GroundCell::kTraversable : GroundCell::kUnknown));
    }
  }
  return r;
}

TEST(GroundMap, WordLevelPassesEqualVoxelByVoxelReferences) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 12; ++trial) {
    VoxelStore s(0.1);
    // A floor layer at a random height, free space above, random boxes, and random single voxels,
    // all at random offsets (negative indices and block borders included).
    const int ox = static_cast<int>(rng() % 23) - 11, oy = static_cast<int>(rng() % 23) - 11;
    const int fz = static_cast<int>(rng() % 13) - 6;
    s.fillBox(Index3(ox, oy, fz - 3), Index3(ox + 30, oy + 25, fz + 12), VoxelState::kFree);
    s.fillBox(Index3(ox, oy, fz), Index3(ox + 30, oy + 25, fz), VoxelState::kOccupied);
    for (int b = 0; b < 6; ++b) {
      const Index3 a(ox + static_cast<int>(rng() % 28), oy + static_cast<int>(rng() % 23),
                     fz + 1 + static_cast<int>(rng() % 8));
      s.fillBox(a, a + Index3(static_cast<int>(rng() % 4), static_cast<int>(rng() % 4), static_cast<int>(rng() % 4)),
                rng() % 3 == 0 ? VoxelState::kUnknown : VoxelState::kOccupied);
    }
    for (int v = 0; v < 200; ++v) {
      const Index3 a(ox - 2 + static_cast<int>(rng() % 35), oy - 2 + static_cast<int>(rng() % 30),
                     fz - 4 + static_cast<int>(rng() % 18));
      s.setState(a, static_cast<VoxelState>(rng() % 3));
    }
    s.refreshExposed();
    for (int variant = 0; variant < 4; ++variant) {
      const bool estimate = variant % 2 == 0;
      GroundMapParams p;
      p.estimate_floor = estimate;
      p.seen_floor_traversable = variant < 2;
      p.floor_z_m = (fz + 1) * 0.1;
      const ReferenceGround ref = referenceGround(s, p);
      double z = 0;
      ASSERT_EQ(estimateFloorZ(s, &z), ref.floor_found) << trial;
      if (ref.floor_found) {
        EXPECT_DOUBLE_EQ(z, ref.floor_z) << trial;
      }
      const GroundMap g(s, p, trial % 2 == 0);
      EXPECT_EQ(g.origin(), Eigen::Vector2i(ref.lo.x() - 1, ref.lo.y() - 1)) << trial;
      ASSERT_EQ(g.width(), ref.hi.x() - ref.lo.x() + 3) << trial;
      ASSERT_EQ(g.height(), ref.hi.y() - ref.lo.y() + 3) << trial;
      ASSERT_EQ(g.cellCount(), ref.cells.size());
      for (std::size_t i = 0; i < ref.cells.size(); ++i) {
        ASSERT_EQ(static_cast<GroundCell>(g.cells()[i]), ref.cells[i]) << trial << " cell " << i;
      }
    }
  }
}

TEST(GroundMap, RegionLimitsCFree) {
  const VoxelStore s = roomFloor();
  GroundMapParams p;
  p.region = Eigen::AlignedBox2d(Eigen::Vector2d(1.0, 0.5), Eigen::Vector2d(2.0, 3.0));
  const GroundMap bounded(s, p), open(s, GroundMapParams{});
  int inside = 0;
  for (int cy = 0; cy < open.height(); ++cy) {
    for (int cx = 0; cx < open.width(); ++cx) {
      const Eigen::Vector2d c = open.cellCentre(cx, cy);
      const bool in = c.x() >= 1.0 && c.x() <= 2.0 && c.y() >= 0.5 && c.y() <= 3.0;
      EXPECT_EQ(bounded.inRegion(cx, cy), in);
      EXPECT_TRUE(open.inRegion(cx, cy));
      EXPECT_EQ(bounded.inCFree(cx, cy, 0.3), open.inCFree(cx, cy, 0.3) && in);
      EXPECT_EQ(bounded.cell(cx, cy), open.cell(cx, cy));  // the classes do not change
      inside += bounded.inCFree(cx, cy, 0.3);
    }
  }
  EXPECT_GT(inside, 0);
  p.region = Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(std::numeric_limits<double>::infinity(), 1));
  EXPECT_THROW(validateGroundMapParams(p), ParameterError);
}


// bandLayers on known heights: the layers that overlap (floor + step, floor + robot height]. A bound on
// a layer boundary: the layer whose bottom touches the robot's top counts, the layer whose top is the
// step's height does not (for floors on and off the grid, negative ones, and another resolution); a
// bound a little off a boundary moves the band by one layer. Then random heights against the
// definition. Guards: the band taken by voxel centres (the old rule: 0.6 m would end at layer 5), an
// inclusive step (layer 0 counted), and rounding flipping a bound that is a multiple of the
// resolution (0.3 / 0.1 is 2.9999999999999996).
TEST(BandLayers, KnownHeightsAndBoundsOnLayerBoundaries) {
  using Band = std::pair<int, int>;
  EXPECT_EQ(bandLayers(0.0, 0.1, 0.6, 0.1), (Band{1, 6}));    // [0.1, 0.2) .. [0.6, 0.7)
  EXPECT_EQ(bandLayers(0.1, 0.1, 0.6, 0.1), (Band{2, 7}));
  EXPECT_EQ(bandLayers(-0.3, 0.1, 0.6, 0.1), (Band{-2, 3}));  // (-0.2, 0.3]
  EXPECT_EQ(bandLayers(0.0, 0.1, 0.6, 0.05), (Band{2, 12}));
  EXPECT_EQ(bandLayers(0.0, 0.2, 0.3, 0.1), (Band{2, 3}));
  // Bounds inside layers.
  EXPECT_EQ(bandLayers(0.05, 0.1, 0.6, 0.1), (Band{1, 6}));   // (0.15, 0.65]
  EXPECT_EQ(bandLayers(0.0, 0.12, 0.57, 0.1), (Band{1, 5}));
  EXPECT_EQ(bandLayers(0.0, 0.12, 0.15, 0.1), (Band{1, 1}));  // a band thinner than a layer: one layer
  // Just off the boundaries.
  EXPECT_EQ(bandLayers(0.0, 0.0999, 0.6, 0.1), (Band{0, 6}));  // layer 0's top (0.1) is above the step
  EXPECT_EQ(bandLayers(0.0, 0.1001, 0.6, 0.1), (Band{1, 6}));
  EXPECT_EQ(bandLayers(0.0, 0.1, 0.5999, 0.1), (Band{1, 5}));  // layer 6's bottom (0.6) is above the top
  EXPECT_EQ(bandLayers(0.0, 0.1, 0.6001, 0.1), (Band{1, 6}));

  // Random heights, away from the boundaries (where the definition needs the tolerance).
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const double res = 0.02 + 0.2 * u(rng), floor = -2.0 + 4.0 * u(rng);
    const double step = 0.3 * u(rng), height = step + 0.01 + 1.5 * u(rng);
    const double a = (floor + step) / res, b = (floor + height) / res;
    if (std::abs(a - std::round(a)) < 1e-6 || std::abs(b - std::round(b)) < 1e-6) continue;
    int first = static_cast<int>(std::floor(a)) - 3;
    while (!((first + 1) * res > floor + step)) ++first;
    int last = static_cast<int>(std::floor(b)) + 3;
    while (last * res > floor + height) --last;
    EXPECT_EQ(bandLayers(floor, step, height, res), (Band{first, last})) << floor << " " << step << " " << height;
    ++checked;
  }
  EXPECT_GT(checked, 1900);
}

// The ground map classifies with those layers: with the floor surface at 0 m, an occupied voxel in
// layer 0 (below the step) leaves its column drivable, one in layer 6 (touching the robot's top at
// 0.6 m) is an obstacle, one in layer 7 an overhang the robot passes under. Guards: the map and
// bandLayers disagreeing on the band.
TEST(BandLayers, GroundMapUsesThem) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, -1), Index3(9, 9, -1), VoxelState::kOccupied);
  s.fillBox(Index3(0, 0, 0), Index3(9, 9, 9), VoxelState::kFree);
  s.setState(Index3(2, 5, 0), VoxelState::kOccupied);
  s.setState(Index3(4, 5, 6), VoxelState::kOccupied);
  s.setState(Index3(6, 5, 7), VoxelState::kOccupied);
  s.refreshExposed();
  GroundMapParams p;
  p.estimate_floor = false;
  p.floor_z_m = 0.0;
  p.step_height_m = 0.1;
  p.robot_height_m = 0.6;
  p.seen_floor_traversable = false;
  const GroundMap g(s, p);
  // The columns x = 2, 4, 6 and 8 of row y = 5.
  const std::vector<GroundCell> want{GroundCell::kTraversable, GroundCell::kObstacle, GroundCell::kTraversable,
                                     GroundCell::kTraversable};
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2i c = g.cellOf(0.25 + 0.2 * k, 0.55);
    EXPECT_EQ(g.cell(c.x(), c.y()), want[static_cast<std::size_t>(k)]) << "x = " << 2 + 2 * k;
  }
}

}  // namespace
}  // namespace surfront
