// The OctoMap ray API that both ray casters share: castRay's query and answer, the checks of its
// arguments, and computeRayKeys.
//
// Arguments OctoMap leaves undefined get a ParameterError: NaN or infinite coordinates in origin or
// direction. Everything else behaves as OctoMap documents: an origin outside the key range returns
// false and leaves `end` unchanged; a zero direction returns false and leaves `end` unchanged after
// the origin's cell was checked (an occupied origin cell still returns true); maxRange <= 0 means
// unlimited.
#pragma once

#include <limits>
#include <vector>

#include <Eigen/Core>
#include <octomap/OcTreeKey.h>
#include <octomap/octomap_types.h>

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

// Throws ParameterError when origin or direction holds a NaN or an infinity.
void checkRayArguments(const octomap::point3d& origin, const octomap::point3d& direction);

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
