#include <surfront/visibility/ray_query.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <string>

#include <surfront/core/error.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/visibility/internal/ray_batch.h>

namespace surfront {
namespace {

std::string pointText(const octomap::point3d& p) {
  return "(" + std::to_string(p.x()) + ", " + std::to_string(p.y()) + ", " +
         std::to_string(p.z()) + ")";
}

bool finite(const octomap::point3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

// True when the float is an infinity or a NaN: its exponent bits are all set.
bool nonFinite(float v) {
  constexpr std::uint32_t kExponent = 0x7f800000u;
  return (std::bit_cast<std::uint32_t>(v) & kExponent) == kExponent;
}

}  // namespace

void checkRayArguments(const octomap::point3d& origin, const octomap::point3d& direction) {
  if (!finite(origin)) {
    throw ParameterError("castRay: origin " + pointText(origin) +
                         " is not finite (OctoMap's result is undefined for it)");
  }
  if (!finite(direction)) {
    throw ParameterError("castRay: direction " + pointText(direction) + " is not finite");
  }
}

void checkRayQueries(std::span<const RayQuery> rays) {
  // One pass without branches first; only when it finds something are the rays checked one by
  // one, for the error that names the first bad one.
  bool bad = false;
  for (const RayQuery& q : rays) {
    for (int a = 0; a < 3; ++a) {
      bad |= static_cast<int>(nonFinite(q.origin[a])) | static_cast<int>(nonFinite(q.direction[a]));
    }
  }
  if (!bad) return;
  for (const RayQuery& q : rays) {
    checkRayArguments(toPoint3d(q.origin), toPoint3d(q.direction));
  }
}

bool computeRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end, double resolution,
                    std::vector<Index3>* cells) {
  checkRayArguments(toPoint3d(origin), toPoint3d(end));
  cells->clear();
  return traverseRayKeys(origin, end, resolution, [&](const Index3& c) {
    cells->push_back(c);
    return true;
  });
}

bool computeRayKeys(const octomap::point3d& origin, const octomap::point3d& end, double resolution,
                    octomap::KeyRay& ray) {
  checkRayArguments(origin, end);
  ray.reset();
  bool overflow = false;
  const bool ok = traverseRayKeys(toEigen(origin), toEigen(end), resolution, [&](const Index3& c) {
    if (ray.size() + 1 >= ray.sizeMax()) {
      overflow = true;
      return false;
    }
    ray.addKey(octomap::OcTreeKey(static_cast<octomap::key_type>(c.x() + kOctomapKeyOffset),
                                  static_cast<octomap::key_type>(c.y() + kOctomapKeyOffset),
                                  static_cast<octomap::key_type>(c.z() + kOctomapKeyOffset)));
    return true;
  });
  if (overflow) {
    ray.reset();
    throw ParameterError("computeRayKeys: the ray from " + pointText(origin) + " to " +
                         pointText(end) + " crosses more than " +
                         std::to_string(ray.sizeMax() - 1) + " cells, more than a KeyRay holds");
  }
  return ok;
}

}  // namespace surfront
