// Free-space frontiers (docs/design.md §4): the baseline the surface frontiers are compared against
// (paper §V-A). A free-space frontier voxel is a Free voxel with at least one Unknown face neighbour.
#pragma once

#include <cstdint>
#include <vector>

#include <surfront/map/voxel_store.h>

namespace surfront {

// Per block of the store (aligned with its slots), the mask of its free-space frontier voxels.
// Computed with word operations on the known/occupied masks: each 64-bit word is one z-slice of the
// block, so the six face neighbours' knownness is a shift of the same or an adjacent word, and only
// the border bits come from the neighbouring blocks.
[[nodiscard]] std::vector<BlockMask> freeSpaceFrontierMasks(const VoxelStore& store,
                                                            bool threaded = true);

// The free-space frontier mask of the block in `slot` alone: it reads the block and its six face
// neighbours (the incremental baseline, free_space_tracker.h, redoes the blocks around an edit).
[[nodiscard]] BlockMask freeSpaceFrontierMask(const VoxelStore& store, std::size_t slot);

// The voxels of per-slot masks (aligned with the store's slots) in (block slot, local index) order.
[[nodiscard]] std::vector<Index3> maskedVoxels(const VoxelStore& store, const std::vector<BlockMask>& masks,
                                               bool threaded = true);

// The free-space frontier voxels in (block slot, local index) order, so the list is the same for any
// thread count. Parallel over blocks when `threaded`.
[[nodiscard]] std::vector<Index3> detectFreeSpaceFrontiers(const VoxelStore& store,
                                                           bool threaded = true);

}  // namespace surfront
