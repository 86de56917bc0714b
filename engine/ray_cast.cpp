#include "ray_cast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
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
    lo_ = lo_.cwiseMin(b.index);
    hi_ = hi_.cwiseMax(b.index);
  }
}

const VoxelBlock* ExactRayCaster::blockAt(const Index3& b) const {
  // The bounds test keeps the long unknown stretches of ignore-unknown rays off the hash map.
  const bool inside = b.x() >= lo_.x() && b.x() <= hi_.x() && b.y() >= lo_.y() &&
                      b.y() <= hi_.y() && b.z() >= lo_.z() && b.z() <= hi_.z();
  return inside ? store_->findBlock(b) : nullptr;
}

namespace {

// What stops a ray in one block: its occupied cells, and its Unknown ones unless they are ignored.
struct BlockStops {
  const VoxelBlock* block = nullptr;  // nullptr: every cell is Unknown
  bool ignore_unknown = false;
  bool open = false;                  // no cell of the block stops the ray

  BlockStops(const VoxelBlock* b, bool ignore)
      : block(b),
        ignore_unknown(ignore),
        open(b == nullptr ? ignore : !b->occupied.any() && (ignore || b->known.all())) {}

  // For a block that is not open: 1 when the cell is occupied, 2 when it is an Unknown cell that
  // stops the ray, 0 when the ray goes on.
  [[nodiscard]] int at(int local) const {
    if (block == nullptr) return 2;
    if (block->occupied.test(local)) return 1;
    return ignore_unknown || block->known.test(local) ? 0 : 2;
  }
};

// Half the diagonal of a unit cube, rounded up: no point of a cell is farther from its centre.
constexpr double kHalfDiagonal = 0.8661;

}  // namespace

// traverseCastRay with castRay's visitor, restructured around blocks. The DDA arithmetic is the same
// (detail::OctomapDda's init, the same additions in the same order, ties to the higher axis), so the
// cells and the stop are the same; what changes is the work per step:
// - the block is looked up when the ray crosses into another block, not per cell; a block that
//   cannot stop the ray (no occupied cell, and every cell known or Unknown ignored) needs no test
//   per cell at all;
// - the key range can only be left across a block face (its limits are block borders), so it is
//   tested only on block crossings;
// - castRay's max-range test of each cell centre is skipped while it cannot fire: the centre of a
//   cell entered at ray length t is at most t + kHalfDiagonal * res from the origin, so the exact test
//   (OctoMap's float expression) runs only for cells entered within that distance, plus a margin far
//   above float error, of max_range.
bool ExactRayCaster::cast(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                          Eigen::Vector3f* end, bool ignore_unknown, double max_range) const {
  const double res = store_->resolution();
  Index3 start;
  if (!octomapIndexChecked(origin, res, &start)) return false;  // OctoMap leaves `end` alone
  // With the store's neighbour table, a crossing from a block reads the next block's slot from it;
  // from no block (Unknown space) it is looked up. slot: the current block's, -1 for none.
  const bool table = store_->neighborTableReady();
  const VoxelBlock* const blocks = store_->blocks().data();
  const VoxelBlock* first = blockAt(blockIndexOf(start));
  std::int64_t slot = table && first != nullptr ? first - blocks : -1;
  BlockStops stops(first, ignore_unknown);
  int local = localIndexOf(start);
  if (!stops.open) {
    const int s = stops.at(local);
    if (s != 0) {
      *end = octomapCentre(start, res);
      return s == 1;
    }
  }
  detail::OctomapDda dda;
  dda.init<false>(start, origin, octomapNormalized(direction), res);
  if (!dda.moving()) return false;  // OctoMap returns before touching `end`

  double t_max[3];
  double t_delta[3];
  int cell[3];
  int step[3];
  int exit_local[3];   // the local coordinate from which the next step leaves the block
  int key_limit[3];    // the cell from which the next step leaves the key range
  int local_step[3];   // change of the local index per step
  int next_block[3];   // the neighbour table's index of the block the next step along an axis enters
  constexpr int kNeighborStride[3] = {1, 3, 9};
  for (int a = 0; a < 3; ++a) {
    t_max[a] = dda.tMax()[a];
    t_delta[a] = dda.tDelta()[a];
    cell[a] = start[a];
    step[a] = dda.step()[a];
    exit_local[a] = step[a] < 0 ? 0 : kBlockSide - 1;
    key_limit[a] = step[a] < 0 ? kMinVoxelIndex : kMaxVoxelIndex;
    local_step[a] = step[a] << (kBlockBits * a);
    next_block[a] = 13 + step[a] * kNeighborStride[a];
  }
  const bool range_set = max_range > 0.0;
  const double max_range_sq = max_range * max_range;
  const double exact_range_from =
      range_set ? max_range - kHalfDiagonal * res -
                      1e-5 * (res + max_range + origin.cwiseAbs().maxCoeff())
                : std::numeric_limits<double>::infinity();
  // The DDA's state in registers (an array indexed by the axis would go through memory at every
  // step); the per-axis constants stay in arrays.
  double tx = t_max[0], ty = t_max[1], tz = t_max[2];
  int cx = cell[0], cy = cell[1], cz = cell[2];
  auto stopAt = [&](bool hit) {
    *end = octomapCentre(Index3(cx, cy, cz), res);
    return hit;
  };
  for (;;) {
    // OctoMap's comparisons (ties to the higher axis), without branches.
    const bool x_before_y = tx < ty;
    const bool x_before_z = tx < tz;
    const bool y_before_z = ty < tz;
    const bool on_x = x_before_y && x_before_z;
    const bool on_y = !x_before_y && y_before_z;
    const bool on_z = !on_x && !on_y;
    const int axis = on_x ? 0 : (on_y ? 1 : 2);
    const double t_enter = on_x ? tx : (on_y ? ty : tz);
    const int c_axis = on_x ? cx : (on_y ? cy : cz);
    const bool crosses = (c_axis & (kBlockSide - 1)) == exit_local[axis];
    if (crosses && c_axis == key_limit[axis]) return stopAt(false);
    cx += on_x ? step[0] : 0;
    cy += on_y ? step[1] : 0;
    cz += on_z ? step[2] : 0;
    tx = on_x ? tx + t_delta[0] : tx;
    ty = on_y ? ty + t_delta[1] : ty;
    tz = on_z ? tz + t_delta[2] : tz;
    if (t_enter >= exact_range_from &&
        octomapBeyondRange(octomapCentre(Index3(cx, cy, cz), res), origin, max_range_sq)) {
      return stopAt(false);
    }
    if (crosses) {
      const Index3 c(cx, cy, cz);
      const VoxelBlock* b = nullptr;
      if (slot >= 0) {
        slot = store_->neighborSlot(static_cast<std::size_t>(slot), next_block[axis]);
        if (slot >= 0) b = blocks + slot;
      } else {
        b = blockAt(blockIndexOf(c));
        if (table && b != nullptr) slot = b - blocks;
      }
      stops = BlockStops(b, ignore_unknown);
      local = localIndexOf(c);
    } else {
      local += local_step[axis];
    }
    if (!stops.open) {
      const int s = stops.at(local);
      if (s != 0) return stopAt(s == 1);
    }
  }
}

bool ExactRayCaster::castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells,
                             double max_range) const {
  checkRayArguments(origin, direction);
  Eigen::Vector3f e = toEigen(end);
  const bool hit = cast(toEigen(origin), toEigen(direction), &e, ignore_unknown_cells, max_range);
  end = toPoint3d(e);
  return hit;
}

std::vector<RayAnswer> ExactRayCaster::castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const {
  checkQueries(rays);
  return castAll(rays, [&](const tbb::blocked_range<std::size_t>& r, std::vector<RayAnswer>* out) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      RayAnswer& a = (*out)[i];
      a.hit = cast(rays[i].origin, rays[i].direction, &a.end, ignore_unknown_cells,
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

std::vector<RayAnswer> EmbreeRayCaster::castRays(std::span<const RayQuery> rays,
                                                 bool ignore_unknown_cells) const {
  requireIgnoreUnknown(ignore_unknown_cells);
  checkQueries(rays);
  return castAll(rays, [&](const tbb::blocked_range<std::size_t>& r, std::vector<RayAnswer>* out) {
    VoxelAccessor accessor(*store_);
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      cast(accessor, rays[i].origin, rays[i].direction, rays[i].max_range, &(*out)[i]);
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
