// Voxel traversal that visits exactly the cells OctoMap visits (docs/design.md §5, drop-in castRay).
//
// OctoMap's ray casting (OccupancyOcTreeBase::castRay, OcTreeBaseImpl::computeRayKeys) is an
// Amanatides-Woo DDA whose result depends on its mix of float and double arithmetic: coordinates and
// directions are float (point3d), the resolution and the crossing distances tMax/tDelta are double,
// the crossing distances accumulate by repeated addition, and ties between axes go to the higher axis.
// Reproducing that arithmetic step for step is what lets a store-based ray caster agree with OctoMap on
// every ray, ties included, so everything below mirrors OctoMap's expressions term by term. Do not
// "simplify" them (e.g. multiply instead of accumulate, or fold the float casts): that changes which
// cell wins a tie.
//
// Voxel indices are OctoMap keys minus 32768 (voxel_store.h), so OctoMap's key range [0, 65536) is
// [kMinVoxelIndex, kMaxVoxelIndex] here.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>

namespace surfront {

inline constexpr int kMinVoxelIndex = -kOctomapKeyOffset;
inline constexpr int kMaxVoxelIndex = kOctomapKeyOffset - 1;

// OctoMap's coordToKeyChecked for one coordinate: floor(coordinate * (1 / resolution)) in double.
// False outside the key range, and for NaN and infinities (where OctoMap's int cast is undefined).
[[nodiscard]] inline bool octomapIndexChecked(float coordinate, double resolution, int* index) {
  const double scaled = std::floor((1.0 / resolution) * static_cast<double>(coordinate));
  // The negated test also rejects NaN.
  if (!(scaled >= kMinVoxelIndex && scaled <= kMaxVoxelIndex)) return false;
  *index = static_cast<int>(scaled);
  return true;
}

[[nodiscard]] inline bool octomapIndexChecked(const Eigen::Vector3f& p, double resolution,
                                              Index3* index) {
  return octomapIndexChecked(p.x(), resolution, &index->x()) &&
         octomapIndexChecked(p.y(), resolution, &index->y()) &&
         octomapIndexChecked(p.z(), resolution, &index->z());
}

// OctoMap's keyToCoord(key) for one axis, in double.
[[nodiscard]] inline double octomapCentreCoord(int index, double resolution) {
  return (static_cast<double>(index) + 0.5) * resolution;
}

// OctoMap's keyToCoord(OcTreeKey): the voxel centre rounded to float.
[[nodiscard]] inline Eigen::Vector3f octomapCentre(const Index3& v, double resolution) {
  return Eigen::Vector3f(static_cast<float>(octomapCentreCoord(v.x(), resolution)),
                         static_cast<float>(octomapCentreCoord(v.y(), resolution)),
                         static_cast<float>(octomapCentreCoord(v.z(), resolution)));
}

// The squared norm as octomath::Vector3::norm() sums it: in float, x, then y, then z.
[[nodiscard]] inline float octomapSquaredNorm(const Eigen::Vector3f& d) {
  return d.x() * d.x() + d.y() * d.y() + d.z() * d.z();
}

// octomath::Vector3::norm(): the squared norm summed in float, its root in double.
[[nodiscard]] inline double octomapNorm(const Eigen::Vector3f& d) {
  return std::sqrt(static_cast<double>(octomapSquaredNorm(d)));
}

// Whether octomapNormalized(d) has length 1 up to float rounding: the float squared norm is a normal
// float. Below that the squares lose their precision (a vector of subnormal squares normalises to a
// length up to about 1.22), or all underflow to zero, and the vector is returned as it is.
[[nodiscard]] inline bool octomapNormalizesToUnit(const Eigen::Vector3f& d) {
  return octomapSquaredNorm(d) >= std::numeric_limits<float>::min();
}

// octomath::Vector3::normalized(): divides by the float-rounded norm; a zero vector stays zero.
[[nodiscard]] inline Eigen::Vector3f octomapNormalized(const Eigen::Vector3f& d) {
  const double len = octomapNorm(d);
  if (!(len > 0)) return d;
  const float f = static_cast<float>(len);
  return Eigen::Vector3f(d.x() / f, d.y() / f, d.z() / f);
}

// castRay's max-range test for a cell centre: squared distance with float differences and float
// products, summed in double.
[[nodiscard]] inline bool octomapBeyondRange(const Eigen::Vector3f& centre,
                                             const Eigen::Vector3f& origin, double max_range_sq) {
  double d = 0.0;
  for (int j = 0; j < 3; ++j) {
    const float e = centre[j] - origin[j];
    d += static_cast<double>(e * e);
  }
  return d > max_range_sq;
}

// Why a traversal ended.
enum class TraversalStop : std::uint8_t {
  kVisitor,        // the visitor returned false for `last`
  kMaxRange,       // the next cell's centre lies beyond max_range: `last` is that cell, not visited
  kKeyRange,       // the next step would leave OctoMap's key range: `last` is the last visited cell
  kZeroDirection,  // the direction normalises to zero (or NaN): only the origin's cell was visited
  kOriginOutside,  // the origin lies outside the key range (or is not finite): nothing was visited
};

struct TraversalResult {
  TraversalStop stop = TraversalStop::kOriginOutside;
  Index3 last = Index3::Zero();  // see TraversalStop; zero for kOriginOutside
};

namespace detail {

#include <surfront/map/octomap_dda.h>

// The index (0, 1, 2) of a scalar choice's axis.
[[nodiscard]] inline int axisOf(const DdaChoice<double>& c) { return c.on_x ? 0 : (c.on_y ? 1 : 2); }

// One ray's DDA, as both traversals below and the exact caster's and the gain's loops start it.
class OctomapDda {
 public:
  template <bool kFloatBorder>
  void init(const Index3& start, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
            double resolution) {
    ddaInitAxis<kFloatBorder>(start.x(), origin.x(), direction.x(), resolution, &k_.sx, &s_.tx, &k_.dx);
    ddaInitAxis<kFloatBorder>(start.y(), origin.y(), direction.y(), resolution, &k_.sy, &s_.ty, &k_.dy);
    ddaInitAxis<kFloatBorder>(start.z(), origin.z(), direction.z(), resolution, &k_.sz, &s_.tz, &k_.dz);
    s_.cx = start.x();
    s_.cy = start.y();
    s_.cz = start.z();
  }

  [[nodiscard]] bool moving() const { return k_.sx != 0 || k_.sy != 0 || k_.sz != 0; }
  [[nodiscard]] DdaChoice<double> choose() const {
    DdaChoice<double> c;
    ddaChoose(s_, &c);
    return c;
  }
  // Whether the chosen step would leave OctoMap's key range (OctoMap does not take it).
  [[nodiscard]] bool stepLeavesKeyRange(const DdaChoice<double>& c) const {
    const int a = axisOf(c);
    const int step = a == 0 ? k_.sx : (a == 1 ? k_.sy : k_.sz);
    const int cell = a == 0 ? s_.cx : (a == 1 ? s_.cy : s_.cz);
    return (step < 0 && cell == kMinVoxelIndex) || (step > 0 && cell == kMaxVoxelIndex);
  }
  void advance(const DdaChoice<double>& c) { ddaAdvance(&s_, c, k_); }
  // Ray length at which the current cell is left.
  [[nodiscard]] double exitDistance() const { return std::min(std::min(s_.tx, s_.ty), s_.tz); }
  [[nodiscard]] Index3 cell() const { return Index3(s_.cx, s_.cy, s_.cz); }
  [[nodiscard]] const DdaRegisters<double, int>& registers() const { return s_; }
  [[nodiscard]] const DdaIncrements<double, int>& increments() const { return k_; }

 private:
  DdaRegisters<double, int> s_{0, 0, 0, 0, 0, 0};
  DdaIncrements<double, int> k_{0, 0, 0, 0, 0, 0};
};

}  // namespace detail

// Visits the cells OctoMap's castRay(origin, direction, end, ignoreUnknown, max_range) looks at, in
// order: the origin's cell first (always, whatever max_range), then each cell the ray steps into.
// The visitor `bool(const Index3&)` returns false to stop there (castRay stops at an occupied cell,
// or an Unknown one unless it ignores them). max_range <= 0 (or NaN) means unlimited, as in OctoMap;
// otherwise a cell whose centre (float, see octomapCentre) is farther than max_range ends the
// traversal before it is visited. `direction` need not be unit: it is normalised as OctoMap does.
// Without a range limit and without the visitor stopping, the traversal runs to the edge of the key
// range (up to 3 * 65536 steps), as castRay with ignoreUnknownCells does.
template <class Visitor>
TraversalResult traverseCastRay(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                                double resolution, double max_range, Visitor&& visitor) {
  TraversalResult r;
  Index3 start;
  if (!octomapIndexChecked(origin, resolution, &start)) return r;
  r.last = start;
  if (!visitor(static_cast<const Index3&>(start))) {
    r.stop = TraversalStop::kVisitor;
    return r;
  }
  const Eigen::Vector3f dir = octomapNormalized(direction);
  detail::OctomapDda dda;
  dda.init<false>(start, origin, dir, resolution);
  if (!dda.moving()) {
    r.stop = TraversalStop::kZeroDirection;
    return r;
  }
  const bool range_set = max_range > 0.0;
  const double max_range_sq = max_range * max_range;
  for (;;) {
    const detail::DdaChoice<double> step = dda.choose();
    if (dda.stepLeavesKeyRange(step)) {
      r.stop = TraversalStop::kKeyRange;
      r.last = dda.cell();
      return r;
    }
    dda.advance(step);
    if (range_set &&
        octomapBeyondRange(octomapCentre(dda.cell(), resolution), origin, max_range_sq)) {
      r.stop = TraversalStop::kMaxRange;
      r.last = dda.cell();
      return r;
    }
    if (!visitor(dda.cell())) {
      r.stop = TraversalStop::kVisitor;
      r.last = dda.cell();
      return r;
    }
  }
}

// The start of computeRayKeys' walk from `origin` to `end`: the two end cells, the ray's float
// length, its DDA set up at the origin's cell, and whether the walk stays two cells inside the key
// range. Every cell the walk enters is entered at a ray length of at most `length` (the walk stops
// past it), so it lies within a cell (float rounding) of the box of the two end cells; two cells
// from the key range's edges no step can leave it, and the walk need not test for one.
struct RayKeysStart {
  Index3 origin_cell = Index3::Zero();
  Index3 end_cell = Index3::Zero();
  float length = 0.0f;
  detail::OctomapDda dda;
  bool inside = false;
};

// What startRayKeys found: an end outside the key range (computeRayKeys fails), both ends in one cell
// (an empty ray), or a ray to walk.
enum class RayKeysOutcome : std::uint8_t { kOutside, kSameCell, kWalk };

// startRayKeys for a ray whose end cells are known to be in the key range (origin_cell and end_cell
// as octomapIndexChecked gives them): for many rays from one origin, whose cell is found once.
[[nodiscard]] inline RayKeysOutcome startRayKeysAt(const Eigen::Vector3f& origin, const Index3& origin_cell,
                                                   const Eigen::Vector3f& end, const Index3& end_cell,
                                                   double resolution, RayKeysStart* start) {
  start->origin_cell = origin_cell;
  start->end_cell = end_cell;
  const Index3& a = origin_cell;
  const Index3& b = end_cell;
  if (a == b) return RayKeysOutcome::kSameCell;
  Eigen::Vector3f dir(end.x() - origin.x(), end.y() - origin.y(), end.z() - origin.z());
  start->length = static_cast<float>(octomapNorm(dir));
  const float length = start->length;
  dir = Eigen::Vector3f(dir.x() / length, dir.y() / length, dir.z() / length);
  start->dda.init<true>(a, origin, dir, resolution);
  constexpr int kMargin = 2;
  start->inside = a.cwiseMin(b).minCoeff() >= kMinVoxelIndex + kMargin &&
                  a.cwiseMax(b).maxCoeff() <= kMaxVoxelIndex - kMargin;
  return RayKeysOutcome::kWalk;
}

// Sets up `start` for a ray that computeRayKeys fills (kWalk): its first cell is the origin's, the
// walk gives the rest.
[[nodiscard]] inline RayKeysOutcome startRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                                 double resolution, RayKeysStart* start) {
  Index3 a, b;
  if (!octomapIndexChecked(origin, resolution, &a) || !octomapIndexChecked(end, resolution, &b)) {
    return RayKeysOutcome::kOutside;
  }
  return startRayKeysAt(origin, a, end, b, resolution, start);
}

// Visits the cells after the origin's that computeRayKeys puts in the ray started by startRayKeys,
// in order, until the visitor `bool(const Index3&)` returns false.
template <class Visitor>
void walkRayKeys(RayKeysStart& start, Visitor&& visitor) {
  detail::OctomapDda& dda = start.dda;
  const auto walk = [&](auto check_range) {
    for (;;) {
      const detail::DdaChoice<double> step = dda.choose();
      // OctoMap only asserts here; stopping keeps degenerate (underflowed) directions finite.
      if (decltype(check_range)::value && dda.stepLeavesKeyRange(step)) return;
      dda.advance(step);
      if (dda.cell() == start.end_cell) return;
      // OctoMap stops here when float error made the ray miss the end cell.
      if (dda.exitDistance() > static_cast<double>(start.length)) return;
      if (!visitor(dda.cell())) return;
    }
  };
  if (start.inside) {
    walk(std::false_type{});
  } else {
    walk(std::true_type{});
  }
}

// Visits the cells OctoMap's computeRayKeys(origin, end, ray) puts in `ray`, in order: the origin's
// cell, then the cells stepped into up to but excluding the cell of `end`; nothing when both points
// lie in the same cell. The visitor `bool(const Index3&)` returns false to stop early. Returns false,
// visiting nothing, when either point lies outside the key range (as computeRayKeys does).
template <class Visitor>
bool traverseRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end, double resolution,
                     Visitor&& visitor) {
  RayKeysStart start;
  const RayKeysOutcome outcome = startRayKeys(origin, end, resolution, &start);
  if (outcome != RayKeysOutcome::kWalk) return outcome == RayKeysOutcome::kSameCell;
  if (!visitor(static_cast<const Index3&>(start.origin_cell))) return true;
  walkRayKeys(start, visitor);
  return true;
}

}  // namespace surfront
