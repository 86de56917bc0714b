#include "neighbor_index.h"

#include <bit>
#include <stdexcept>

#include <tbb/blocked_range.h>

#include "../engine/parallel.h"

namespace surfront {

NeighborIndex::NeighborIndex(const std::vector<Index3>& voxels, bool threaded)
    : block_of_(voxels.size()), local_of_(voxels.size()), position_(voxels.size()) {
  std::vector<Index3> block_index;
  block_ids_.reserve(voxels.size() / 4 + 1);
  // Block ids in order of first appearance, so the index is a function of the list alone.
  // Lists grouped by block (the exposed order) mostly repeat the previous voxel's block.
  std::uint64_t last_key = ~std::uint64_t{0};
  std::uint32_t last_id = 0;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Index3 b = blockIndexOf(voxels[i]);
    const std::uint64_t key = packBlockIndex(b);
    if (key != last_key) {
      const auto [it, inserted] = block_ids_.try_emplace(key, static_cast<std::uint32_t>(blocks_.size()));
      if (inserted) {
        blocks_.emplace_back();
        block_index.push_back(b);
      }
      last_key = key;
      last_id = it->second;
    }
    const int local = localIndexOf(voxels[i]);
    Block& blk = blocks_[last_id];
    if (blk.mask.test(local)) throw std::invalid_argument("NeighborIndex: the voxel list has duplicates");
    blk.mask.set(local);
    block_of_[i] = last_id;
    local_of_[i] = static_cast<std::uint16_t>(local);
  }
  std::uint32_t rank = 0;
  for (Block& b : blocks_) {
    for (int w = 0; w < kMaskWords; ++w) {
      b.rank_begin[w] = rank;
      rank += static_cast<std::uint32_t>(bitCount(b.mask.words[w]));
    }
  }
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Block& b = blocks_[block_of_[i]];
    const int local = local_of_[i];
    const int w = local >> 6;
    const std::uint64_t bit = std::uint64_t{1} << (local & 63);
    position_[b.rank_begin[w] + static_cast<std::uint32_t>(bitCount(b.mask.words[w] & (bit - 1)))] =
        static_cast<std::uint32_t>(i);
  }
  const auto link = [&](std::size_t id) {
    Block& b = blocks_[id];
    // Only the neighbouring blocks that a voxel on a face, edge or corner of the block can reach.
    std::uint32_t reached = 0;
    b.mask.forEachSet([&](int local) {
      const int x = local & 7, y = (local >> 3) & 7, z = local >> 6;
      const int x0 = x == 0 ? 0 : 1, x1 = x == 7 ? 2 : 1, y0 = y == 0 ? 0 : 1, y1 = y == 7 ? 2 : 1,
                z0 = z == 0 ? 0 : 1, z1 = z == 7 ? 2 : 1;
      for (int bz = z0; bz <= z1; ++bz)
        for (int by = y0; by <= y1; ++by)
          for (int bx = x0; bx <= x1; ++bx) reached |= 1U << (bx + 3 * by + 9 * bz);
    });
    b.neighbors.fill(-1);
    b.neighbors[13] = static_cast<std::int32_t>(id);
    for (std::uint32_t m = reached & ~(1U << 13); m != 0; m &= m - 1) {
      const int slot = std::countr_zero(m);
      const Index3 d(slot % 3 - 1, (slot / 3) % 3 - 1, slot / 9 - 1);
      const auto it = block_ids_.find(packBlockIndex(block_index[id] + d));
      if (it != block_ids_.end()) b.neighbors[slot] = static_cast<std::int32_t>(it->second);
    }
    // Only the rows a voxel of the block reads: (y + dy, z + dz) for dy, dz in {-1, 0, 1}.
    std::array<std::uint8_t, kRows * kRows> needed{};
    b.mask.forEachSet([&](int local) {
      const int y = (local >> 3) & 7, z = local >> 6;
      for (int dz = 0; dz < 3; ++dz)
        for (int dy = 0; dy < 3; ++dy) needed[(y + dy) + kRows * (z + dz)] = 1;
    });
    for (int pz = 0; pz < kRows; ++pz) {
      const int lz = pz - 1, bz = (lz >> kBlockBits) + 1;
      for (int py = 0; py < kRows; ++py) {
        if (!needed[py + kRows * pz]) continue;
        const int ly = py - 1, by = (ly >> kBlockBits) + 1;
        std::uint32_t row = 0;
        for (int bx = 0; bx < 3; ++bx) {
          const std::int32_t nb = b.neighbors[bx + 3 * by + 9 * bz];
          if (nb < 0) continue;
          const std::uint32_t r8 = static_cast<std::uint32_t>(
              (blocks_[static_cast<std::size_t>(nb)].mask.words[lz & 7] >> ((ly & 7) * 8)) & 0xffU);
          // x in [-1, 8] at bit x + 1: the left block's x = 7, the block's 0..7, the right's x = 0.
          row |= bx == 0 ? (r8 >> 7) : (bx == 1 ? r8 << 1 : (r8 & 1U) << 9);
        }
        b.rows[py + kRows * pz] = static_cast<std::uint16_t>(row);
      }
    }
  };
  if (threaded) {
    parallelFor(tbb::blocked_range<std::size_t>(0, blocks_.size(), 256),
                [&](const tbb::blocked_range<std::size_t>& r) {
                  for (std::size_t id = r.begin(); id != r.end(); ++id) link(id);
                });
  } else {
    for (std::size_t id = 0; id < blocks_.size(); ++id) link(id);
  }
}

std::int64_t NeighborIndex::find(const Index3& v) const {
  const auto it = block_ids_.find(packBlockIndex(blockIndexOf(v)));
  if (it == block_ids_.end()) return -1;
  return positionIn(blocks_[it->second], localIndexOf(v));
}

}  // namespace surfront
