// Drop-in replacements for octomap::OcTree::castRay and computeRayKeys (DESIGN.md §5).
//
// ExactRayCaster walks the VoxelStore with OctoMap's own DDA arithmetic (voxel_traversal.h), so it
// visits the same cells and returns the same answer and end point as OcTree::castRay on the tree the
// store was converted from. EmbreeRayCaster answers occupancy-only queries (ignoreUnknownCells = true)
// by tracing the Visibility scene; it agrees with OctoMap except on rays that graze voxel edges and
// corners, where the two resolve the tie differently.
//
// Arguments OctoMap leaves undefined get a ParameterError: NaN or infinite coordinates in origin or
// direction. Everything else behaves as OctoMap documents: an origin outside the key range returns
// false and leaves `end` unchanged; a zero direction returns false and leaves `end` unchanged after
// the origin's cell was checked (an occupied origin cell still returns true); maxRange <= 0 means
// unlimited.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <octomap/OcTreeKey.h>
#include <octomap/octomap_types.h>

#include "visibility.h"
#include "voxel_store.h"
#include "voxel_traversal.h"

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

// How ExactRayCaster::castRays walks its rays. scalar: one ray after another (castRay's loop);
// avx512: eight rays at once in AVX-512 lanes, which answer exactly as the scalar loop does (x86-64
// CPUs with AVX-512 F, VL and DQ); automatic: avx512 where the CPU has it, else scalar.
enum class RayLanes { automatic, scalar, avx512 };

// Whether this CPU (and this build) runs `lanes`.
[[nodiscard]] bool rayLanesAvailable(RayLanes lanes);

class ExactRayCaster {
 public:
  // Keeps a reference: the store must outlive the caster. The caster indexes the store's blocks when
  // it is made; after an edit of the store make a new one (casting throws std::logic_error).
  // ParameterError where !rayLanesAvailable(lanes).
  explicit ExactRayCaster(const VoxelStore& store, RayLanes lanes = RayLanes::automatic);

  // OcTree::castRay on the store, with its exact semantics: true when an occupied cell is hit, `end`
  // its centre; an Unknown cell stops the ray (false, `end` its centre) unless ignored; the origin's
  // cell counts; beyond maxRange (> 0) the ray stops at the first cell whose centre lies farther,
  // returning false with `end` that centre. Thread-safe.
  [[nodiscard]] bool castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells = false,
                             double max_range = -1.0) const;

  // castRay for each query, in parallel over rays. The answers do not depend on the lanes.
  [[nodiscard]] std::vector<RayAnswer> castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const;
  // Whether castRays runs rays in AVX-512 lanes: the lanes asked for, and the dense block table
  // (denseBlockTable) that the lanes read. Rays with no range, or one of more than 2048 cells, take
  // the scalar loop, whose jumps across open blocks pay on such stretches; so do directions too short
  // to normalise to length 1 (octomapNormalizesToUnit).
  [[nodiscard]] bool usesLanes() const { return lanes_ && denseBlockTable(); }

  [[nodiscard]] double resolution() const { return store_->resolution(); }
  // True when blocks are found in a dense table of the blocks' bounding box, false when the box is
  // too sparse for one (far-apart blocks) and the store's hash map is asked. The answers are the same.
  [[nodiscard]] bool denseBlockTable() const { return !grid_.empty(); }

 private:
  // What a ray's origin alone decides, shared by the rays of a batch that start at the same point.
  struct OriginCell {
    bool inside = false;     // in OctoMap's key range
    Index3 cell = Index3::Zero();
    std::int32_t slot = -1;  // of the cell's block
    int stop = 0;            // 1: the cell is occupied, 2: Unknown and not ignored, 0: neither
  };
  [[nodiscard]] OriginCell originCell(const Eigen::Vector3f& origin, bool ignore_unknown) const;
  // castRay from `origin`, whose originCell is `from`.
  bool cast(const OriginCell& from, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
            Eigen::Vector3f* end, bool ignore_unknown, double max_range) const;
  // castRays through the AVX-512 lanes (ray_cast_lanes.inc); only where usesLanes().
  [[nodiscard]] std::vector<RayAnswer> castLanes(std::span<const RayQuery> rays,
                                                 bool ignore_unknown_cells) const;
  // Throws std::logic_error when the store changed since the caster was made.
  void checkCurrent() const;
  // The slot of the block at a block index, -1 when absent (all Unknown).
  [[nodiscard]] std::int32_t slotAt(const Index3& block_index) const;

  const VoxelStore* store_;
  bool lanes_ = false;     // castRays may use the AVX-512 lanes
  std::uint64_t version_;  // the store's version when the blocks were indexed
  Index3 lo_;  // block-index bounds of the store's blocks: outside them every cell is Unknown
  Index3 hi_;
  // Per slot: kHasOccupied, kHasUnknown. A ray ignoring Unknown cells crosses a block without
  // kHasOccupied, any other ray one with neither, without a test per cell.
  std::vector<std::uint8_t> flags_;
  // The slot of every block index in [lo_, hi_] (x fastest; -1: absent), when that box is small
  // enough (see the constructor); empty otherwise, and the store's hash map is asked instead.
  std::vector<std::int32_t> grid_;
  int grid_nx_ = 0;
  int grid_nxy_ = 0;
};

class EmbreeRayCaster {
 public:
  // Keeps references to both; `visibility` must be the scene of `store` (kept up to date).
  EmbreeRayCaster(const VoxelStore& store, const Visibility& visibility);

  // castRay for occupancy-only queries: `ignore_unknown_cells` must be true (the scene holds
  // surfaces, not unknown space), else ParameterError. Hit, miss and the hit cell are OctoMap's up
  // to grazing ties. On a miss `end` is the centre of the cell containing the point where the ray
  // leaves maxRange (or OctoMap's key range), which may differ from OctoMap's end by a cell.
  [[nodiscard]] bool castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells = false,
                             double max_range = -1.0) const;

  [[nodiscard]] std::vector<RayAnswer> castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const;

 private:
  // castRay into `answer`, whose `end` is left unchanged where castRay leaves it.
  void cast(VoxelAccessor& accessor, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
            double max_range, RayAnswer* answer) const;

  const VoxelStore* store_;
  const Visibility* visibility_;
};

// OcTreeBaseImpl::computeRayKeys(origin, end, ray) at `resolution`: the cells from origin's up to
// but excluding end's (none when they share a cell). False, `ray` empty, when either point lies
// outside the key range. Throws ParameterError for non-finite coordinates, and when the ray has
// more keys than a KeyRay holds (OctoMap would overrun it).
[[nodiscard]] bool computeRayKeys(const octomap::point3d& origin, const octomap::point3d& end,
                                  double resolution, octomap::KeyRay& ray);
// The same cells as voxel indices, appended to `cells` after clearing it.
[[nodiscard]] bool computeRayKeys(const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                  double resolution, std::vector<Index3>* cells);

[[nodiscard]] inline Eigen::Vector3f toEigen(const octomap::point3d& p) {
  return Eigen::Vector3f(p.x(), p.y(), p.z());
}
[[nodiscard]] inline octomap::point3d toPoint3d(const Eigen::Vector3f& p) {
  return octomap::point3d(p.x(), p.y(), p.z());
}

}  // namespace surfront
