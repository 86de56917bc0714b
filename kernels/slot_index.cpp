#include <surfront/kernels/slot_index.h>

#include <algorithm>
#include <atomic>
#include <stdexcept>
#include <utility>

#include <surfront/core/parallel.h>

namespace surfront {

namespace {

// Voxels per range of the list: a few instructions each and a hash lookup per block run, so ranges
// are large.
constexpr std::size_t kScanRange = 16384;

}  // namespace

SlotIndex::SlotIndex(const VoxelStore& store, const std::vector<Index3>& voxels, bool threaded)
    : base_(store.blocks().data()),
      masks_(store.blockCount()),
      word_begin_(store.blockCount()),
      count_(store.blockCount(), 0) {
  const std::size_t n = voxels.size();
  size_ = n;
  if (n == 0) return;
  // One pass over fixed ranges of the list. A range handles the runs of one block's voxels that
  // start in it, each to its end (which may lie in the next range): it checks that local indices
  // increase inside the run (find() ranks by popcount), finds the run's block (one hash lookup),
  // claims the block's slot (a block listed in two runs is not grouped), and fills its mask and its
  // words' first positions. Each slot is written by the one run that claims it.
  const std::size_t ranges = (n + kScanRange - 1) / kScanRange;
  forRanges(ranges, 1, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t c = first; c < last; ++c) {
      std::size_t i = c * kScanRange;
      const std::size_t end = std::min(n, (c + 1) * kScanRange);
      if (i > 0) {  // the rest of a run that started in an earlier range
        const Index3 before = blockIndexOf(voxels[i - 1]);
        while (i < end && blockIndexOf(voxels[i]) == before) ++i;
      }
      while (i < end) {
        const std::size_t run_begin = i;
        const Index3 b = blockIndexOf(voxels[i]);
        for (++i; i < n && blockIndexOf(voxels[i]) == b; ++i) {
          if (localIndexOf(voxels[i]) <= localIndexOf(voxels[i - 1])) {
            throw std::invalid_argument("SlotIndex: voxels are not in exposed order");
          }
        }
        const std::int64_t slot = store.findSlot(b);
        if (slot < 0) throw std::invalid_argument("SlotIndex: a listed voxel lies in no block of the store");
        const auto s = static_cast<std::size_t>(slot);
        const auto count = static_cast<std::uint32_t>(i - run_begin);
        if (std::atomic_ref<std::uint32_t>(count_[s]).exchange(count) != 0) {
          throw std::invalid_argument("SlotIndex: voxels are not grouped by block (not in exposed order)");
        }
        BlockMask& mask = masks_[s];
        for (std::size_t k = run_begin; k < i; ++k) mask.set(localIndexOf(voxels[k]));
        auto at = static_cast<std::uint32_t>(run_begin);
        for (int w = 0; w < kMaskWords; ++w) {
          word_begin_[s][w] = at;
          at += static_cast<std::uint32_t>(bitCount(mask.words[w]));
        }
      }
    }
  });
  // An empty slot's position: past the listed voxels of the slots before it.
  std::uint32_t at = 0;
  for (std::size_t s = 0; s < count_.size(); ++s) {
    if (count_[s] == 0) {
      word_begin_[s].fill(at);
    } else {
      at = word_begin_[s][0] + count_[s];
    }
  }
}

SlotIndex SlotIndex::ofMasks(const VoxelStore& store, std::span<const BlockMask> masks) {
  return ofMasks(store, std::vector<BlockMask>(masks.begin(), masks.end()));
}

SlotIndex SlotIndex::ofMasks(const VoxelStore& store, std::vector<BlockMask>&& masks) {
  if (masks.size() != store.blockCount()) {
    throw std::invalid_argument("SlotIndex: one mask per block of the store is needed");
  }
  SlotIndex x;
  x.base_ = store.blocks().data();
  x.masks_ = std::move(masks);
  x.word_begin_.resize(x.masks_.size());
  x.count_.resize(x.masks_.size());
  x.positionsFrom(0);
  return x;
}

SlotIndex SlotIndex::edited(const VoxelStore& store, SlotIndex&& previous, std::span<const std::size_t> slots,
                            std::span<const BlockMask> masks) {
  const std::size_t n = store.blockCount(), before = previous.masks_.size();
  if (n < before) throw std::invalid_argument("SlotIndex::edited: the store has fewer blocks than the index covers");
  if (slots.size() != masks.size()) throw std::invalid_argument("SlotIndex::edited: one mask per listed slot is needed");
  SlotIndex x = std::move(previous);
  x.base_ = store.blocks().data();
  x.masks_.resize(n);
  x.word_begin_.resize(n);
  x.count_.resize(n);
  for (std::size_t i = 0; i < slots.size(); ++i) {
    if (slots[i] >= n || (i > 0 && slots[i] <= slots[i - 1])) {
      throw std::invalid_argument("SlotIndex::edited: the slots are out of range or not ascending");
    }
    x.masks_[slots[i]] = masks[i];
  }
  x.positionsFrom(std::min(before, slots.empty() ? n : slots.front()));
  return x;
}

void SlotIndex::positionsFrom(std::size_t first) {
  std::uint32_t at = first == 0 ? 0 : word_begin_[first - 1][0] + count_[first - 1];
  for (std::size_t s = first; s < masks_.size(); ++s) {
    const std::uint32_t start = at;
    for (int w = 0; w < kMaskWords; ++w) {
      word_begin_[s][w] = at;
      at += static_cast<std::uint32_t>(bitCount(masks_[s].words[w]));
    }
    count_[s] = at - start;
  }
  size_ = at;
}

}  // namespace surfront
