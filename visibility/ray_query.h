// The OctoMap ray API that both ray casters share: castRay's query and answer, the views through
// which castRays reads a batch from the caller's memory and writes its answers there, the checks of
// the arguments, and computeRayKeys.
//
// Arguments OctoMap leaves undefined get a ParameterError: NaN or infinite coordinates in origin or
// direction. Everything else behaves as OctoMap documents: an origin outside the key range returns
// false and leaves `end` unchanged; a zero direction returns false and leaves `end` unchanged after
// the origin's cell was checked (an occupied origin cell still returns true); maxRange <= 0 means
// unlimited.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <octomap/OcTreeKey.h>
#include <octomap/octomap_types.h>

#include <surfront/core/error.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// One castRay call of a batch.
struct RayQuery {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitX();
  double max_range = -1.0;  // <= 0: unlimited
};

// castRay's return value and `end`. `end` is (0, 0, 0) where castRay would leave it unchanged.
struct RayAnswer {
  bool hit = false;
  Eigen::Vector3f end = Eigen::Vector3f::Zero();
};

// Three coordinates per ray, read in place from the caller's memory, float or double: ray i's
// coordinate k is data[i * row_stride + k * coord_stride], strides in elements (negative ones run
// backwards). Double coordinates are rounded to float, as castRay's point3d holds them.
struct RayPoints {
  const float* f32 = nullptr;   // one of the two is set (neither for a batch of no rays)
  const double* f64 = nullptr;
  std::ptrdiff_t row_stride = 3;
  std::ptrdiff_t coord_stride = 1;

  [[nodiscard]] Eigen::Vector3f at(std::size_t i) const {
    const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(i) * row_stride;
    if (f32 != nullptr) {
      return Eigen::Vector3f(f32[row], f32[row + coord_stride], f32[row + 2 * coord_stride]);
    }
    return Eigen::Vector3f(static_cast<float>(f64[row]), static_cast<float>(f64[row + coord_stride]),
                           static_cast<float>(f64[row + 2 * coord_stride]));
  }
};

// A batch of castRay queries read in place (numpy arrays, for instance) instead of packed into
// RayQuery: ray i is RayQuery{origins.at(i), directions.at(i), maxRange(i)}, and castRays on the
// view answers as castRays on those queries.
struct RayBatchView {
  std::size_t count = 0;
  RayPoints origins;
  RayPoints directions;
  double max_range = -1.0;             // every ray's, where max_ranges is null (<= 0: unlimited)
  const double* max_ranges = nullptr;  // else ray i's is max_ranges[i * max_range_stride]
  std::ptrdiff_t max_range_stride = 1;

  [[nodiscard]] double maxRange(std::size_t i) const {
    return max_ranges == nullptr ? max_range
                                 : max_ranges[static_cast<std::ptrdiff_t>(i) * max_range_stride];
  }
};

// Where castRays writes the answers of a RayBatchView: ray i's RayAnswer::hit to
// hit[i * hit_stride], its RayAnswer::end to end[i * end_row_stride + k * end_coord_stride] (strides
// in elements). Every ray's answer is written, (0, 0, 0) where castRay leaves `end` unchanged, so the
// memory need not be initialised.
struct RayAnswerView {
  bool* hit = nullptr;
  std::ptrdiff_t hit_stride = 1;
  float* end = nullptr;
  std::ptrdiff_t end_row_stride = 3;
  std::ptrdiff_t end_coord_stride = 1;

  void set(std::size_t i, const RayAnswer& a) const {
    const auto row = static_cast<std::ptrdiff_t>(i);
    hit[row * hit_stride] = a.hit;
    float* e = end + row * end_row_stride;
    e[0] = a.end.x();
    e[end_coord_stride] = a.end.y();
    e[2 * end_coord_stride] = a.end.z();
  }
};

// The ParameterError of a batch some of whose origins or directions hold a NaN or an infinity (after
// rounding to float: a double beyond float's range counts). It names the first such ray in its
// message, and holds the first ray with a bad origin and the first with a bad direction (kNone
// where there is none) for callers that report the arguments separately.
class RayBatchError : public ParameterError {
 public:
  static constexpr std::size_t kNone = static_cast<std::size_t>(-1);
  RayBatchError(const std::string& what, std::size_t bad_origin, std::size_t bad_direction)
      : ParameterError(what), bad_origin_(bad_origin), bad_direction_(bad_direction) {}
  [[nodiscard]] std::size_t badOrigin() const { return bad_origin_; }
  [[nodiscard]] std::size_t badDirection() const { return bad_direction_; }

 private:
  std::size_t bad_origin_;
  std::size_t bad_direction_;
};

// Throws ParameterError when origin or direction holds a NaN or an infinity.
void checkRayArguments(const octomap::point3d& origin, const octomap::point3d& direction);

// The argument check of castRays on a view: throws RayBatchError when an origin or a direction of
// the batch holds a NaN or an infinity. A max_range needs no check: a NaN is no range, as in castRay.
void checkRayBatch(const RayBatchView& rays);

// castRay's "maxRange > 0". An infinite range never stops a ray, as in OctoMap (its squared-distance
// test never fires), so it is no range.
[[nodiscard]] inline bool rayRangeSet(double max_range) {
  return max_range > 0.0 && max_range < std::numeric_limits<double>::infinity();
}

// OcTreeBaseImpl::computeRayKeys(origin, end, ray) at `resolution`: the cells from origin's up to
// but excluding end's (none when they share a cell). False, `ray` empty, when either point lies
// outside the key range. Throws ParameterError for non-finite coordinates, and when the ray has
// more keys than a KeyRay holds (OctoMap would overrun it).
[[nodiscard]] bool computeRayKeys(const octomap::point3d& origin, const octomap::point3d& end,
                                  double resolution, octomap::KeyRay& ray);
// The same cells as voxel indices, appended to `cells` after clearing it.
[[nodiscard]] bool computeRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                  double resolution, std::vector<Index3>* cells);

// The same float coordinates in Eigen's and in OctoMap's point type.
[[nodiscard]] inline Eigen::Vector3f toEigen(const octomap::point3d& p) {
  return Eigen::Vector3f(p.x(), p.y(), p.z());
}
[[nodiscard]] inline octomap::point3d toPoint3d(const Eigen::Vector3f& p) {
  return octomap::point3d(p.x(), p.y(), p.z());
}

}  // namespace surfront
