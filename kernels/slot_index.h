// Positions of voxels in a per-voxel array kept in exposed-voxel order (the exposed list itself, or a
// subset such as the edges), by block slot and bit rank: no hash lookup per voxel.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <span>
#include <vector>

#include <surfront/map/voxel_store.h>

namespace surfront {

// Bit count without a library call: with -mpopcnt (SURFRONT_POPCNT, the default on x86-64) the
// instruction; without it, std::popcount would be a call into libgcc in the kernels' inner loops, so
// the SWAR count instead.
[[nodiscard]] inline int bitCount(std::uint64_t x) {
#if defined(__POPCNT__)
  return std::popcount(x);
#else
  x = x - ((x >> 1) & 0x5555555555555555ULL);
  x = (x & 0x3333333333333333ULL) + ((x >> 2) & 0x3333333333333333ULL);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0fULL;
  return static_cast<int>((x * 0x0101010101010101ULL) >> 56);
#endif
}

// Position of every voxel of a list in exposed-voxel order (the exposed list itself, or a subset such
// as the edges), found from a block pointer and a local index by a popcount: the list holds each
// block's voxels together and in increasing local index, so a voxel's position is its block's first
// position plus the number of listed voxels before it in the block.
class SlotIndex {
 public:
  // An index of no list, built for no store.
  SlotIndex() = default;
  // `voxels` must be grouped by block, in increasing local index inside each block (the store's
  // exposed order, or a subset of it), and name only voxels of existing blocks; otherwise
  // std::invalid_argument. One hash lookup per block run; the list is scanned and the masks filled
  // in parallel when `threaded` (the index is the same either way).
  SlotIndex(const VoxelStore& store, const std::vector<Index3>& voxels, bool threaded = true);
  // The index of a list that holds, slot by slot in increasing slot order, the voxels of masks[slot]
  // in increasing local index (masks.size() == store.blockCount(), else std::invalid_argument): one
  // pass over the slots, none over the voxels. The store's own exposed list is such a list
  // (VoxelStore::exposedMasks()).
  [[nodiscard]] static SlotIndex ofMasks(const VoxelStore& store, std::span<const BlockMask> masks);
  // The same, taking the masks over.
  [[nodiscard]] static SlotIndex ofMasks(const VoxelStore& store, std::vector<BlockMask>&& masks);
  // The index `previous` becomes when the masks of `slots` (ascending) change to `masks` (aligned
  // with `slots`) and the store gained blocks (their slots, past previous.slotCount(), empty unless
  // listed): previous's arrays taken over, the positions rewritten from the first listed slot on
  // only. Equal to ofMasks of the edited masks. std::invalid_argument when the store has fewer blocks
  // than `previous` covers, a slot is out of range or out of order, or the spans differ in length.
  [[nodiscard]] static SlotIndex edited(const VoxelStore& store, SlotIndex&& previous,
                                        std::span<const std::size_t> slots, std::span<const BlockMask> masks);

  // True when built over this store object's blocks (not a copy of it).
  [[nodiscard]] bool builtFor(const VoxelStore& store) const {
    return base_ == store.blocks().data() && masks_.size() == store.blockCount();
  }
  // Per block slot of the store: the mask of its listed voxels, the position of its first listed
  // voxel (of an empty slot: past the listed voxels of the slots before it, which for a list in slot
  // order is where its voxels would go), whether it has none, and how many it has.
  [[nodiscard]] const BlockMask& mask(std::size_t slot) const { return masks_[slot]; }
  [[nodiscard]] std::uint32_t begin(std::size_t slot) const { return word_begin_[slot][0]; }
  [[nodiscard]] bool empty(std::size_t slot) const { return count_[slot] == 0; }
  [[nodiscard]] std::uint32_t count(std::size_t slot) const { return count_[slot]; }
  // The length of the list.
  [[nodiscard]] std::size_t size() const { return size_; }
  // The number of slots it covers (the store's block count when it was built).
  [[nodiscard]] std::size_t slotCount() const { return masks_.size(); }
  // The slot of a block of the store the index was built for (b must not be nullptr).
  [[nodiscard]] std::size_t slotOf(const VoxelBlock* b) const {
    return static_cast<std::size_t>(b - base_);
  }
  // Position of voxel `local` of block b in the list, or -1 (b may be nullptr).
  [[nodiscard]] std::int64_t find(const VoxelBlock* b, int local) const { return view(b).find(local); }
  // Whether voxel `local` of block b is listed (b may be nullptr).
  [[nodiscard]] bool contains(const VoxelBlock* b, int local) const {
    return b != nullptr && masks_[slotOf(b)].test(local);
  }

  // The listed voxels of one block, for many lookups in it without the slot arithmetic.
  struct BlockView {
    const BlockMask* mask = nullptr;  // nullptr: no block
    const std::uint32_t* word_begin = nullptr;

    // Position of voxel `local` of the block in the list, or -1.
    [[nodiscard]] std::int64_t find(int local) const {
      if (mask == nullptr || !mask->test(local)) return -1;
      return position(local);
    }
    // Position of voxel `local`, which must be listed (its bit set).
    [[nodiscard]] std::uint32_t position(int local) const {
      const int w = local >> 6;
      const std::uint64_t below = (std::uint64_t{1} << (local & 63)) - 1;
      return word_begin[w] + static_cast<std::uint32_t>(bitCount(mask->words[w] & below));
    }
  };
  // The view of the listed voxels of the block in `slot` (< slotCount()); usable after the store's
  // blocks moved (an edit), as it does not go through a block pointer.
  [[nodiscard]] BlockView viewOfSlot(std::size_t slot) const { return {&masks_[slot], word_begin_[slot].data()}; }
  // The view of block b's listed voxels; b may be nullptr (a view that finds nothing).
  [[nodiscard]] BlockView view(const VoxelBlock* b) const {
    if (b == nullptr) return {};
    const std::size_t s = slotOf(b);
    return {&masks_[s], word_begin_[s].data()};
  }

 private:
  // Writes the positions (word_begin_, count_) of the slots from `first` on from their masks, those
  // before being right.
  void positionsFrom(std::size_t first);

  const VoxelBlock* base_ = nullptr;
  std::vector<BlockMask> masks_;
  // Per slot and mask word, the position of the word's first listed voxel.
  std::vector<std::array<std::uint32_t, kMaskWords>> word_begin_;
  std::vector<std::uint32_t> count_;
  std::size_t size_ = 0;
};

}  // namespace surfront
