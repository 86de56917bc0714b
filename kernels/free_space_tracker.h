// The free-space baseline kept up to date as the map changes (docs/design.md §3.8), as
// SurfaceFrontierTracker keeps the surface frontiers: after each batch of edits of a VoxelStore the
// result is the one runFreeSpacePipeline on the store gives, field for field, and only what the
// edits can have changed is recomputed.
//
// Detection redoes the masks of the changed blocks and of their six face neighbours (a voxel's
// frontier membership reads its face neighbours only). The clustering is the tiled greedy of
// clusterFrontiers: a tile's patches depend only on the frontier within the tile and the ring of
// blocks its claims reach, and on the claims that tiles of earlier colours made there. So a tile is
// clustered again when a redone block lies in its reach (that covers the patches' normals too, which
// read the voxels' face neighbours), and, colour by colour, when a tile of an earlier colour whose
// reach overlaps its own claimed other voxels than before. Every other tile keeps its patches.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <tsl/robin_map.h>

#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// What one FreeSpaceFrontierTracker::update did.
struct FreeSpaceUpdate {
  // True when the whole baseline ran: the first update, or a store the tracker does not follow.
  bool full = false;
  std::size_t changed_blocks = 0;     // blocks edited since the previous update
  std::size_t redetected_blocks = 0;  // blocks whose frontier mask was computed again
  std::size_t reclustered_tiles = 0;  // tiles clustered again
  // Stable ids (FreeSpaceFrontierTracker::patchIds) of the patches that appeared and of those that
  // are gone, ascending. A patch whose every field but its position in the list is unchanged keeps
  // its id and is in neither list.
  std::vector<std::uint64_t> added;
  std::vector<std::uint64_t> removed;
  std::vector<StageRecord> stages;  // "detect", "cluster", as runFreeSpacePipeline's
  double total_ms = 0.0;
};

// The first difference between two free-space results (the frontier voxels, the patches field for
// field, the stages' names and counts; times aside), as a short description; empty when they are
// equal. `surfront live --method ff --compare-full` checks the tracker against the full run with it.
[[nodiscard]] std::string freeSpaceDifference(const FreeSpaceResult& a, const FreeSpaceResult& b);

// Follows one VoxelStore (the object given to the first update) through its edits. Not thread-safe;
// the work runs in parallel when `threaded`, and the result is the same for any thread count.
class FreeSpaceFrontierTracker {
 public:
  explicit FreeSpaceFrontierTracker(const FreeSpaceParams& params = {});

  [[nodiscard]] const FreeSpaceParams& params() const { return params_; }

  // Brings the result up to date with `store`. Incremental when `store` is the store of the previous
  // update, edited since only by VoxelStore's edits; otherwise the full baseline. Throws
  // ParameterError when the parameters cannot be used at the store's resolution.
  FreeSpaceUpdate update(const VoxelStore& store, bool threaded = true);

  // The baseline on the store as of the last update: equal, field for field, to runFreeSpacePipeline
  // on it (but for the times). Empty before the first update. An incremental update keeps its output
  // per block and per tile; the first call after it writes the lists (O(result); the store is not
  // read, so it need not be alive then).
  [[nodiscard]] const FreeSpaceResult& result() const;
  // Per patch of result(), an id that stays with it across updates while it is unchanged.
  [[nodiscard]] const std::vector<std::uint64_t>& patchIds() const;
  // result().frontier.size() and result().patches.size(), without writing the lists.
  [[nodiscard]] std::size_t frontierCount() const { return frontier_count_; }
  [[nodiscard]] std::size_t patchCount() const { return patch_count_; }

  // Forgets the followed store: the next update runs the full baseline.
  void reset();

 private:
  // The patches one tile seeded, in seed order, with their stable ids.
  struct Tile {
    Index3 coord = Index3::Zero();
    std::size_t first_slot = 0;  // the lowest slot of the tile's frontier blocks: its place in the order
    std::vector<FrontierPatch> patches;
    std::vector<std::uint64_t> ids;
  };

  FreeSpaceUpdate runFull(const VoxelStore& store, bool threaded);
  // result_ and ids_ from masks_ and tiles_: the frontier in slot order, the patches in
  // clusterFrontiers' order (colour, first slot, seed).
  void assemble() const;
  [[nodiscard]] std::size_t firstSlot(const VoxelStore& store, const Index3& tile, int tile_blocks) const;

  FreeSpaceParams params_;
  mutable FreeSpaceResult result_;
  mutable std::vector<std::uint64_t> ids_;
  mutable bool assembled_ = true;  // result_ and ids_ are those of the last update
  bool threaded_ = true;           // the last update's, for assemble()
  std::size_t frontier_count_ = 0, patch_count_ = 0;
  std::uint64_t next_id_ = 0;
  std::vector<BlockMask> masks_;    // per slot, the frontier voxels
  std::vector<BlockMask> seen_known_;  // per slot, the known voxels as of the last update
  std::vector<Index3> block_index_;  // per slot, the block's index
  tsl::robin_map<std::uint64_t, Tile, BlockKeyHash> tiles_;  // the tiles with patches, by packed coordinates
  // The followed store as of the last update.
  const VoxelStore* store_ = nullptr;
  std::uint64_t version_ = 0;
  std::size_t block_count_ = 0;
};

}  // namespace surfront
