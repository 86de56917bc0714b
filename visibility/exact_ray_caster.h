// A drop-in replacement for octomap::OcTree::castRay on the voxel store (the exact back end).
//
// ExactRayCaster walks the VoxelStore with OctoMap's own DDA arithmetic (map/voxel_traversal.h), so it
// visits the same cells and returns the same answer and end point as OcTree::castRay on the tree the
// store was converted from. Argument handling: ray_query.h.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <octomap/octomap_types.h>

#include <surfront/map/voxel_store.h>
#include <surfront/map/voxel_traversal.h>
#include <surfront/visibility/ray_query.h>

namespace surfront {

// How ExactRayCaster::castRays walks its rays. kScalar: one ray after another (castRay's loop);
// kAvx512: eight rays at once in AVX-512 lanes, which answer exactly as the scalar loop does (x86-64
// CPUs with AVX-512 F, VL and DQ); kAutomatic: kAvx512 where the CPU has it, else kScalar.
enum class RayLanes { kAutomatic, kScalar, kAvx512 };

// Whether this CPU (and this build) runs `lanes`.
[[nodiscard]] bool rayLanesAvailable(RayLanes lanes);

class ExactRayCaster {
 public:
  // Keeps a reference: the store must outlive the caster. The caster indexes the store's blocks when
  // it is made; after an edit of the store call update() (or make a new one): casting before that
  // throws std::logic_error, since the index would be stale. ParameterError where
  // !rayLanesAvailable(lanes).
  explicit ExactRayCaster(const VoxelStore& store, RayLanes lanes = RayLanes::kAutomatic);

  // Brings the caster up to date with the store's edits (setState, fillBox, adoptBlocks) since it
  // was made or last updated, so that a map edited between casts need not be indexed again in full:
  // only the blocks changed since (VoxelStore::changedSince) are read, and only the blocks added are
  // entered into the block table. Where an added block falls outside the table's box the table is
  // made again over the blocks' box, with room on the sides it grew past so that a growing map
  // remakes it only now and then, or given up for the store's hash map where a new caster would ask
  // that (denseBlockTable). Afterwards every query answers as a new caster on the store would.
  // Returns the number of blocks it read: 0 when the store is unchanged. A store whose version went
  // back, or whose added blocks are not among the changed ones (assigned over from another store),
  // is indexed again in full. Must not run alongside a query.
  std::size_t update();

  // OcTree::castRay on the store, with its exact semantics: true when an occupied cell is hit, `end`
  // its centre; an Unknown cell stops the ray (false, `end` its centre) unless ignored; the origin's
  // cell counts; beyond maxRange (> 0) the ray stops at the first cell whose centre lies farther,
  // returning false with `end` that centre. Thread-safe.
  [[nodiscard]] bool castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells = false,
                             double max_range = -1.0) const;

  // castRay for each query, in parallel over rays. The answers do not depend on the lanes.
  // RayBatchError (a ParameterError) where an origin or a direction holds a NaN or an infinity.
  [[nodiscard]] std::vector<RayAnswer> castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const;
  // The same on rays read in place, answers written in place: answer i of castRays on the view's
  // queries goes to `answers` at i (ray_query.h). The same loop, lanes included; errors as above
  // (checkRayBatch), thrown before any answer is written.
  void castRays(const RayBatchView& rays, const RayAnswerView& answers,
                bool ignore_unknown_cells) const;
  // Whether castRays runs rays in AVX-512 lanes: the lanes asked for, and the dense block table
  // (denseBlockTable) that the lanes read. Rays with no range, or one of more than 2048 cells, take
  // the scalar loop, whose jumps across open blocks pay on such stretches; so do directions too short
  // to normalise to length 1 (octomapNormalizesToUnit).
  [[nodiscard]] bool usesLanes() const { return lanes_ && denseBlockTable(); }

  [[nodiscard]] double resolution() const { return store_->resolution(); }
  // True when blocks are found in a dense table of the blocks' bounding box (with room around it
  // after an update), false when the box is too sparse for one (far-apart blocks) and the store's
  // hash map is asked. The answers are the same.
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
  // Both castRays, once their arguments are checked: the rays of `rays` (internal/ray_batch.h's
  // QueryRays or ViewRays), the answers to answers.set(i, answer).
  template <class Rays, class Answers>
  void castBatch(const Rays& rays, const Answers& answers, bool ignore_unknown_cells) const;
  // castBatch through the AVX-512 lanes (internal/exact_ray_caster_lanes.inc); only where usesLanes().
  template <class Rays, class Answers>
  void castLanes(const Rays& rays, const Answers& answers, bool ignore_unknown_cells) const;
  // Throws std::logic_error when the store changed since the caster was made or updated.
  void checkCurrent() const;
  // Whether a dense table of block slots over the block-index box [lo, hi] is small enough for the
  // store's block count (else the store's hash map is asked).
  [[nodiscard]] bool denseTableFits(const Index3& lo, const Index3& hi) const;
  // Makes the table over [lo, hi], which holds every block, and enters every block.
  void placeTable(const Index3& lo, const Index3& hi);
  // Enters the blocks of slots [begin, end) into the table.
  void enterBlocks(std::size_t begin, std::size_t end);
  // The slot of the block at a block index, -1 when absent (all Unknown).
  [[nodiscard]] std::int32_t slotAt(const Index3& block_index) const;

  const VoxelStore* store_;
  bool lanes_ = false;     // castRays may use the AVX-512 lanes
  std::uint64_t version_;  // the store's version when the blocks were indexed
  // Block-index bounds outside which every cell is Unknown: the table's box where there is one (it
  // may hold room around the blocks' box, for update), else the blocks' box.
  Index3 lo_;
  Index3 hi_;
  Index3 blocks_lo_;  // block-index bounds of the store's blocks
  Index3 blocks_hi_;
  // Per slot: kHasOccupied, kHasUnknown. A ray ignoring Unknown cells crosses a block without
  // kHasOccupied, any other ray one with neither, without a test per cell.
  std::vector<std::uint8_t> flags_;
  // The slot of every block index in [lo_, hi_] (x fastest; -1: absent), when that box is small
  // enough (denseTableFits); empty otherwise, and the store's hash map is asked instead. Slots, not
  // block pointers: the store's block vector may move on an edit.
  std::vector<std::int32_t> grid_;
  int grid_nx_ = 0;
  int grid_nxy_ = 0;
};

}  // namespace surfront
