#include "slot_index.h"

#include <algorithm>
#include <stdexcept>

#include "../engine/parallel.h"

namespace surfront {

namespace {

// Voxels per range of the list scanned for block runs: a few instructions each, so ranges are large.
constexpr std::size_t kScanRange = 16384;
// Runs (blocks) per task when their masks are filled.
constexpr std::size_t kRunGrain = 256;

}  // namespace

SlotIndex::SlotIndex(const VoxelStore& store, const std::vector<Index3>& voxels, bool threaded)
    : base_(store.blocks().data()),
      masks_(store.blockCount()),
      word_begin_(store.blockCount()),
      count_(store.blockCount(), 0) {
  const std::size_t n = voxels.size();
  if (n == 0) return;
  // 1. Where each run of voxels of one block starts, and that local indices increase inside each run
  //    (find() ranks by popcount), over fixed ranges of the list.
  const std::size_t ranges = (n + kScanRange - 1) / kScanRange;
  std::vector<std::vector<std::uint32_t>> starts(ranges);
  forRanges(ranges, 1, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t c = first; c < last; ++c) {
      std::vector<std::uint32_t>& out = starts[c];
      const std::size_t end = std::min(n, (c + 1) * kScanRange);
      for (std::size_t i = c * kScanRange; i < end; ++i) {
        if (i == 0 || blockIndexOf(voxels[i]) != blockIndexOf(voxels[i - 1])) {
          out.push_back(static_cast<std::uint32_t>(i));
        } else if (localIndexOf(voxels[i]) <= localIndexOf(voxels[i - 1])) {
          throw std::invalid_argument("SlotIndex: voxels are not in exposed order");
        }
      }
    }
  });
  // 2. Each run's block: one hash lookup per run, and each block in one run only.
  std::vector<std::uint32_t> run_begin;
  for (const auto& s : starts) run_begin.insert(run_begin.end(), s.begin(), s.end());
  const std::size_t runs = run_begin.size();
  run_begin.push_back(static_cast<std::uint32_t>(n));
  std::vector<std::uint32_t> run_slot(runs);
  for (std::size_t r = 0; r < runs; ++r) {
    const std::int64_t slot = store.findSlot(blockIndexOf(voxels[run_begin[r]]));
    if (slot < 0) throw std::invalid_argument("SlotIndex: a listed voxel lies in no block of the store");
    const auto s = static_cast<std::size_t>(slot);
    if (count_[s] != 0) {
      throw std::invalid_argument("SlotIndex: voxels are not grouped by block (not in exposed order)");
    }
    count_[s] = run_begin[r + 1] - run_begin[r];
    run_slot[r] = static_cast<std::uint32_t>(s);
  }
  // 3. The blocks' masks and their words' first positions (distinct blocks per run).
  forRanges(runs, kRunGrain, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t r = first; r < last; ++r) {
      const std::size_t s = run_slot[r];
      for (std::uint32_t i = run_begin[r]; i < run_begin[r + 1]; ++i) masks_[s].set(localIndexOf(voxels[i]));
      std::uint32_t at = run_begin[r];
      for (int w = 0; w < kMaskWords; ++w) {
        word_begin_[s][w] = at;
        at += static_cast<std::uint32_t>(bitCount(masks_[s].words[w]));
      }
    }
  });
}

}  // namespace surfront
