// The drop-in castRay and computeRayKeys against OctoMap's own, on hand-made scenes with known answers
// and on the real maps.

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <stdexcept>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <tbb/blocked_range.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/map/octomap_io.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/visibility/embree_ray_caster.h>
#include <surfront/visibility/exact_ray_caster.h>
#include <surfront/visibility/visibility.h>
#include "test_utils.h"

namespace surfront {
namespace {

using octomap::point3d;

using test::QuietStderr;

struct Cast {
  bool hit = false;
  point3d end{0, 0, 0};
  bool operator==(const Cast& o) const {
    return hit == o.hit && end.x() == o.end.x() && end.y() == o.end.y() && end.z() == o.end.z();
  }
};

std::string str(const point3d& p) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "(%.9g, %.9g, %.9g)", p.x(), p.y(), p.z());
  return buf;
}

Cast octomapCast(const octomap::OcTree& tree, const point3d& o, const point3d& d, bool ignore,
                 double range, point3d end0 = point3d(0, 0, 0)) {
  Cast c;
  c.end = end0;
  c.hit = tree.castRay(o, d, c.end, ignore, range);
  return c;
}

Cast exactCast(const ExactRayCaster& caster, const point3d& o, const point3d& d, bool ignore,
               double range, point3d end0 = point3d(0, 0, 0)) {
  Cast c;
  c.end = end0;
  c.hit = caster.castRay(o, d, c.end, ignore, range);
  return c;
}

// A 0.1 m scene: free box [-20, 20)^3 voxels, an occupied wall at voxel x = 10, an occupied cube
// [-6, -4]^3, an unknown hole at voxel (0, 5, 0), everything outside the box unknown.
struct Scene {
  static constexpr double kRes = 0.1;
  VoxelStore store{kRes};
  std::unique_ptr<octomap::OcTree> tree;
  Scene() {
    store.fillBox(Index3::Constant(-20), Index3::Constant(19), VoxelState::kFree);
    store.fillBox(Index3(10, -20, -20), Index3(10, 19, 19), VoxelState::kOccupied);
    store.fillBox(Index3::Constant(-6), Index3::Constant(-4), VoxelState::kOccupied);
    store.setState(Index3(0, 5, 0), VoxelState::kUnknown);
    store.refreshExposed();
    tree = toOctree(store);
  }
};

// The exact back end equals OctoMap on one ray, both ignore modes, and with the given end input.
void expectSameAsOctomap(const Scene& s, const ExactRayCaster& c, const point3d& o, const point3d& d,
                         double range) {
  for (bool ignore : {false, true}) {
    const point3d end0(7, 7, 7);
    const Cast want = octomapCast(*s.tree, o, d, ignore, range, end0);
    const Cast got = exactCast(c, o, d, ignore, range, end0);
    EXPECT_EQ(got.hit, want.hit) << "origin " << str(o) << " dir " << str(d) << " ignore " << ignore
                                 << " range " << range;
    EXPECT_TRUE(got == want) << "origin " << str(o) << " dir " << str(d) << " ignore " << ignore
                             << " range " << range << ": end " << str(got.end) << " vs OctoMap "
                             << str(want.end);
  }
}

TEST(ExactRayCast, HitsWallAndReturnsCellCentre) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end;
  ASSERT_TRUE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), end));
  EXPECT_FLOAT_EQ(end.x(), 1.05f);
  EXPECT_FLOAT_EQ(end.y(), 0.05f);
  EXPECT_FLOAT_EQ(end.z(), 0.05f);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), -1);
  // Out of range: the wall's centre is 1.0 m away, so 0.99 stops one cell short, 1.0 reaches it.
  EXPECT_FALSE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), end, false, 0.95));
  EXPECT_TRUE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), end, false, 1.0));
  for (double r : {0.95, 0.99, 1.0, 1.01}) {
    expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), r);
  }
}

TEST(ExactRayCast, OriginCellCounts) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end(9, 9, 9);
  // Inside the occupied cube: a hit at once, for any direction, the zero direction included.
  EXPECT_TRUE(c.castRay(point3d(-0.47f, -0.52f, -0.43f), point3d(0, 0, 0), end));
  EXPECT_FLOAT_EQ(end.x(), -0.45f);
  // Inside the unknown hole: stops there unless unknown cells are ignored.
  EXPECT_FALSE(c.castRay(point3d(0.02f, 0.51f, 0.03f), point3d(1, 0, 0), end));
  EXPECT_FLOAT_EQ(end.y(), 0.55f);
  EXPECT_TRUE(c.castRay(point3d(0.02f, 0.51f, 0.03f), point3d(1, 0, 0), end, true));
  EXPECT_FLOAT_EQ(end.x(), 1.05f);
  for (const point3d& o : {point3d(-0.47f, -0.52f, -0.43f), point3d(0.02f, 0.51f, 0.03f)}) {
    for (const point3d& d : {point3d(0, 0, 0), point3d(1, 0, 0), point3d(-1, 2, 0.5f)}) {
      QuietStderr quiet;
      expectSameAsOctomap(s, c, o, d, -1);
    }
  }
}

TEST(ExactRayCast, ZeroDirectionLeavesEndUnchanged) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end(9, 9, 9);
  QuietStderr quiet;  // OctoMap reports the zero direction on stderr
  EXPECT_FALSE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 0), end));
  EXPECT_EQ(end.x(), 9.0f);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 0), -1);
  // A direction whose squared norm overflows float normalises to zero in OctoMap too.
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(3e19f, 3e19f, 0), -1);
  // One whose squared norm underflows keeps its raw components.
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(1e-30f, 2e-30f, 0), -1);
}

TEST(ExactRayCast, OriginOutsideKeyRangeReturnsFalse) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end(9, 9, 9);
  const float far = static_cast<float>(40000 * Scene::kRes);
  EXPECT_FALSE(c.castRay(point3d(far, 0, 0), point3d(-1, 0, 0), end, true));
  EXPECT_EQ(end.x(), 9.0f);
  {
    QuietStderr quiet;
    expectSameAsOctomap(s, c, point3d(far, 0, 0), point3d(-1, 0, 0), -1);
    expectSameAsOctomap(s, c, point3d(0, -far, 0), point3d(0, 1, 0), 5.0);
  }
}

TEST(ExactRayCast, NonFiniteArgumentsThrow) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_THROW((void)c.castRay(point3d(nan, 0, 0), point3d(1, 0, 0), end), ParameterError);
  EXPECT_THROW((void)c.castRay(point3d(0, 0, 0), point3d(0, nan, 0), end), ParameterError);
  EXPECT_THROW((void)c.castRay(point3d(inf, 0, 0), point3d(1, 0, 0), end), ParameterError);
  EXPECT_THROW((void)c.castRay(point3d(0, 0, 0), point3d(0, 0, -inf), end), ParameterError);
  // A NaN range is "not set", as in OctoMap.
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), nan);
  // Batches: one bad component anywhere in the batch (the check is one pass without branches).
  for (int component = 0; component < 6; ++component) {
    for (const float bad : {nan, inf, -inf}) {
      std::vector<RayQuery> q(100);
      Eigen::Vector3f& v = component < 3 ? q[57].origin : q[57].direction;
      v[component % 3] = bad;
      EXPECT_THROW((void)c.castRays(q, true), ParameterError) << component << " " << bad;
    }
  }
  // Large finite values are not mistaken for infinities.
  std::vector<RayQuery> big(3);
  big[1].origin = Eigen::Vector3f(3e38f, -3e38f, 1.0f);
  big[1].direction = Eigen::Vector3f(-3e38f, 3e38f, 3e38f);
  EXPECT_NO_THROW((void)c.castRays(big, true));
}

TEST(ExactRayCast, LeavingTheMap) {
  Scene s;
  ExactRayCaster c(s.store);
  point3d end;
  // Stops at the first unknown cell outside the free box.
  EXPECT_FALSE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 1), end));
  EXPECT_FLOAT_EQ(end.z(), 2.05f);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 1), 10.0);
  QuietStderr quiet;
  // Ignoring unknown cells, an unlimited ray runs to the edge of the key range.
  EXPECT_FALSE(c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 1), end, true));
  EXPECT_FLOAT_EQ(end.z(), static_cast<float>((32767 + 0.5) * Scene::kRes));
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(0, 0, 1), -1);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(-0.3f, 0.2f, 1), -1);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(-1, -1, -1), -1);
  // An infinite range is no range, in OctoMap too.
  const double inf = std::numeric_limits<double>::infinity();
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(-0.3f, 0.2f, 1), inf);
  expectSameAsOctomap(s, c, point3d(0.05f, 0.05f, 0.05f), point3d(1, 0.1f, 0), inf);
}

// The Embree back end on the hand-made scene: the wall's cell, a miss to the key range's edge with
// an unlimited and an infinite range (the same end), and its refusal of Unknown-stopping queries.
TEST(EmbreeRayCast, HandMadeSceneAndInfiniteRange) {
  Scene s;
  const Visibility vis(s.store);
  const EmbreeRayCaster embree(s.store, vis);
  const ExactRayCaster exact(s.store);
  const point3d o(0.05f, 0.05f, 0.05f);
  point3d end;
  ASSERT_TRUE(embree.castRay(o, point3d(1, 0.1f, 0), end, true, -1.0));
  point3d exact_end;
  ASSERT_TRUE(exact.castRay(o, point3d(1, 0.1f, 0), exact_end, true, -1.0));
  EXPECT_EQ(end, exact_end);
  EXPECT_FLOAT_EQ(end.x(), 1.05f);
  const double inf = std::numeric_limits<double>::infinity();
  for (const point3d& d : {point3d(0, 0, 1), point3d(-0.3f, 0.2f, 1), point3d(0, -1, 0)}) {
    point3d unlimited;
    point3d infinite;
    EXPECT_FALSE(embree.castRay(o, d, unlimited, true, -1.0)) << str(d);
    EXPECT_FALSE(embree.castRay(o, d, infinite, true, inf)) << str(d);
    EXPECT_EQ(unlimited, infinite) << str(d);
  }
  // Along +z the ray leaves the key range in the column of its origin.
  EXPECT_FALSE(embree.castRay(o, point3d(0, 0, 1), end, true, inf));
  EXPECT_EQ(end, point3d(0.05f, 0.05f, static_cast<float>((32767 + 0.5) * Scene::kRes)));
  EXPECT_THROW((void)embree.castRay(o, point3d(1, 0, 0), end, false, -1.0), ParameterError);
}

// Rays through voxel corners and edges, along faces, starting on faces: the ties OctoMap resolves by
// its comparison order. The exact back end must resolve them identically.
TEST(ExactRayCast, GrazingEdgesCornersAndFaces) {
  Scene s;
  ExactRayCaster c(s.store);
  const float r = static_cast<float>(Scene::kRes);
  std::vector<point3d> origins;
  for (float fx : {0.0f, 0.5f, 1.0f}) {
    for (float fy : {0.0f, 0.5f}) {
      for (float fz : {0.0f, 0.5f}) origins.emplace_back(fx * r, fy * r, fz * r);
    }
  }
  origins.emplace_back(-0.7f, -0.7f, -0.7f);  // exactly on the cube's corner plane
  origins.emplace_back(-0.3f, -0.3f, -0.3f);  // the cube's far corner
  origins.emplace_back(0.9f, 0.2f, 0.0f);     // on the wall's entry face
  origins.emplace_back(1.0f, 0.2f, 0.0f);     // on the wall's exit face plane
  std::vector<point3d> dirs;
  for (int x = -1; x <= 1; ++x) {
    for (int y = -1; y <= 1; ++y) {
      for (int z = -1; z <= 1; ++z) {
        if (x || y || z) dirs.emplace_back(x, y, z);
      }
    }
  }
  dirs.emplace_back(1, 2, 0);
  dirs.emplace_back(2, 1, 1);
  dirs.emplace_back(-1, -1, -2);
  QuietStderr quiet;  // unlimited ignore-unknown rays reach the key range's edge
  for (const point3d& o : origins) {
    for (const point3d& d : dirs) {
      for (double range : {-1.0, 0.3, 1.5}) expectSameAsOctomap(s, c, o, d, range);
    }
  }
  // Through the occupied cube's edge and corner from outside: corner (-0.3, -0.3, -0.3).
  expectSameAsOctomap(s, c, point3d(0, 0, 0), point3d(-1, -1, -1), -1);
  expectSameAsOctomap(s, c, point3d(0.05f, 0, 0), point3d(-1, -1, -1), -1);
  expectSameAsOctomap(s, c, point3d(-0.3f, 0.2f, -0.5f), point3d(0, -1, 0), -1);  // along a face
  expectSameAsOctomap(s, c, point3d(-0.3f, -0.3f, 0.2f), point3d(0, 0, -1), -1);  // along an edge
}

TEST(ComputeRayKeys, MatchesOctomap) {
  Scene s;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  std::uniform_int_distribution<int> lattice(-20, 20);
  octomap::KeyRay want;
  octomap::KeyRay got;
  auto check = [&](const point3d& a, const point3d& b) {
    const bool w = s.tree->computeRayKeys(a, b, want);
    const bool g = computeRayKeys(a, b, Scene::kRes, got);
    ASSERT_EQ(g, w) << str(a) << " -> " << str(b);
    ASSERT_EQ(got.size(), want.size()) << str(a) << " -> " << str(b);
    auto wi = want.begin();
    for (auto gi = got.begin(); gi != got.end(); ++gi, ++wi) {
      ASSERT_TRUE(*gi == *wi) << str(a) << " -> " << str(b);
    }
  };
  for (int i = 0; i < 20000; ++i) check(point3d(u(rng), u(rng), u(rng)), point3d(u(rng), u(rng), u(rng)));
  // Ends on cell faces, edges and corners.
  const float h = static_cast<float>(Scene::kRes / 2);
  for (int i = 0; i < 20000; ++i) {
    check(point3d(lattice(rng) * h, lattice(rng) * h, lattice(rng) * h),
          point3d(lattice(rng) * h, lattice(rng) * h, lattice(rng) * h));
  }
  check(point3d(0.05f, 0.05f, 0.05f), point3d(0.05f, 0.05f, 0.05f));  // zero length
  check(point3d(0.05f, 0.05f, 0.05f), point3d(0.06f, 0.07f, 0.08f));  // same cell
  {
    QuietStderr quiet;
    check(point3d(0, 0, 0), point3d(5000, 0, 0));  // end outside the key range
  }
  std::vector<Index3> cells;
  EXPECT_TRUE(computeRayKeys(Eigen::Vector3f(0.05f, 0.05f, 0.05f), Eigen::Vector3f(0.35f, 0.05f, 0.05f),
                             Scene::kRes, &cells));
  ASSERT_EQ(cells.size(), 3u);
  EXPECT_EQ(cells[2], Index3(2, 0, 0));
  // More cells than a KeyRay holds: a clear error instead of OctoMap's overrun.
  EXPECT_THROW((void)computeRayKeys(point3d(-30, -30, 0), point3d(30, 30, 0), 0.001, got),
               ParameterError);
}

// --- Real maps --------------------------------------------------------------------------------------

struct RayCase {
  point3d origin;
  point3d direction;
  double range;
  bool ignore;
  bool lattice;  // origin on cell faces/edges/corners, axis or diagonal direction
};

// Random points in random free voxels (rejection over blocks, no list of all free voxels).
class FreeSampler {
 public:
  explicit FreeSampler(const VoxelStore& store) : store_(store) {
    for (std::size_t s = 0; s < store.blockCount(); ++s) {
      const VoxelBlock& b = store.block(s);
      BlockMask free = b.known;
      for (int w = 0; w < kMaskWords; ++w) free.words[w] &= ~b.occupied.words[w];
      if (free.any()) slots_.push_back(s);
    }
  }
  template <class Rng>
  Index3 freeVoxel(Rng& rng) const {
    std::uniform_int_distribution<std::size_t> pick(0, slots_.size() - 1);
    std::uniform_int_distribution<int> local(0, kBlockVoxels - 1);
    for (;;) {
      const VoxelBlock& b = store_.block(slots_[pick(rng)]);
      for (int k = 0; k < 64; ++k) {
        const int l = local(rng);
        if (b.state(l) == VoxelState::kFree) return b.voxelIndex(l);
      }
    }
  }

 private:
  const VoxelStore& store_;
  std::vector<std::size_t> slots_;
};

// The mix of rays: mostly short rays from free space (the information-gain workload), long rays
// with and without a range, rays from unknown space and from surfaces, and lattice-aligned rays
// (origins on cell faces, edges and corners; axis and diagonal directions) that provoke ties.
std::vector<RayCase> makeRays(const VoxelStore& store, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  FreeSampler free(store);
  Index3 lo;
  Index3 hi;
  (void)store.knownBounds(&lo, &hi);
  const double res = store.resolution();
  const auto& exposed = store.exposedVoxels();
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  std::uniform_int_distribution<int> half(0, 2);
  std::vector<RayCase> rays;
  rays.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double kind = u01(rng);
    Index3 v;
    if (kind < 0.75) {
      v = free.freeVoxel(rng);
    } else if (kind < 0.85 && !exposed.empty()) {
      v = exposed[std::uniform_int_distribution<std::size_t>(0, exposed.size() - 1)(rng)];
    } else {
      for (int a = 0; a < 3; ++a) v[a] = std::uniform_int_distribution<int>(lo[a], hi[a])(rng);
    }
    RayCase r;
    const bool lattice = u01(rng) < 0.08;
    r.lattice = lattice;
    for (int a = 0; a < 3; ++a) {
      const double f = lattice ? 0.5 * half(rng) : u01(rng);
      r.origin(a) = static_cast<float>((v[a] + f) * res);
    }
    if (lattice) {
      std::uniform_int_distribution<int> comp(-1, 1);
      do {
        r.direction = point3d(static_cast<float>(comp(rng)), static_cast<float>(comp(rng)),
                              static_cast<float>(comp(rng)));
      } while (r.direction.norm() == 0.0);
      if (u01(rng) < 0.5) r.direction(half(rng)) *= 2.0f;
    } else {
      r.direction = point3d(gauss(rng), gauss(rng), gauss(rng));
    }
    r.ignore = u01(rng) < 0.5;
    const double len = u01(rng);
    if (len < 0.85) {
      r.range = 0.1 + 3.4 * u01(rng);  // information-gain rays: within the sensor's 3.5 m
    } else if (len < 0.97 || !r.ignore) {
      r.range = 3.5 + 16.5 * u01(rng);
    } else {
      r.range = -1.0;  // unlimited, stops at the first unknown cell
      r.ignore = false;
    }
    rays.push_back(r);
  }
  return rays;
}

// Classifies why two traversals could legitimately differ on a ray: an exact float tie between two
// axes' crossing distances, or a cell centre exactly at maxRange. Returns "" when there is no tie
// before the cell `stop`.
std::string tieKind(const RayCase& r, double res, const Index3& stop) {
  const Eigen::Vector3f o = toEigen(r.origin);
  const Eigen::Vector3f d = octomapNormalized(toEigen(r.direction));
  Index3 start;
  if (!octomapIndexChecked(o, res, &start)) return "";
  detail::OctomapDda dda;
  dda.init<false>(start, o, d, res);
  const double range_sq = r.range * r.range;
  for (int steps = 0; steps < 3 * 65536 && dda.moving(); ++steps) {
    const detail::DdaRegisters<double, int>& regs = dda.registers();
    const double t[3] = {regs.tx, regs.ty, regs.tz};
    const double lo = std::min({t[0], t[1], t[2]});
    int close = 0;
    for (int a = 0; a < 3; ++a) close += std::abs(t[a] - lo) <= 1e-6 * res;
    if (close >= 2) return close == 3 ? "corner tie" : "edge tie";
    if (dda.cell() == stop) return "";
    const detail::DdaChoice<double> step = dda.choose();
    if (dda.stepLeavesKeyRange(step)) return "";
    dda.advance(step);
    if (r.range > 0) {
      const Eigen::Vector3f c = octomapCentre(dda.cell(), res);
      double dsq = 0;
      for (int j = 0; j < 3; ++j) dsq += (c[j] - o[j]) * (c[j] - o[j]);
      if (std::abs(dsq - range_sq) <= 1e-6 * res * res) return "range tie";
    }
  }
  return "";
}

Index3 cellOf(const point3d& p, double res) {
  Index3 c = Index3::Zero();
  (void)octomapIndexChecked(toEigen(p), res, &c);
  return c;
}

class RealMapRayCast : public ::testing::TestWithParam<std::string> {};

TEST_P(RealMapRayCast, ExactAgreesWithOctomapAndEmbreeAlmost) {
  SURFRONT_SKIP_UNSELECTED_MAP(GetParam());
  SURFRONT_DATA_OR_SKIP(path, "maps/" + GetParam());
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const std::unique_ptr<octomap::AbstractOccupancyOcTree> abstract = readOctree(path);
  const auto* tree = dynamic_cast<const octomap::OcTree*>(abstract.get());
  ASSERT_NE(tree, nullptr);
  const VoxelStore store = fromOctree(*tree);
  const double res = store.resolution();
  const std::vector<RayCase> rays = makeRays(store, test::realMapRayCount(1'000'000), 20240613);
  const auto t1 = Clock::now();

  // OctoMap's castRay is const and only reads the tree (search, keyToCoord), so it runs in parallel.
  std::vector<Cast> want(rays.size());
  parallelFor(tbb::blocked_range<std::size_t>(0, rays.size(), 512),
              [&](const tbb::blocked_range<std::size_t>& b) {
                for (std::size_t i = b.begin(); i != b.end(); ++i) {
                  const RayCase& r = rays[i];
                  want[i] = octomapCast(*tree, r.origin, r.direction, r.ignore, r.range);
                }
              });
  const auto t2 = Clock::now();

  ExactRayCaster exact(store);
  std::vector<RayQuery> queries(rays.size());
  for (std::size_t i = 0; i < rays.size(); ++i) {
    queries[i] = {toEigen(rays[i].origin), toEigen(rays[i].direction), rays[i].range};
  }
  // castRays takes one ignore flag per batch.
  std::vector<RayQuery> by_flag[2];
  std::vector<std::size_t> flag_index[2];
  for (std::size_t i = 0; i < rays.size(); ++i) {
    by_flag[rays[i].ignore].push_back(queries[i]);
    flag_index[rays[i].ignore].push_back(i);
  }
  std::vector<RayAnswer> got(rays.size());
  for (int f = 0; f < 2; ++f) {
    const std::vector<RayAnswer> a = exact.castRays(by_flag[f], f == 1);
    for (std::size_t k = 0; k < a.size(); ++k) got[flag_index[f][k]] = a[k];
  }
  const auto t3 = Clock::now();

  std::size_t exact_mismatch = 0;
  std::map<std::string, std::size_t> tie_classes;
  for (std::size_t i = 0; i < rays.size(); ++i) {
    const RayAnswer& a = got[i];
    if (a.hit == want[i].hit && toPoint3d(a.end) == want[i].end) continue;
    const std::string tie = tieKind(rays[i], res, cellOf(want[i].end, res));
    if (tie.empty()) {
      ++exact_mismatch;
      if (exact_mismatch <= 5) {
        ADD_FAILURE() << GetParam() << " ray " << i << " origin " << str(rays[i].origin) << " dir "
                      << str(rays[i].direction) << " range " << rays[i].range << " ignore "
                      << rays[i].ignore << ": exact " << a.hit << " " << str(toPoint3d(a.end))
                      << ", OctoMap " << want[i].hit << " " << str(want[i].end);
      }
    } else {
      ++tie_classes[tie];
    }
  }
  EXPECT_EQ(exact_mismatch, 0u);

  // Embree answers the occupancy queries (ignoreUnknownCells = true).
  Visibility vis(store);
  EmbreeRayCaster embree(store, vis);
  const std::vector<RayQuery>& occ = by_flag[1];
  const std::vector<std::size_t>& occ_index = flag_index[1];
  const auto t4 = Clock::now();
  const std::vector<RayAnswer> em = embree.castRays(occ, true);
  const auto t5 = Clock::now();
  std::size_t agree_by[2] = {0, 0};
  std::size_t total[2] = {0, 0};
  std::map<std::string, std::size_t> classes;
  for (std::size_t k = 0; k < occ.size(); ++k) {
    const std::size_t i = occ_index[k];
    const Cast& w = want[i];
    ++total[rays[i].lattice];
    if (em[k].hit == w.hit && (!w.hit || toPoint3d(em[k].end) == w.end)) {
      ++agree_by[rays[i].lattice];
      continue;
    }
    // Classify by where the two answers part: a tie along the exact path (the ray passes within
    // 1e-6 voxel of an edge or corner), else by how close the ray passes to the nearest voxel edge
    // of the cell either answer hit.
    std::string cls = tieKind(rays[i], res, cellOf(w.end, res));
    if (cls.empty()) {
      const Eigen::Vector3f o = toEigen(rays[i].origin);
      const Eigen::Vector3f d = toEigen(rays[i].direction).normalized();
      const Index3 cell = em[k].hit ? cellOf(toPoint3d(em[k].end), res) : cellOf(w.end, res);
      // Distance, in voxels, from the line to the cell's edges: the two smallest per-axis
      // distances to the cell's boundary planes at the closest approach to its centre.
      const Eigen::Vector3f c = octomapCentre(cell, res);
      const float t = (c - o).dot(d);
      const Eigen::Vector3f p = o + t * d;
      std::array<float, 3> gap;
      for (int a = 0; a < 3; ++a) {
        gap[a] = std::abs(std::abs(p[a] - c[a]) - static_cast<float>(res / 2)) /
                 static_cast<float>(res);
      }
      std::sort(gap.begin(), gap.end());
      if (gap[1] < 0.05f) {
        cls = "corner/edge (within 0.05 voxel)";
      } else if (gap[0] < 0.05f) {
        cls = "grazing a face";
      } else if (w.hit != em[k].hit && rays[i].range > 0) {
        cls = "at max range";
      } else {
        cls = "other";
      }
    }
    ++classes[std::string(rays[i].lattice ? "lattice " : "random ") + cls +
              (em[k].hit ? " (embree hit)" : " (embree miss)")];
  }
  const std::size_t agree = agree_by[0] + agree_by[1];
  const double rate = occ.empty() ? 1.0 : static_cast<double>(agree) / occ.size();
  const double random_rate = total[0] == 0 ? 1.0 : static_cast<double>(agree_by[0]) / total[0];
  const double s_octo = std::chrono::duration<double>(t2 - t1).count();
  const double s_exact = std::chrono::duration<double>(t3 - t2).count();
  const double s_embree = std::chrono::duration<double>(t5 - t4).count();
  std::printf("[%s] %zu rays: exact vs OctoMap %zu mismatches", GetParam().c_str(), rays.size(),
              exact_mismatch);
  for (const auto& [k, v] : tie_classes) std::printf(", %zu %s", v, k.c_str());
  std::printf("\n[%s] Embree agrees on %zu / %zu occupancy rays (%.4f%%): random rays %zu / %zu "
              "(%.4f%%), lattice rays %zu / %zu",
              GetParam().c_str(), agree, occ.size(), 100.0 * rate, agree_by[0], total[0],
              100.0 * random_rate, agree_by[1], total[1]);
  for (const auto& [k, v] : classes) std::printf("; %zu %s", v, k.c_str());
  std::printf("\n[%s] load+rays %.2fs, OctoMap %.2fs, exact (2 passes) %.2fs, embree %.3fs\n",
              GetParam().c_str(), std::chrono::duration<double>(t1 - t0).count(), s_octo, s_exact,
              s_embree);
  // Random rays meet an exact edge or corner tie with probability ~1e-6: Embree must agree on them.
  // Lattice rays are built to run through edges and along faces, where Embree and the DDA resolve
  // exact ties differently; they are held to a looser bound and their classes printed above.
  EXPECT_GE(random_rate, 0.999);
  EXPECT_GE(rate, 0.99);
}

INSTANTIATE_TEST_SUITE_P(Maps, RealMapRayCast, ::testing::ValuesIn(test::realMapNames()),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           std::string n = p.param.substr(0, p.param.find('.'));
                           for (char& ch : n) {
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           }
                           return n;
                         });

// castRay spelt out on traverseCastRay, cell by cell through VoxelStore::state: the reference that
// ExactRayCaster's block-wise traversal restructures.
Cast referenceCast(const VoxelStore& store, const point3d& o, const point3d& d, bool ignore,
                   double range) {
  bool hit = false;
  const TraversalResult r =
      traverseCastRay(toEigen(o), toEigen(d), store.resolution(), range, [&](const Index3& v) {
        const VoxelState s = store.state(v);
        if (s == VoxelState::kOccupied) {
          hit = true;
          return false;
        }
        return s == VoxelState::kFree || ignore;
      });
  Cast c;
  if (r.stop == TraversalStop::kOriginOutside || r.stop == TraversalStop::kZeroDirection) return c;
  c.hit = hit;
  c.end = toPoint3d(octomapCentre(r.last, store.resolution()));
  return c;
}

// Every ray against the cell-by-cell reference: one castRay at a time, and in castRays batches
// (one per ignore flag) both through the AVX-512 lanes, where this CPU has them, and the scalar loop.
void expectSameAsReference(const VoxelStore& store, const std::vector<RayCase>& rays,
                           const std::string& what) {
  const ExactRayCaster caster(store);
  std::vector<Cast> want(rays.size());
  std::size_t mismatches = 0;
  auto expectSame = [&](std::size_t i, const Cast& got, const char* how) {
    if (got == want[i]) return;
    const RayCase& r = rays[i];
    if (++mismatches <= 5) {
      ADD_FAILURE() << what << ", " << how << ": origin " << str(r.origin) << " dir "
                    << str(r.direction) << " range " << r.range << " ignore " << r.ignore << ": "
                    << got.hit << " " << str(got.end) << ", reference " << want[i].hit << " "
                    << str(want[i].end);
    }
  };
  for (std::size_t i = 0; i < rays.size(); ++i) {
    const RayCase& r = rays[i];
    want[i] = referenceCast(store, r.origin, r.direction, r.ignore, r.range);
    expectSame(i, exactCast(caster, r.origin, r.direction, r.ignore, r.range), "castRay");
  }
  for (const RayLanes lanes : {RayLanes::kAutomatic, RayLanes::kScalar}) {
    const ExactRayCaster batch(store, lanes);
    const char* how = batch.usesLanes() ? "castRays in lanes" : "castRays, scalar loop";
    for (const bool ignore : {false, true}) {
      std::vector<RayQuery> q;
      std::vector<std::size_t> index;
      for (std::size_t i = 0; i < rays.size(); ++i) {
        if (rays[i].ignore != ignore) continue;
        q.push_back({toEigen(rays[i].origin), toEigen(rays[i].direction), rays[i].range});
        index.push_back(i);
      }
      const std::vector<RayAnswer> a = batch.castRays(q, ignore);
      for (std::size_t k = 0; k < a.size(); ++k) {
        expectSame(index[k], Cast{a[k].hit, toPoint3d(a[k].end)}, how);
      }
    }
  }
  EXPECT_EQ(mismatches, 0u) << what;
}

// Blocks the ray crosses without a test per cell (all free, all unknown and ignored), blocks it
// tests cell by cell, the range test it skips far from max_range, and the key range it leaves only
// across block faces: each against the reference, ties included.
TEST(ExactRayCast, BlockTraversalEqualsCellByCellReference) {
  Scene s;
  // A block half known (unknown cells inside a known block) and a block of the free box made
  // partly unknown: both are tested cell by cell when unknown cells stop the ray.
  s.store.fillBox(Index3(24, 0, 0), Index3(27, 7, 7), VoxelState::kFree);
  s.store.setState(Index3(-12, 3, 2), VoxelState::kUnknown);
  // Occupied cells on block borders (local coordinate 0 or 7 along y and z), which a ray entering
  // from the open block beside them meets first: there the order of a tie at the crossing decides
  // whether the ray hits, the case skipBlock's tie rule for the other axes gets right.
  s.store.fillBox(Index3(-20, 8, -20), Index3(-13, 8, 19), VoxelState::kOccupied);
  s.store.fillBox(Index3(-12, -20, -9), Index3(-5, 19, -9), VoxelState::kOccupied);
  s.store.fillBox(Index3(0, -20, 15), Index3(7, -1, 16), VoxelState::kOccupied);
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::uniform_int_distribution<int> lattice(-60, 60);
  std::uniform_int_distribution<int> comp(-1, 1);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  std::vector<RayCase> rays;
  for (int i = 0; i < 40000; ++i) {
    RayCase r;
    const bool on_lattice = i % 4 == 0;
    for (int a = 0; a < 3; ++a) {
      r.origin(a) = on_lattice ? static_cast<float>(lattice(rng) * Scene::kRes / 2)
                               : static_cast<float>(u(rng));
      r.direction(a) = on_lattice ? static_cast<float>(comp(rng)) : gauss(rng);
    }
    r.ignore = i % 3 != 0;
    // Ranges that end within a cell of a block border and far from it; unlimited rays only where
    // unknown cells stop them (an unlimited ignore-unknown ray walks 65536 cells).
    r.range = (i % 5 == 0 && !r.ignore) ? -1.0 : 0.05 + 4.0 * std::abs(u(rng)) / 3.0;
    rays.push_back(r);
  }
  // To the key range's edge, along each axis and diagonally.
  for (const point3d& d : {point3d(1, 0, 0), point3d(0, -1, 0), point3d(0, 0, 1),
                           point3d(-1, 1, 1), point3d(0.3f, -0.2f, 1)}) {
    rays.push_back({point3d(0.05f, 0.05f, 0.05f), d, -1.0, true, false});
  }
  // Across the key range's edge within a range, from a few cells inside it (x, y and z at +-3276.8
  // m), and along it; ignoring Unknown cells these run in castRays' lanes, not unlimited ones.
  for (const float edge : {3276.45f, -3276.55f}) {
    const float s = edge > 0 ? 1.0f : -1.0f;
    for (const point3d& o : {point3d(edge, 0.05f, 0.05f), point3d(0.05f, edge, 0.05f),
                             point3d(0.05f, 0.05f, edge), point3d(edge, edge, edge)}) {
      for (const point3d& d : {point3d(s, 0, 0), point3d(0, s, 0), point3d(0, 0, s),
                               point3d(s, 0.3f * s, -0.2f), point3d(s, s, s), point3d(-s, 0, 0)}) {
        for (const double range : {0.2, 0.5, 3.0}) {
          rays.push_back({o, d, range, true, false});
          rays.push_back({o, d, range, false, false});
        }
      }
    }
  }
  // The caster finds blocks in a dense table of the blocks' box; one far block makes that box too
  // large, and it asks the store's hash map instead.
  ASSERT_TRUE(ExactRayCaster(s.store).denseBlockTable());
  expectSameAsReference(s.store, rays, "hand-made scene");
  s.store.setState(Index3(30000, 0, 0), VoxelState::kOccupied);
  ASSERT_FALSE(ExactRayCaster(s.store).denseBlockTable());
  expectSameAsReference(s.store, rays, "hand-made scene, blocks found by hash");
}

// Directions whose float squared norm is subnormal or underflows normalise to a length other than 1
// (up to about 1.22: OctoMap divides by the norm of the rounded squares), so the ray length is no
// distance and castRay's range test must run on every cell; huge ones overflow and normalise to zero.
// Against the reference, which tests every cell, and OctoMap, on the hand-made scene and on a store at
// an odd resolution.
TEST(ExactRayCast, TinyAndHugeDirectionsAndOddResolution) {
  Scene s;
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  std::vector<RayCase> rays;
  for (int i = 0; i < 20000; ++i) {
    RayCase r;
    static constexpr float kScales[] = {1.0f, 1e-19f, 3e-20f, 1e-22f, 5.6e-23f, 1e-30f, 1e-40f, 1e19f, 1e25f};
    const float scale = kScales[i % 9];
    for (int a = 0; a < 3; ++a) {
      r.origin(a) = static_cast<float>(u(rng));
      r.direction(a) = gauss(rng) * scale;
    }
    if (i % 7 == 0) r.direction(i % 3) *= 1e-12f;  // components of very different sizes
    r.ignore = i % 2 == 0;
    r.range = 0.05 + std::abs(u(rng)) * 2.0;
    r.lattice = false;
    rays.push_back(r);
  }
  // The case the review found: all cells free, OctoMap stops on the range at y = 4.95.
  rays.push_back({point3d(0.16335166f, -0.966964722f, 0.55221784f), point3d(-4.977e-35f, 5.606e-23f, 5.393e-31f),
                  1.8989614704318543, true, false});
  expectSameAsReference(s.store, rays, "tiny and huge directions");
  const ExactRayCaster c(s.store);
  QuietStderr quiet;  // OctoMap reports the directions that normalise to zero
  for (std::size_t i = 0; i < rays.size(); i += 97) {
    expectSameAsOctomap(s, c, rays[i].origin, rays[i].direction, rays[i].range);
  }
  expectSameAsOctomap(s, c, rays.back().origin, rays.back().direction, rays.back().range);

  VoxelStore odd(1.0 / 3.0);
  odd.fillBox(Index3::Constant(-12), Index3::Constant(11), VoxelState::kFree);
  odd.fillBox(Index3(3, -12, -12), Index3(3, 11, 11), VoxelState::kOccupied);
  odd.fillBox(Index3(-9, -9, -9), Index3(-7, -2, 8), VoxelState::kOccupied);
  odd.setState(Index3(0, 2, 0), VoxelState::kUnknown);
  std::vector<RayCase> odd_rays;
  std::uniform_real_distribution<double> w(-4.0, 4.0);
  for (int i = 0; i < 20000; ++i) {
    RayCase r;
    for (int a = 0; a < 3; ++a) {
      r.origin(a) = static_cast<float>(w(rng));
      r.direction(a) = gauss(rng);
    }
    r.ignore = i % 2 == 0;
    r.range = 0.1 + std::abs(w(rng)) * 2.0;
    r.lattice = false;
    odd_rays.push_back(r);
  }
  expectSameAsReference(odd, odd_rays, "resolution 1/3");
}

// The caster indexes the store's blocks when it is made: casting after an edit would read a stale
// index, so it throws, and a new caster sees the edit.
TEST(ExactRayCast, EditedStoreNeedsNewCaster) {
  Scene s;
  const point3d o(0.05f, 0.05f, 0.05f);
  const point3d d(-1, 0, 0);
  point3d end;
  const ExactRayCaster before(s.store);
  EXPECT_FALSE(before.castRay(o, d, end, true, 0.5));
  s.store.setState(Index3(-3, 0, 0), VoxelState::kOccupied);
  EXPECT_THROW((void)before.castRay(o, d, end, true, 0.5), std::logic_error);
  EXPECT_THROW((void)before.castRays(std::vector<RayQuery>(1), true), std::logic_error);
  const ExactRayCaster after(s.store);
  EXPECT_TRUE(after.castRay(o, d, end, true, 0.5));
  EXPECT_EQ(end, point3d(-0.25f, 0.05f, 0.05f));
}

// Rays along the 26 lattice directions from every cell centre and corner of block (1, 1, 1): their
// axes tie at every crossing (equal components). The origin's block is stepped cell by cell; the
// open blocks the rays enter next (e.g. (0, 1, 1), (1, 0, 1)) are jumped across by skipBlock, and the
// rays leave them with ties into occupied cells on the border planes of the blocks beyond. skipBlock
// must order those ties as the DDA does (one step too many on a lower axis makes the ray miss the
// border cell it enters first).
TEST(ExactRayCast, OpenBlockSkipOrdersTiesAtTheBlockExit) {
  VoxelStore store(0.1);
  store.fillBox(Index3::Constant(0), Index3::Constant(23), VoxelState::kFree);
  store.fillBox(Index3(0, 16, 0), Index3(23, 16, 23), VoxelState::kOccupied);  // block y 2, local 0
  store.fillBox(Index3(0, 0, 7), Index3(23, 15, 7), VoxelState::kOccupied);    // block z 0, local 7
  store.fillBox(Index3(16, 0, 8), Index3(16, 15, 23), VoxelState::kOccupied);  // block x 2, local 0
  std::vector<RayCase> rays;
  for (int x = 8; x < 16; ++x) {
    for (int y = 8; y < 16; ++y) {
      for (int z = 8; z < 16; ++z) {
        for (int d = 0; d < 27; ++d) {
          if (d == 13) continue;
          const point3d dir(static_cast<float>(d % 3 - 1), static_cast<float>(d / 3 % 3 - 1),
                            static_cast<float>(d / 9 - 1));
          for (const float offset : {0.5f, 0.0f}) {
            const point3d o(static_cast<float>((x + offset) * 0.1), static_cast<float>((y + offset) * 0.1),
                            static_cast<float>((z + offset) * 0.1));
            rays.push_back({o, dir, 2.0, true, true});
            rays.push_back({o, dir, 1.5, false, true});
          }
        }
      }
    }
  }
  expectSameAsReference(store, rays, "lattice rays from an open block");
}

TEST(ExactRayCast, BlockTraversalEqualsReferenceOnRealMap) {
  SURFRONT_DATA_OR_SKIP(path, "maps/fr_078_tidyup.bt");
  const LoadedMap map = loadMap(path);
  expectSameAsReference(map.store, makeRays(map.store, 200'000, 99), "fr_078_tidyup");
}

// castRays' lanes take rays eight at a time and refill a lane when its ray ends: batches of every
// size up to two and a half lanes' worth, and batches where rays the lanes leave to the scalar loop (origin in
// an occupied or Unknown cell, no range, a range of more than 2048 cells, no direction) come between
// the lanes' rays, answer as the scalar loop.
TEST(ExactRayCast, LanesAnswerAsTheScalarLoopForEveryBatch) {
  Scene s;
  const ExactRayCaster lanes(s.store, RayLanes::kAutomatic);
  const ExactRayCaster scalar(s.store, RayLanes::kScalar);
  std::printf("castRays in AVX-512 lanes on this CPU: %s\n", lanes.usesLanes() ? "yes" : "no");
  EXPECT_EQ(lanes.usesLanes(), rayLanesAvailable(RayLanes::kAvx512));
  EXPECT_FALSE(scalar.usesLanes());
  if (rayLanesAvailable(RayLanes::kAvx512)) {
    EXPECT_TRUE(ExactRayCaster(s.store, RayLanes::kAvx512).usesLanes());
  } else {
    EXPECT_THROW(ExactRayCaster(s.store, RayLanes::kAvx512), ParameterError);
    GTEST_SKIP() << "this CPU has no AVX-512 (F, VL, DQ): castRays runs the scalar loop only";
  }
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  std::uniform_int_distribution<int> kind(0, 9);
  std::vector<RayQuery> q(3000);
  for (RayQuery& r : q) {
    r.origin = Eigen::Vector3f(u(rng), u(rng), u(rng));
    r.direction = Eigen::Vector3f(u(rng), u(rng), u(rng));
    r.max_range = u(rng) + 2.5;
    switch (kind(rng)) {
      case 0: r.origin = Eigen::Vector3f(-0.45f, -0.55f, -0.45f); break;  // occupied
      case 1: r.origin = Eigen::Vector3f(0.05f, 0.55f, 0.05f); break;     // Unknown
      case 2: r.max_range = -1.0; break;
      case 3: r.max_range = 2049 * Scene::kRes; break;
      case 4: r.direction = Eigen::Vector3f::Zero(); break;
      default: break;
    }
  }
  QuietStderr quiet;  // unlimited rays that ignore Unknown reach the key range's edge
  for (const bool ignore : {false, true}) {
    for (std::size_t n = 0; n <= 20; ++n) {
      const std::span<const RayQuery> part(q.data(), n);
      const std::vector<RayAnswer> a = lanes.castRays(part, ignore);
      const std::vector<RayAnswer> b = scalar.castRays(part, ignore);
      ASSERT_EQ(a.size(), n);
      for (std::size_t i = 0; i < n; ++i) {
        EXPECT_EQ(a[i].hit, b[i].hit) << n << " rays, ray " << i << " ignore " << ignore;
        EXPECT_EQ(a[i].end, b[i].end) << n << " rays, ray " << i << " ignore " << ignore;
      }
    }
    const std::vector<RayAnswer> a = lanes.castRays(q, ignore);
    const std::vector<RayAnswer> b = scalar.castRays(q, ignore);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < q.size(); ++i) differ += a[i].hit != b[i].hit || a[i].end != b[i].end;
    EXPECT_EQ(differ, 0u) << "ignore " << ignore;
  }
}

TEST(ExactRayCast, BatchEqualsSingleAndThreadCountsAgree) {
  Scene s;
  ExactRayCaster c(s.store);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  std::vector<RayQuery> q(5000);
  for (std::size_t i = 0; i < q.size(); ++i) {
    RayQuery& r = q[i];
    // Every other stretch of rays in fans of 8 from one point (a batch shares their origin's
    // cell), with occupied and unknown origin cells among them; a zero with either sign.
    const bool fan = i / 1000 % 2 == 1 && i % 8 != 0;
    r.origin = fan ? q[i - 1].origin : Eigen::Vector3f(u(rng), u(rng), u(rng));
    if (i % 500 == 1) r.origin = Eigen::Vector3f(-0.45f, -0.55f, -0.45f);  // occupied
    if (i % 500 == 2) r.origin = Eigen::Vector3f(0.05f, 0.55f, 0.05f);     // Unknown
    if (i % 500 == 3) r.origin.x() = -0.0f;
    if (i % 500 == 4) r.origin.x() = 0.0f;
    r.direction = Eigen::Vector3f(u(rng), u(rng), u(rng));
    r.max_range = u(rng) + 1.0;
  }
  for (const bool ignore : {false, true}) {
    std::vector<RayAnswer> one;
    std::vector<RayAnswer> two;
    tbb::task_arena(1).execute([&] { one = c.castRays(q, ignore); });
    tbb::task_arena(2).execute([&] { two = c.castRays(q, ignore); });
    for (std::size_t i = 0; i < q.size(); ++i) {
      point3d end(0, 0, 0);
      const bool hit = c.castRay(toPoint3d(q[i].origin), toPoint3d(q[i].direction), end, ignore,
                                 q[i].max_range);
      ASSERT_EQ(one[i].hit, hit) << i << " " << ignore;
      ASSERT_EQ(toPoint3d(one[i].end), end) << i << " " << ignore;
      ASSERT_EQ(two[i].hit, hit) << i << " " << ignore;
      ASSERT_EQ(toPoint3d(two[i].end), end) << i << " " << ignore;
    }
  }
}

}  // namespace
}  // namespace surfront
