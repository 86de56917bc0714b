#include "ray_cast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>

#include "error.h"
#include "parallel.h"

namespace surfront {
namespace {

std::string pointText(const octomap::point3d& p) {
  return "(" + std::to_string(p.x()) + ", " + std::to_string(p.y()) + ", " +
         std::to_string(p.z()) + ")";
}

bool finite(const octomap::point3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

// Nonzero in some component after OctoMap's normalisation (NaN components count as zero, as in
// castRay's step computation).
bool moves(const Eigen::Vector3f& unit_dir) {
  for (int i = 0; i < 3; ++i) {
    if (unit_dir[i] > 0.0f || unit_dir[i] < 0.0f) return true;
  }
  return false;
}

template <class Caster>
std::vector<RayAnswer> castAll(std::span<const RayQuery> rays, const Caster& cast_one) {
  std::vector<RayAnswer> out(rays.size());
  parallelFor(tbb::blocked_range<std::size_t>(0, rays.size(), 64),
              [&](const tbb::blocked_range<std::size_t>& r) { cast_one(r, &out); });
  return out;
}

void checkQueries(std::span<const RayQuery> rays) {
  for (const RayQuery& q : rays) {
    checkRayArguments(toPoint3d(q.origin), toPoint3d(q.direction));
  }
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

// --- Exact back end ----------------------------------------------------------------------------------

ExactRayCaster::ExactRayCaster(const VoxelStore& store) : store_(&store) {
  constexpr int kBig = std::numeric_limits<int>::max();
  lo_ = Index3::Constant(kBig);
  hi_ = Index3::Constant(-kBig);
  for (const VoxelBlock& b : store.blocks()) {
    lo_ = lo_.cwiseMin(b.index * kBlockSide);
    hi_ = hi_.cwiseMax(b.index * kBlockSide + Index3::Constant(kBlockSide - 1));
  }
}

template <class Accessor>
bool ExactRayCaster::cast(Accessor& accessor, const Eigen::Vector3f& origin,
                          const Eigen::Vector3f& direction, Eigen::Vector3f* end,
                          bool ignore_unknown, double max_range) const {
  bool hit = false;
  const Index3 lo = lo_;
  const Index3 hi = hi_;
  auto visit = [&](const Index3& c) {
    // The bounds test keeps the long unknown stretches of ignore-unknown rays off the hash map.
    const bool inside = c.x() >= lo.x() && c.x() <= hi.x() && c.y() >= lo.y() && c.y() <= hi.y() &&
                        c.z() >= lo.z() && c.z() <= hi.z();
    const VoxelState s = inside ? accessor.state(c) : VoxelState::kUnknown;
    if (s == VoxelState::kOccupied) {
      hit = true;
      return false;
    }
    return s == VoxelState::kFree || ignore_unknown;
  };
  const double res = store_->resolution();
  const TraversalResult r = traverseCastRay(origin, direction, res, max_range, visit);
  if (r.stop == TraversalStop::kOriginOutside || r.stop == TraversalStop::kZeroDirection) {
    return false;  // OctoMap returns before touching `end`
  }
  *end = octomapCentre(r.last, res);
  return hit;
}

bool ExactRayCaster::castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells,
                             double max_range) const {
  checkRayArguments(origin, direction);
  VoxelAccessor accessor(*store_);
  Eigen::Vector3f e = toEigen(end);
  const bool hit =
      cast(accessor, toEigen(origin), toEigen(direction), &e, ignore_unknown_cells, max_range);
  end = toPoint3d(e);
  return hit;
}

std::vector<RayAnswer> ExactRayCaster::castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const {
  checkQueries(rays);
  return castAll(rays, [&](const tbb::blocked_range<std::size_t>& r, std::vector<RayAnswer>* out) {
    VoxelAccessor accessor(*store_);
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      RayAnswer& a = (*out)[i];
      a.hit = cast(accessor, rays[i].origin, rays[i].direction, &a.end, ignore_unknown_cells,
                   rays[i].max_range);
    }
  });
}

// --- Embree back end ---------------------------------------------------------------------------------

EmbreeRayCaster::EmbreeRayCaster(const VoxelStore& store, const Visibility& visibility)
    : store_(&store), visibility_(&visibility) {
  if (store.resolution() != visibility.resolution()) {
    throw ParameterError("EmbreeRayCaster: the scene's resolution differs from the store's");
  }
}

namespace {

void requireIgnoreUnknown(bool ignore_unknown_cells) {
  if (!ignore_unknown_cells) {
    throw ParameterError(
        "the Embree ray caster answers occupancy-only queries: pass ignoreUnknownCells = true, or "
        "use the exact back end to stop at unknown cells");
  }
}

}  // namespace

bool EmbreeRayCaster::cast(VoxelAccessor& accessor, const Eigen::Vector3f& origin,
                           const Eigen::Vector3f& direction, Eigen::Vector3f* end,
                           double max_range) const {
  const double res = store_->resolution();
  Index3 start;
  if (!octomapIndexChecked(origin, res, &start)) return false;
  // The scene holds faces only: a ray starting inside an occupied voxel would not see it.
  if (accessor.occupied(start)) {
    *end = octomapCentre(start, res);
    return true;
  }
  const Eigen::Vector3f dir = octomapNormalized(direction);
  if (!moves(dir)) return false;
  const bool range_set = max_range > 0.0;
  // A cell whose centre is within range has its entry face within range + half a diagonal.
  const float t_max = range_set ? static_cast<float>(max_range + res)
                                : std::numeric_limits<float>::infinity();
  // OctoMap's cells are half-open, [k, k + 1) res: a ray running exactly in a cell's lower face
  // plane belongs to that cell, not to the one below, whose top face Embree would report. A nudge
  // of 1e-4 voxel into the cell gives Embree the same reading; only such rays are moved.
  Eigen::Vector3f o = origin;
  for (int a = 0; a < 3; ++a) {
    if (dir[a] != 0.0f) continue;
    const float lower = static_cast<float>(static_cast<double>(start[a]) * res);
    const float upper = static_cast<float>(static_cast<double>(start[a] + 1) * res);
    if (o[a] == lower) o[a] = static_cast<float>(lower + 1e-4 * res);
    if (o[a] == upper) o[a] = static_cast<float>(upper - 1e-4 * res);
  }
  // A face hit must be entered: a ray starting on the plane of the face of an occupied voxel
  // behind it reports that face at t = 0 while leaving it. Skip such hits.
  std::optional<SurfaceHit> hit = visibility_->firstHit(o, dir, t_max);
  for (int retries = 0; hit && retries < 4; ++retries) {
    const int f = static_cast<int>(hit->face);
    const float outward = (f & 1) ? dir[f >> 1] : -dir[f >> 1];
    if (outward < 0.0f) break;
    hit = visibility_->firstHit(o, dir, t_max,
                                hit->distance + static_cast<float>(1e-4 * res));
  }
  if (hit) {
    const Eigen::Vector3f c = octomapCentre(hit->voxel, res);
    if (!range_set || !octomapBeyondRange(c, origin, max_range * max_range)) {
      *end = c;
      return true;
    }
  }
  double t = range_set ? max_range : std::numeric_limits<double>::infinity();
  if (!range_set) {
    for (int a = 0; a < 3; ++a) {
      if (dir[a] == 0.0f) continue;
      const double bound = (dir[a] > 0 ? kMaxVoxelIndex + 1 : kMinVoxelIndex) * res;
      t = std::min(t, (bound - origin[a]) / dir[a]);
    }
  }
  Index3 cell;
  for (int a = 0; a < 3; ++a) {
    const double x = std::floor((origin[a] + t * dir[a]) / res);
    cell[a] = static_cast<int>(std::clamp<double>(x, kMinVoxelIndex, kMaxVoxelIndex));
  }
  *end = octomapCentre(cell, res);
  return false;
}

bool EmbreeRayCaster::castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                              octomap::point3d& end, bool ignore_unknown_cells,
                              double max_range) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkRayArguments(origin, direction);
  VoxelAccessor accessor(*store_);
  Eigen::Vector3f e = toEigen(end);
  const bool hit = cast(accessor, toEigen(origin), toEigen(direction), &e, max_range);
  end = toPoint3d(e);
  return hit;
}

std::vector<RayAnswer> EmbreeRayCaster::castRays(std::span<const RayQuery> rays,
                                                 bool ignore_unknown_cells) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkQueries(rays);
  return castAll(rays, [&](const tbb::blocked_range<std::size_t>& r, std::vector<RayAnswer>* out) {
    VoxelAccessor accessor(*store_);
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      RayAnswer& a = (*out)[i];
      a.hit = cast(accessor, rays[i].origin, rays[i].direction, &a.end, rays[i].max_range);
    }
  });
}

// --- computeRayKeys ----------------------------------------------------------------------------------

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
