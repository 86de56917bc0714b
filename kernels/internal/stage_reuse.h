// The stencil stages (normals, edges, boundary filter) run over some block slots only, and there over
// some voxels, taking the previous run's output for the others: the incremental pipeline
// (frontier_tracker.h) recomputes the voxels whose input changed and keeps the rest. A voxel's output
// depends only on the store within the stage's halo of it, so a voxel whose halo did not change since
// the previous run has the same output, and copying it gives what a full run gives.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <tsl/robin_map.h>

#include <surfront/core/parallel.h>
#include <surfront/kernels/boundary_filter.h>
#include <surfront/kernels/edges.h>
#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/normals.h>
#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

using SlotMasks = tsl::robin_map<std::uint32_t, BlockMask>;  // masks of some slots, by slot

// Which slots of the store a stage recomputes: those flagged in `dirty`, and every slot at or beyond
// prior_slots or the length of `dirty` (blocks added since the previous run). In a recomputed slot
// older than prior_slots, `voxels` (when given) names the voxels whose output is recomputed; the
// others keep their previous output.
struct StageReuse {
  const std::vector<std::uint8_t>* dirty = nullptr;
  std::size_t prior_slots = 0;        // the store's block count at the previous run
  const SlotMasks* voxels = nullptr;  // nullptr, or a slot missing from it: every voxel of the slot

  [[nodiscard]] bool recompute(std::size_t slot) const {
    return dirty == nullptr || slot >= prior_slots || slot >= dirty->size() || (*dirty)[slot] != 0;
  }
  // The voxels of recomputed slot `slot` to recompute; nullptr: all of them.
  [[nodiscard]] const BlockMask* which(std::size_t slot) const {
    if (voxels == nullptr || slot >= prior_slots) return nullptr;
    const auto it = voxels->find(static_cast<std::uint32_t>(slot));
    return it == voxels->end() ? nullptr : &it->second;
  }
};

// The voxels of a slot a reusing stage recomputes, for an op: nullptr (every voxel) without reuse.
[[nodiscard]] inline const BlockMask* recomputedVoxels(const StageReuse* reuse, std::size_t slot) {
  return reuse == nullptr ? nullptr : reuse->which(slot);
}

// The store's slots that `reuse` recomputes, ascending.
[[nodiscard]] inline std::vector<std::size_t> recomputedSlots(const VoxelStore& store, const StageReuse& reuse) {
  std::vector<std::size_t> out;
  for (std::size_t s = 0; s < store.blockCount(); ++s)
    if (reuse.recompute(s)) out.push_back(s);
  return out;
}

// Slots per range where a reusing stage walks all the store's slots (copies, masks): a few
// instructions a slot, so a range is large and a map of a few thousand blocks is one range (on the
// FarGrowth benchmark's 3588 blocks, seven ranges of 512 on two threads were slower than one).
inline constexpr std::size_t kReuseSlotRange = 8192;

// Listed slots below which a reusing stage stays on the calling thread: a few dozen blocks are tens
// of microseconds of work, about what handing ranges to the pool costs, and the normals' fit cache
// (per thread) stays warm on one thread.
inline constexpr std::size_t kParallelListedSlotsFrom = 64;

// Runs a forEachBlock op on the listed slots only, in parallel ranges of `grain` slots when
// `threaded` and there are kParallelListedSlotsFrom or more (each range with its own copy of op, as
// forEachBlock).
template <class Op>
void forEachListedBlock(const VoxelStore& store, const std::vector<std::size_t>& slots, const Op& op, bool threaded,
                        std::size_t grain) {
  const bool parallel = threaded && slots.size() >= kParallelListedSlotsFrom;
  forRanges(slots.size(), grain, parallel, [&](std::size_t first, std::size_t last) {
    Op local = op;
    for (std::size_t i = first; i < last; ++i) local(store.blocks()[slots[i]], slots[i]);
  });
}

// The output of a selection stage (a subset of a base list: the edges of the exposed voxels, the
// frontier of the edges) that ran on the slots `reuse` recomputes only: there, the base voxels whose
// flag is set (flags aligned with the base list, `base` its index); elsewhere, the slot's part of the
// previous output (`previous`, indexed by previous_index), which a slot outside the stage's halo of
// every change keeps. Returns the set in exposed order and writes its index to *index, both from the
// per-slot masks: a kept slot costs its copy only.
[[nodiscard]] inline VoxelSet assembleSelection(const VoxelStore& store, const SlotIndex& base,
                                                const std::vector<Index3>& base_voxels,
                                                const std::vector<Eigen::Vector3f>& base_normals,
                                                const std::vector<std::uint8_t>& flags, const StageReuse& reuse,
                                                const VoxelSet& previous, const SlotIndex& previous_index,
                                                SlotIndex* index, bool threaded) {
  const std::size_t n = store.blockCount();
  std::vector<BlockMask> masks(n);
  forRanges(n, kReuseSlotRange, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      if (!reuse.recompute(s)) {
        masks[s] = previous_index.mask(s);
        continue;
      }
      // Outside the recomputed voxels, the previous membership.
      const BlockMask* which = reuse.which(s);
      std::uint32_t pos = base.begin(s);
      base.mask(s).forEachSet([&](int l) {
        const bool in = which == nullptr || which->test(l) ? flags[pos] != 0 : previous_index.mask(s).test(l);
        ++pos;
        if (in) masks[s].set(l);
      });
    }
  });
  *index = SlotIndex::ofMasks(store, std::move(masks));
  VoxelSet out;
  const std::size_t total = n == 0 ? 0 : index->begin(n - 1) + index->count(n - 1);
  out.voxels.resize(total);
  out.normals.resize(total);
  forRanges(n, kReuseSlotRange, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      const std::uint32_t count = index->count(s);
      if (count == 0) continue;
      std::uint32_t k = index->begin(s);
      if (!reuse.recompute(s)) {
        const std::uint32_t from = previous_index.begin(s);
        std::copy_n(previous.voxels.begin() + from, count, out.voxels.begin() + k);
        std::copy_n(previous.normals.begin() + from, count, out.normals.begin() + k);
        continue;
      }
      std::uint32_t pos = base.begin(s);
      const BlockMask& in = index->mask(s);
      base.mask(s).forEachSet([&](int l) {
        if (in.test(l)) {
          out.voxels[k] = base_voxels[pos];
          out.normals[k] = base_normals[pos];
          ++k;
        }
        ++pos;
      });
    }
  });
  return out;
}

// computeNormals, recomputing only the slots (and voxels) `reuse` names; the rest are kept from
// `previous` (computeNormals of the store before its last edits, whose exposed voxels in those slots
// are unchanged), whose arrays it takes over and rearranges in place (its index is only read).
[[nodiscard]] SurfaceNormals computeNormalsReusing(const VoxelStore& store, const NormalParams& params,
                                                   SurfaceNormals&& previous, const StageReuse& reuse,
                                                   bool threaded = true);

// detectEdges, recomputing only the slots `reuse` names; elsewhere a slot's edges are the previous
// ones (previous_edges, indexed by previous_index). Writes the edges' SlotIndex to *index.
[[nodiscard]] VoxelSet detectEdgesReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                          const EdgeParams& params, const VoxelSet& previous_edges,
                                          const SlotIndex& previous_index, const StageReuse& reuse,
                                          SlotIndex* index, bool threaded = true);

// filterBoundary, recomputing only the slots `reuse` names; elsewhere a slot's frontier voxels are the
// previous ones (previous_frontier, indexed by previous_index). `edge_index` is the SlotIndex of
// `edges` on `store`. Writes the frontier's SlotIndex to *index.
[[nodiscard]] VoxelSet filterBoundaryReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                             const VoxelSet& edges, const SlotIndex& edge_index,
                                             const BoundaryParams& params, const VoxelSet& previous_frontier,
                                             const SlotIndex& previous_index, const StageReuse& reuse,
                                             SlotIndex* index, bool threaded = true);

}  // namespace surfront
