#include "slot_index.h"

#include <stdexcept>

namespace surfront {

SlotIndex::SlotIndex(const VoxelStore& store, const std::vector<Index3>& voxels)
    : base_(store.blocks().data()),
      masks_(store.blockCount()),
      word_begin_(store.blockCount()),
      count_(store.blockCount(), 0) {
  std::int64_t slot = -1;
  int last_local = -1;
  Index3 current = Index3::Constant(INT32_MIN);
  std::uint32_t run_begin = 0;
  // A block's word starts from its mask once its run of voxels is complete.
  const auto closeRun = [&] {
    if (slot < 0) return;
    const auto s = static_cast<std::size_t>(slot);
    std::uint32_t at = run_begin;
    for (int w = 0; w < kMaskWords; ++w) {
      word_begin_[s][w] = at;
      at += static_cast<std::uint32_t>(bitCount(masks_[s].words[w]));
    }
    count_[s] = at - run_begin;
  };
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Index3 b = blockIndexOf(voxels[i]);
    if (slot < 0 || b != current) {
      closeRun();
      current = b;
      slot = store.findSlot(b);
      if (slot < 0) throw std::invalid_argument("SlotIndex: a listed voxel lies in no block of the store");
      if (masks_[static_cast<std::size_t>(slot)].any()) {
        throw std::invalid_argument("SlotIndex: voxels are not grouped by block (not in exposed order)");
      }
      run_begin = static_cast<std::uint32_t>(i);
      last_local = -1;
    }
    const int local = localIndexOf(voxels[i]);
    // find() ranks by popcount, which needs increasing local order inside a block.
    if (local <= last_local) throw std::invalid_argument("SlotIndex: voxels are not in exposed order");
    last_local = local;
    masks_[static_cast<std::size_t>(slot)].set(local);
  }
  closeRun();
}

}  // namespace surfront
