// The stencil stages (normals, edges, boundary filter) run over some block slots only, taking the
// previous run's output for the others: the incremental pipeline (frontier_tracker.h) recomputes the
// blocks whose input changed and keeps the rest. A slot's output depends only on the store within the
// stage's halo of the block, so a slot whose halo did not change since the previous run has the same
// output, and copying it gives what a full run gives.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <surfront/kernels/boundary_filter.h>
#include <surfront/kernels/edges.h>
#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/normals.h>
#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Which slots of the store a stage recomputes: those flagged in `dirty`, and every slot at or beyond
// its length (blocks added since the previous run). The previous run's output comes with the index of
// its voxels by slot (SlotIndex, built on the store as it was then: only its per-slot arrays are read).
struct StageReuse {
  const std::vector<std::uint8_t>* dirty = nullptr;

  [[nodiscard]] bool recompute(std::size_t slot) const {
    return dirty == nullptr || slot >= dirty->size() || (*dirty)[slot] != 0;
  }
};

// A forEachBlock op that runs `op` on the slots `reuse` recomputes and `copy(slot)` on the others.
template <class Op, class Copy>
struct ReuseOp {
  Op op;
  Copy copy;
  StageReuse reuse;
  void operator()(const VoxelBlock& b, std::size_t slot) {
    if (reuse.recompute(slot)) {
      op(b, slot);
    } else {
      copy(slot);
    }
  }
};

// Marks flags[pos] for the voxels of block `slot` listed in `list` (positions from list.begin(slot))
// that `before` listed: the previous output of a selection stage, carried over for a slot it keeps.
inline void carryFlags(const SlotIndex& list, const SlotIndex& before, std::size_t slot, std::uint8_t* flags) {
  if (slot >= before.slotCount()) return;
  const BlockMask& was = before.mask(slot);
  std::uint32_t pos = list.begin(slot);
  list.mask(slot).forEachSet([&](int l) { flags[pos++] = was.test(l) ? 1 : 0; });
}

// computeNormals, recomputing only the slots `reuse` names; the rest are copied from `previous`
// (computeNormals of the store before its last edits, whose exposed voxels in those slots are
// unchanged).
[[nodiscard]] SurfaceNormals computeNormalsReusing(const VoxelStore& store, const NormalParams& params,
                                                   const SurfaceNormals& previous, const StageReuse& reuse,
                                                   bool threaded = true);

// detectEdges, recomputing only the slots `reuse` names; elsewhere an exposed voxel is an edge when it
// was one before (previous_edges: the SlotIndex of the previous edge set).
[[nodiscard]] VoxelSet detectEdgesReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                          const EdgeParams& params, const SlotIndex& previous_edges,
                                          const StageReuse& reuse, bool threaded = true);

// filterBoundary, recomputing only the slots `reuse` names; elsewhere an edge voxel is a frontier voxel
// when it was one before (previous_frontier: the SlotIndex of the previous frontier set).
[[nodiscard]] VoxelSet filterBoundaryReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                             const VoxelSet& edges, const BoundaryParams& params,
                                             const SlotIndex& previous_frontier, const StageReuse& reuse,
                                             bool threaded = true);

}  // namespace surfront
