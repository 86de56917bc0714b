// The stencil stages (normals, edges, boundary filter) run over some block slots only, and there over
// some voxels, taking the previous run's output for the others: the incremental pipeline
// (frontier_tracker.h) recomputes the voxels whose input changed and keeps the rest. A voxel's output
// depends only on the store within the stage's halo of it, so a voxel whose halo did not change since
// the previous run has the same output, and copying it gives what a full run gives.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

#include <tsl/robin_map.h>

#include <surfront/core/parallel.h>
#include <surfront/core/relayout.h>
#include <surfront/kernels/boundary_filter.h>
#include <surfront/kernels/edges.h>
#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/normals.h>
#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Masks of some slots, by slot: the (slot, mask) entries in a vector, in the order their slots were
// first given (which is the order of iteration), found through a hash of slot to entry. An update
// makes a few dozen of these over tens of blocks each; with the masks out of the hash table its
// buckets are small, so making and probing it costs little.
class SlotMasks {
 public:
  using Entry = std::pair<std::uint32_t, BlockMask>;
  using const_iterator = std::vector<Entry>::const_iterator;

  // The slot's mask, an empty one made when it has none. The reference lasts until the next entry is
  // made (the entries are a vector).
  BlockMask& operator[](std::uint32_t slot) {
    const auto [it, made] = index_.try_emplace(slot, static_cast<std::uint32_t>(entries_.size()));
    if (made) entries_.emplace_back(slot, BlockMask{});
    return entries_[it->second].second;
  }
  // Gives the slot mask m unless it has one.
  void emplace(std::uint32_t slot, const BlockMask& m) {
    if (index_.try_emplace(slot, static_cast<std::uint32_t>(entries_.size())).second) entries_.emplace_back(slot, m);
  }
  // The slot's entry, end() when it has none.
  [[nodiscard]] const_iterator find(std::uint32_t slot) const {
    const auto it = index_.find(slot);
    return it == index_.end() ? entries_.end() : entries_.begin() + it->second;
  }
  // The slot's mask, which must exist.
  [[nodiscard]] const BlockMask& at(std::uint32_t slot) const { return entries_[index_.at(slot)].second; }
  [[nodiscard]] const_iterator begin() const { return entries_.begin(); }
  [[nodiscard]] const_iterator end() const { return entries_.end(); }
  [[nodiscard]] std::size_t size() const { return entries_.size(); }
  [[nodiscard]] bool empty() const { return entries_.empty(); }
  void reserve(std::size_t n) {
    entries_.reserve(n);
    index_.reserve(n);
  }

 private:
  std::vector<Entry> entries_;
  tsl::robin_map<std::uint32_t, std::uint32_t> index_;
};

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
  const std::size_t n = store.blockCount();
  const std::size_t flagged = reuse.dirty == nullptr ? 0 : std::min({n, reuse.prior_slots, reuse.dirty->size()});
  // The flags eight at a time: a few slots of thousands are set.
  const std::uint8_t* d = flagged == 0 ? nullptr : reuse.dirty->data();
  std::size_t s = 0;
  for (; s + 8 <= flagged; s += 8) {
    std::uint64_t word = 0;
    std::memcpy(&word, d + s, 8);
    if (word == 0) continue;
    for (std::size_t k = s; k < s + 8; ++k)
      if (d[k] != 0) out.push_back(k);
  }
  for (; s < flagged; ++s)
    if (d[s] != 0) out.push_back(s);
  for (; s < n; ++s) out.push_back(s);
  return out;
}

// The runs of a list (indexed by `before`) that stay through an edit: the ranges of slots between the
// rewritten ones (ascending), with their positions in the list before. Once the index is edited,
// place() sets their positions after, and moveKeptRanges moves each range's runs as one block.
struct KeptRuns {
  std::vector<std::pair<std::size_t, std::size_t>> slots;  // [first, last) slot ranges
  std::vector<KeptRange> moves;

  KeptRuns(const SlotIndex& before, const std::vector<std::size_t>& rewritten)
      : slots(keptSlotRanges(before.slotCount(), rewritten)), moves(slots.size()) {
    const auto at = [&](std::size_t s) { return s < before.slotCount() ? before.begin(s) : before.size(); };
    for (std::size_t i = 0; i < slots.size(); ++i)
      moves[i] = {at(slots[i].first), 0, at(slots[i].second) - at(slots[i].first)};
  }
  void place(const SlotIndex& after) {
    for (std::size_t i = 0; i < slots.size(); ++i) moves[i].to = after.begin(slots[i].first);
  }
};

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
// frontier of the edges) that ran on the slots `redo` only (recomputedSlots(store, reuse)): there,
// the base voxels whose flag is set (flags aligned with the base list, `base` its index); elsewhere,
// the slot's part of the previous output (`previous`, indexed by previous_index), which a slot outside
// the stage's halo of every change keeps. The previous output and its index are taken over and brought
// to the new layout in place (what moves is what shifted). Returns the set in exposed order and writes
// its index to *index. When `changed` is given, it receives, per slot, the voxels whose membership or
// normal differs from the previous output (only recomputed slots can have one).
[[nodiscard]] inline VoxelSet assembleSelection(const VoxelStore& store, const SlotIndex& base,
                                                const std::vector<Index3>& base_voxels,
                                                const std::vector<Eigen::Vector3f>& base_normals,
                                                const std::vector<std::uint8_t>& flags, const StageReuse& reuse,
                                                const std::vector<std::size_t>& redo, VoxelSet&& previous,
                                                SlotIndex&& previous_index, SlotIndex* index, SlotMasks* changed) {
  const std::size_t before = previous_index.slotCount();
  // The recomputed slots' new masks: outside the recomputed voxels, the previous membership.
  std::vector<BlockMask> masks(redo.size());
  for (std::size_t i = 0; i < redo.size(); ++i) {
    const std::size_t s = redo[i];
    const BlockMask* which = reuse.which(s);
    const BlockMask was = s < before ? previous_index.mask(s) : BlockMask{};
    std::uint32_t pos = base.begin(s);
    base.mask(s).forEachSet([&](int l) {
      const bool in = which == nullptr || which->test(l) ? flags[pos] != 0 : was.test(l);
      ++pos;
      if (in) masks[i].set(l);
    });
    if (changed == nullptr) continue;
    BlockMask d;
    for (int w = 0; w < kMaskWords; ++w) d.words[w] = was.words[w] ^ masks[i].words[w];
    if (s < before) {
      // Listed both times: compare the normals.
      const SlotIndex::BlockView old_view = previous_index.viewOfSlot(s), base_view = base.viewOfSlot(s);
      BlockMask both;
      for (int w = 0; w < kMaskWords; ++w) both.words[w] = was.words[w] & masks[i].words[w];
      both.forEachSet([&](int l) {
        if (previous.normals[old_view.position(l)] != base_normals[base_view.position(l)]) d.set(l);
      });
    }
    if (d.any()) changed->emplace(static_cast<std::uint32_t>(s), d);
  }
  // The slots between the recomputed ones keep their runs.
  KeptRuns kept(previous_index, redo);
  *index = SlotIndex::edited(store, std::move(previous_index), redo, masks);
  kept.place(*index);
  VoxelSet out = std::move(previous);
  moveKeptRanges(kept.moves, index->size(), out.voxels, out.normals);
  for (const std::size_t s : redo) {
    std::uint32_t k = index->begin(s), pos = base.begin(s);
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
  return out;
}

// computeNormals, recomputing only the slots (and voxels) `reuse` names; the rest are kept from
// `previous` (computeNormals of the store before its last edits, whose exposed voxels in those slots
// are unchanged), whose arrays it takes over and rearranges in place (its index is only read).
[[nodiscard]] SurfaceNormals computeNormalsReusing(const VoxelStore& store, const NormalParams& params,
                                                   SurfaceNormals&& previous, const StageReuse& reuse,
                                                   bool threaded = true);

// detectEdges, recomputing only the slots `reuse` names; elsewhere a slot's edges are the previous
// ones (previous_edges, indexed by previous_index, both taken over). Writes the edges' SlotIndex to
// *index.
[[nodiscard]] VoxelSet detectEdgesReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                          const EdgeParams& params, VoxelSet&& previous_edges,
                                          SlotIndex&& previous_index, const StageReuse& reuse, SlotIndex* index,
                                          bool threaded = true);

// filterBoundary, recomputing only the slots `reuse` names; elsewhere a slot's frontier voxels are the
// previous ones (previous_frontier, indexed by previous_index, both taken over). `edge_index` is the
// SlotIndex of `edges` on `store`. Writes the frontier's SlotIndex to *index and, per slot, the
// frontier voxels that appeared, went or changed their normal to *changed.
[[nodiscard]] VoxelSet filterBoundaryReusing(const VoxelStore& store, const SurfaceNormals& normals,
                                             const VoxelSet& edges, const SlotIndex& edge_index,
                                             const BoundaryParams& params, VoxelSet&& previous_frontier,
                                             SlotIndex&& previous_index, const StageReuse& reuse,
                                             SlotIndex* index, SlotMasks* changed, bool threaded = true);

}  // namespace surfront
