#include <surfront/visibility/ray_query.h>

#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <string>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/visibility/internal/ray_batch.h>

namespace surfront {
namespace {

std::string pointText(const octomap::point3d& p) {
  // Appended piece by piece: GCC 12 warns (-Wrestrict, falsely) on "(" + std::string inlined here.
  std::string text = "(";
  text += std::to_string(p.x());
  text += ", ";
  text += std::to_string(p.y());
  text += ", ";
  text += std::to_string(p.z());
  text += ")";
  return text;
}

bool finite(const octomap::point3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

// Bit 31 set when the float is an infinity or a NaN: its exponent bits are all set, and one more
// in the exponent carries into bit 31. No branch and no compare, so that a loop ORing it vectorises.
std::uint32_t nonFiniteBit(float v) {
  return (std::bit_cast<std::uint32_t>(v) & 0x7f800000u) + 0x00800000u;
}
constexpr std::uint32_t kNonFinite = 0x80000000u;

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

namespace {

// checkRayQueries and checkRayBatch on the rays of QueryRays or ViewRays.
template <class Rays>
void checkRays(const Rays& rays) {
  // One pass without branches first, in parallel; only when it finds something are the rays read
  // again, for the error that names the first bad ones.
  std::atomic<std::uint32_t> found{0};
  parallelFor(tbb::blocked_range<std::size_t>(0, rays.size(), 16384),
              [&](const tbb::blocked_range<std::size_t>& r) {
                std::uint32_t bits = 0;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                  decltype(auto) o = rays.origin(i);
                  decltype(auto) d = rays.direction(i);
                  for (int a = 0; a < 3; ++a) bits |= nonFiniteBit(o[a]) | nonFiniteBit(d[a]);
                }
                if ((bits & kNonFinite) != 0) found.store(1, std::memory_order_relaxed);
              });
  if (found.load() == 0) return;
  constexpr std::size_t kNone = RayBatchError::kNone;
  std::size_t bad_origin = kNone;
  std::size_t bad_direction = kNone;
  for (std::size_t i = 0; i < rays.size() && (bad_origin == kNone || bad_direction == kNone); ++i) {
    if (bad_origin == kNone && !finite(toPoint3d(rays.origin(i)))) bad_origin = i;
    if (bad_direction == kNone && !finite(toPoint3d(rays.direction(i)))) bad_direction = i;
  }
  // The first bad ray, its origin before its direction (checkRayArguments' order).
  const bool origin = bad_origin <= bad_direction;
  const std::size_t ray = origin ? bad_origin : bad_direction;
  const std::string what =
      origin ? "origin " + pointText(toPoint3d(rays.origin(ray))) +
                   " is not finite (OctoMap's result is undefined for it)"
             : "direction " + pointText(toPoint3d(rays.direction(ray))) + " is not finite";
  throw RayBatchError("castRays: ray " + std::to_string(ray) + ": " + what, bad_origin,
                      bad_direction);
}

}  // namespace

void checkRayQueries(std::span<const RayQuery> rays) { checkRays(QueryRays{rays}); }

void checkRayBatch(const RayBatchView& rays) { checkRays(ViewRays{&rays}); }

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
