// castRays on rays read in place (RayBatchView, RayAnswerView) against castRays on the same rays
// packed into RayQuery and against castRay: float and double coordinates at several strides, a range
// for the batch and one per ray, one and two threads, the AVX-512 lanes and the scalar loop, the
// Embree back end, and the argument checks.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/embree_ray_caster.h>
#include <surfront/visibility/exact_ray_caster.h>
#include <surfront/visibility/visibility.h>
#include "test_utils.h"

namespace surfront {
namespace {

constexpr double kRes = 0.1;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// test_ray_cast's scene: free box [-20, 20)^3 voxels, an occupied wall at voxel x = 10, an occupied
// cube [-6, -4]^3, an unknown hole at voxel (0, 5, 0), everything outside the box unknown.
VoxelStore sceneStore() {
  VoxelStore store(kRes);
  store.fillBox(Index3::Constant(-20), Index3::Constant(19), VoxelState::kFree);
  store.fillBox(Index3(10, -20, -20), Index3(10, 19, 19), VoxelState::kOccupied);
  store.fillBox(Index3::Constant(-6), Index3::Constant(-4), VoxelState::kOccupied);
  store.setState(Index3(0, 5, 0), VoxelState::kUnknown);
  store.refreshExposed();
  return store;
}

// Rays in double, as a caller holds them; castRay sees them rounded to float.
struct Rays {
  std::vector<Eigen::Vector3d> origins;
  std::vector<Eigen::Vector3d> directions;
  std::vector<double> ranges;

  [[nodiscard]] std::size_t size() const { return origins.size(); }
  // The queries castRays on a view of these rays answers: each value rounded to float.
  [[nodiscard]] std::vector<RayQuery> queries(double scalar_range, bool per_ray) const {
    std::vector<RayQuery> q(size());
    for (std::size_t i = 0; i < size(); ++i) {
      q[i].origin = origins[i].cast<float>();
      q[i].direction = directions[i].cast<float>();
      q[i].max_range = per_ray ? ranges[i] : scalar_range;
    }
    return q;
  }
};

// Random rays around [lo, hi]^3 with the cases castRays' loops treat apart: origins in occupied and
// Unknown cells and outside the key range, runs of rays from one origin (which share its cell), no
// range, NaN and infinite ranges, ranges beyond the lanes' 2048 cells, zero directions and ones too
// short to normalise to length 1; coordinates that float does not hold exactly.
Rays makeRays(std::size_t n, std::uint64_t seed, double lo, double hi) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::uniform_real_distribution<double> range(0.05, 4.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_int_distribution<int> kind(0, 39);
  Rays r;
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Vector3d o(u(rng), u(rng), u(rng));
    Eigen::Vector3d d(gauss(rng), gauss(rng), gauss(rng));
    double m = range(rng);
    switch (kind(rng)) {
      case 0: o = Eigen::Vector3d(-0.45, -0.55, -0.45); break;        // occupied (the cube)
      case 1: o = Eigen::Vector3d(0.05, 0.55, 0.05); break;           // Unknown (the hole)
      case 2: o = Eigen::Vector3d(1e7, 0.0, 0.0); break;              // outside the key range
      case 3: m = -1.0; break;
      case 4: m = 0.0; break;
      case 5: m = kInf; break;
      case 6: m = kNan; break;                                         // no range, as in castRay
      case 7: m = 2049 * kRes; break;
      case 8: d = Eigen::Vector3d::Zero(); break;
      case 9: d *= 1e-25; break;
      default:
        if (i > 0 && kind(rng) < 12) o = r.origins.back();  // a fan from the previous origin
        break;
    }
    r.origins.push_back(o);
    r.directions.push_back(d);
    r.ranges.push_back(m);
  }
  return r;
}

// Values laid out in a buffer of T at element strides (row, coord); negative strides run backwards.
// The rest of the buffer holds NaN, which a read of a wrong element turns into an argument error.
template <class T>
struct Laid {
  std::vector<T> buffer;
  const T* base = nullptr;  // the element of row 0, coordinate 0
};

template <class T>
Laid<T> lay(const std::vector<Eigen::Vector3d>& v, std::ptrdiff_t row, std::ptrdiff_t coord) {
  std::ptrdiff_t lo = 0, hi = 0;
  const auto n = static_cast<std::ptrdiff_t>(v.size());
  for (const std::ptrdiff_t i : {std::ptrdiff_t{0}, n - 1}) {
    for (std::ptrdiff_t k = 0; k < 3; ++k) {
      lo = std::min(lo, i * row + k * coord);
      hi = std::max(hi, i * row + k * coord);
    }
  }
  Laid<T> l;
  l.buffer.assign(static_cast<std::size_t>(hi - lo + 1), std::numeric_limits<T>::quiet_NaN());
  l.base = l.buffer.data() - lo;
  T* base = l.buffer.data() - lo;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) base[i * row + k * coord] = static_cast<T>(v[static_cast<std::size_t>(i)][k]);
  }
  return l;
}

template <class T>
RayPoints pointsOf(const Laid<T>& l, std::ptrdiff_t row, std::ptrdiff_t coord) {
  RayPoints p;
  if constexpr (std::is_same_v<T, float>) {
    p.f32 = l.base;
  } else {
    p.f64 = l.base;
  }
  p.row_stride = row;
  p.coord_stride = coord;
  return p;
}

// Answers written through a RayAnswerView with strides (hit 2, end rows 4), into memory that holds
// garbage before: every answer must be written.
struct ViewAnswers {
  std::vector<unsigned char> hit;  // bool elements, as numpy's
  std::vector<float> end;
  RayAnswerView view;

  explicit ViewAnswers(std::size_t n)
      : hit(2 * n + 1, 1), end(4 * n + 1, std::numeric_limits<float>::quiet_NaN()) {
    view.hit = reinterpret_cast<bool*>(hit.data());
    view.hit_stride = 2;
    view.end = end.data();
    view.end_row_stride = 4;
    view.end_coord_stride = 1;
  }
  [[nodiscard]] bool hitAt(std::size_t i) const { return hit[2 * i] != 0; }
  [[nodiscard]] Eigen::Vector3f endAt(std::size_t i) const {
    return Eigen::Vector3f(end[4 * i], end[4 * i + 1], end[4 * i + 2]);
  }
};

struct Layout {
  std::ptrdiff_t row;
  std::ptrdiff_t coord;
  const char* name;
};

// The layouts a numpy (N, 3) array can have: C order, a column slice of a wider array, Fortran
// order (for n rays), rows reversed.
std::vector<Layout> layouts(std::size_t n) {
  return {{3, 1, "C"},
          {7, 2, "strided"},
          {1, static_cast<std::ptrdiff_t>(n), "Fortran"},
          {-3, 1, "reversed"}};
}

// castRays on views of `rays` (float and double, each layout, a scalar and a per-ray range) equals
// castRays on the packed queries; `cast_span` and `cast_view` call the caster under test.
template <class CastSpan, class CastView>
void expectViewEqualsSpan(const Rays& rays, const CastSpan& cast_span, const CastView& cast_view,
                          const std::string& tag) {
  const std::size_t n = rays.size();
  for (const bool per_ray : {false, true}) {
    const double scalar = 2.5;
    const std::vector<RayAnswer> want = cast_span(rays.queries(scalar, per_ray));
    ASSERT_EQ(want.size(), n);
    // Per-ray ranges at stride 2, the elements between them a range that would change answers.
    std::vector<double> ranges(2 * n + 1, 0.05);
    for (std::size_t i = 0; i < n; ++i) ranges[2 * i] = rays.ranges[i];
    for (const bool as_double : {false, true}) {
      for (const Layout& lo : layouts(n)) {
        for (const Layout& ld : {layouts(n)[0], lo}) {
          RayBatchView v;
          v.count = n;
          Laid<float> of, df;
          Laid<double> od, dd;
          if (as_double) {
            od = lay<double>(rays.origins, lo.row, lo.coord);
            dd = lay<double>(rays.directions, ld.row, ld.coord);
            v.origins = pointsOf(od, lo.row, lo.coord);
            v.directions = pointsOf(dd, ld.row, ld.coord);
          } else {
            of = lay<float>(rays.origins, lo.row, lo.coord);
            df = lay<float>(rays.directions, ld.row, ld.coord);
            v.origins = pointsOf(of, lo.row, lo.coord);
            v.directions = pointsOf(df, ld.row, ld.coord);
          }
          v.max_range = scalar;
          if (per_ray) {
            v.max_ranges = ranges.data();
            v.max_range_stride = 2;
          }
          ViewAnswers got(n);
          cast_view(v, got.view);
          std::size_t differ = 0;
          for (std::size_t i = 0; i < n; ++i) {
            const bool same = got.hitAt(i) == want[i].hit && got.endAt(i) == want[i].end;
            if (!same && ++differ <= 3) {
              ADD_FAILURE() << tag << (as_double ? " double" : " float") << " origins " << lo.name
                            << " directions " << ld.name << (per_ray ? " per-ray" : " scalar")
                            << " range: ray " << i << " view " << got.hitAt(i) << " ("
                            << got.endAt(i).transpose() << "), span " << want[i].hit << " ("
                            << want[i].end.transpose() << ")";
            }
          }
          EXPECT_EQ(differ, 0u) << tag;
        }
      }
    }
  }
}

TEST(RayBatchView, ExactEqualsSpanAndCastRayAtEveryLayoutAndThreadCount) {
  const VoxelStore store = sceneStore();
  const ExactRayCaster lanes(store, RayLanes::kAutomatic);
  const ExactRayCaster scalar(store, RayLanes::kScalar);
  std::printf("castRays in AVX-512 lanes on this CPU: %s\n", lanes.usesLanes() ? "yes" : "no");
  const Rays rays = makeRays(3000, 7, -2.3, 2.3);
  test::QuietStderr quiet;  // unlimited rays that ignore Unknown reach the key range's edge
  for (const int threads : {1, 2}) {
    const tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                                    static_cast<std::size_t>(threads));
    for (const bool ignore : {false, true}) {
      for (const ExactRayCaster* c : {&lanes, &scalar}) {
        const std::string tag = std::string(c->usesLanes() ? "lanes" : "scalar") + " threads " +
                                std::to_string(threads) + " ignore " + std::to_string(ignore);
        expectViewEqualsSpan(
            rays, [&](const std::vector<RayQuery>& q) { return c->castRays(q, ignore); },
            [&](const RayBatchView& v, const RayAnswerView& a) { c->castRays(v, a, ignore); }, tag);
      }
      // And the span's answers are castRay's, ray by ray.
      const std::vector<RayQuery> q = rays.queries(0.0, true);
      const std::vector<RayAnswer> a = lanes.castRays(q, ignore);
      for (std::size_t i = 0; i < q.size(); ++i) {
        octomap::point3d end(0, 0, 0);
        const bool hit = lanes.castRay(toPoint3d(q[i].origin), toPoint3d(q[i].direction), end,
                                       ignore, q[i].max_range);
        ASSERT_EQ(a[i].hit, hit) << i;
        ASSERT_EQ(toPoint3d(a[i].end), end) << i;
      }
    }
  }
}

// Batches of every size up to two and a half lanes' worth: the lanes refill from the view as from
// the span.
TEST(RayBatchView, EverySmallBatch) {
  const VoxelStore store = sceneStore();
  const ExactRayCaster c(store);
  const Rays all = makeRays(20, 8, -2.3, 2.3);
  test::QuietStderr quiet;
  for (std::size_t n = 0; n <= all.size(); ++n) {
    Rays part;
    part.origins.assign(all.origins.begin(), all.origins.begin() + static_cast<std::ptrdiff_t>(n));
    part.directions.assign(all.directions.begin(), all.directions.begin() + static_cast<std::ptrdiff_t>(n));
    part.ranges.assign(all.ranges.begin(), all.ranges.begin() + static_cast<std::ptrdiff_t>(n));
    expectViewEqualsSpan(
        part, [&](const std::vector<RayQuery>& q) { return c.castRays(q, false); },
        [&](const RayBatchView& v, const RayAnswerView& a) { c.castRays(v, a, false); },
        std::to_string(n) + " rays");
  }
}

TEST(RayBatchView, EmbreeEqualsSpan) {
  const VoxelStore store = sceneStore();
  const Visibility vis(store);
  const EmbreeRayCaster c(store, vis);
  const Rays rays = makeRays(2000, 9, -2.3, 2.3);
  for (const int threads : {1, 2}) {
    const tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                                    static_cast<std::size_t>(threads));
    expectViewEqualsSpan(
        rays, [&](const std::vector<RayQuery>& q) { return c.castRays(q, true); },
        [&](const RayBatchView& v, const RayAnswerView& a) { c.castRays(v, a, true); },
        "embree threads " + std::to_string(threads));
  }
  RayBatchView none;
  ViewAnswers out(0);
  EXPECT_THROW(c.castRays(none, out.view, false), ParameterError);
}

TEST(RayBatchView, RealMapEqualsSpan) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  const ExactRayCaster c(map.store);
  Index3 lo, hi;
  ASSERT_TRUE(map.store.knownBounds(&lo, &hi));
  const Rays rays = makeRays(5000, 10, lo.minCoeff() * map.store.resolution(),
                             (hi.maxCoeff() + 1) * map.store.resolution());
  test::QuietStderr quiet;
  for (const bool ignore : {false, true}) {
    expectViewEqualsSpan(
        rays, [&](const std::vector<RayQuery>& q) { return c.castRays(q, ignore); },
        [&](const RayBatchView& v, const RayAnswerView& a) { c.castRays(v, a, ignore); },
        "geb079 ignore " + std::to_string(ignore));
  }
}

// A view of n rays from (0.05, 0.05, 0.05) along +x, in double, C order.
struct DoubleBatch {
  std::vector<double> origins;
  std::vector<double> directions;
  RayBatchView view;
  explicit DoubleBatch(std::size_t n) : origins(3 * n, 0.05), directions(3 * n, 0.0) {
    for (std::size_t i = 0; i < n; ++i) directions[3 * i] = 1.0;
    view.count = n;
    view.origins.f64 = origins.data();
    view.directions.f64 = directions.data();
    view.max_range = 1.0;
  }
};

TEST(RayBatchView, BadArgumentsNameTheirRaysAndWriteNothing) {
  const VoxelStore store = sceneStore();
  const ExactRayCaster c(store);
  auto error = [&](const RayBatchView& v) -> RayBatchError {
    ViewAnswers out(v.count);
    const std::vector<unsigned char> hit_before = out.hit;
    try {
      c.castRays(v, out.view, false);
    } catch (const RayBatchError& e) {
      EXPECT_EQ(out.hit, hit_before) << "an answer was written before the error";
      return e;
    }
    ADD_FAILURE() << "no RayBatchError";
    return RayBatchError("", RayBatchError::kNone, RayBatchError::kNone);
  };
  {
    DoubleBatch b(100);
    b.origins[3 * 57 + 1] = kNan;
    const RayBatchError e = error(b.view);
    EXPECT_EQ(e.badOrigin(), 57u);
    EXPECT_EQ(e.badDirection(), RayBatchError::kNone);
    EXPECT_NE(std::string(e.what()).find("ray 57: origin"), std::string::npos) << e.what();
  }
  {
    // The first bad ray is named; both first rows are kept.
    DoubleBatch b(100);
    b.origins[3 * 40] = kInf;
    b.directions[3 * 12 + 2] = -kInf;
    b.directions[3 * 80] = kNan;
    const RayBatchError e = error(b.view);
    EXPECT_EQ(e.badOrigin(), 40u);
    EXPECT_EQ(e.badDirection(), 12u);
    EXPECT_NE(std::string(e.what()).find("ray 12: direction"), std::string::npos) << e.what();
  }
  {
    // A double beyond float's range is an infinity to castRay; float's largest values are not.
    DoubleBatch b(10);
    b.directions[3 * 3 + 1] = 3.5e38;
    EXPECT_EQ(error(b.view).badDirection(), 3u);
    b.directions[3 * 3 + 1] = 3.4e38;
    b.origins[3 * 2] = -3.4e38;
    ViewAnswers out(10);
    EXPECT_NO_THROW(c.castRays(b.view, out.view, false));
  }
  {
    // The span path reports the same rays.
    DoubleBatch b(100);
    b.origins[3 * 40] = kInf;
    b.directions[3 * 12 + 2] = kNan;
    std::vector<RayQuery> q(100);
    for (std::size_t i = 0; i < q.size(); ++i) {
      q[i] = {b.view.origins.at(i), b.view.directions.at(i), 1.0};
    }
    try {
      (void)c.castRays(q, false);
      ADD_FAILURE() << "no RayBatchError";
    } catch (const RayBatchError& e) {
      EXPECT_EQ(e.badOrigin(), 40u);
      EXPECT_EQ(e.badDirection(), 12u);
    }
  }
  // No rays: nothing is read or written.
  RayBatchView none;
  RayAnswerView nowhere;
  EXPECT_NO_THROW(c.castRays(none, nowhere, false));
}

TEST(RayBatchView, StaleCasterThrows) {
  VoxelStore store = sceneStore();
  const ExactRayCaster c(store);
  store.setState(Index3(1, 1, 1), VoxelState::kOccupied);
  DoubleBatch b(4);
  ViewAnswers out(4);
  EXPECT_THROW(c.castRays(b.view, out.view, false), std::logic_error);
}

}  // namespace
}  // namespace surfront
