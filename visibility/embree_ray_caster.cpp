#include <surfront/visibility/embree_ray_caster.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/visibility/internal/ray_batch.h>

namespace surfront {
namespace {

// Nonzero in some component after OctoMap's normalisation (NaN components count as zero, as in
// castRay's step computation).
bool moves(const Eigen::Vector3f& unit_dir) {
  for (int i = 0; i < 3; ++i) {
    if (unit_dir[i] > 0.0f || unit_dir[i] < 0.0f) return true;
  }
  return false;
}

}  // namespace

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

void EmbreeRayCaster::cast(VoxelAccessor& accessor, const Eigen::Vector3f& origin,
                           const Eigen::Vector3f& direction, double max_range,
                           RayAnswer* answer) const {
  const double res = store_->resolution();
  Index3 start;
  answer->hit = false;
  if (!octomapIndexChecked(origin, res, &start)) return;
  // The scene holds faces only: a ray starting inside an occupied voxel would not see it.
  if (accessor.occupied(start)) {
    answer->hit = true;
    answer->end = octomapCentre(start, res);
    return;
  }
  const Eigen::Vector3f dir = octomapNormalized(direction);
  if (!moves(dir)) return;
  const bool range_set = rayRangeSet(max_range);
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
    hit = visibility_->firstHit(o, dir, t_max, hit->distance + static_cast<float>(1e-4 * res));
  }
  if (hit) {
    const Eigen::Vector3f c = octomapCentre(hit->voxel, res);
    if (!range_set || !octomapBeyondRange(c, origin, max_range * max_range)) {
      answer->hit = true;
      answer->end = c;
      return;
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
  answer->end = octomapCentre(cell, res);
}

bool EmbreeRayCaster::castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                              octomap::point3d& end, bool ignore_unknown_cells,
                              double max_range) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkRayArguments(origin, direction);
  VoxelAccessor accessor(*store_);
  RayAnswer answer;
  answer.end = toEigen(end);
  cast(accessor, toEigen(origin), toEigen(direction), max_range, &answer);
  end = toPoint3d(answer.end);
  return answer.hit;
}

template <class Rays, class Answers>
void EmbreeRayCaster::castBatch(const Rays& rays, const Answers& answers) const {
  castInParallel(rays.size(), [&](const tbb::blocked_range<std::size_t>& r) {
    VoxelAccessor accessor(*store_);
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      RayAnswer a;
      cast(accessor, rays.origin(i), rays.direction(i), rays.maxRange(i), &a);
      answers.set(i, a);
    }
  });
}

std::vector<RayAnswer> EmbreeRayCaster::castRays(std::span<const RayQuery> rays,
                                                 bool ignore_unknown_cells) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkRayQueries(rays);
  std::vector<RayAnswer> out(rays.size());
  castBatch(QueryRays{rays}, VectorAnswers{out.data()});
  return out;
}

void EmbreeRayCaster::castRays(const RayBatchView& rays, const RayAnswerView& answers,
                               bool ignore_unknown_cells) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkRayBatch(rays);
  castBatch(ViewRays{&rays}, answers);
}

}  // namespace surfront
