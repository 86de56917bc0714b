#include <surfront/kernels/internal/neighbor_index.h>

#include <bit>
#include <stdexcept>

#include <tbb/blocked_range.h>

#include <surfront/core/parallel.h>

namespace surfront {

NeighborIndex::NeighborIndex(const std::vector<Index3>& voxels, bool threaded)
    : NeighborIndex(voxels, {}, threaded) {}

NeighborIndex::NeighborIndex(const std::vector<Index3>& voxels, std::span<const std::uint32_t> at, bool threaded)
    : block_of_(voxels.size()), local_of_(voxels.size()), position_(voxels.size()) {
  if (!at.empty() && at.size() != voxels.size()) {
    throw std::invalid_argument("NeighborIndex: the positions and the voxel list differ in length");
  }
  // The position of voxels[i] in the caller's list.
  const auto pos = [&](std::size_t i) { return at.empty() ? static_cast<std::uint32_t>(i) : at[i]; };
  std::vector<Index3> block_index;
  block_ids_.reserve(voxels.size() / 4 + 1);
  // Block ids in order of first appearance, so the index is a function of the list alone.
  // Lists grouped by block (the exposed order) mostly repeat the previous voxel's block. The blocks
  // themselves (400 bytes each) are made once their number is known, so that no block is copied by
  // a growing vector.
  std::uint64_t last_key = ~std::uint64_t{0};
  std::uint32_t last_id = 0;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Index3 b = blockIndexOf(voxels[i]);
    const std::uint64_t key = packBlockIndex(b);
    if (key != last_key) {
      const auto [it, inserted] = block_ids_.try_emplace(key, static_cast<std::uint32_t>(block_index.size()));
      if (inserted) block_index.push_back(b);
      last_key = key;
      last_id = it->second;
    }
    const std::uint32_t p = pos(i);
    if (p >= voxels.size()) throw std::invalid_argument("NeighborIndex: a position lies beyond the list");
    block_of_[p] = last_id;
    local_of_[p] = static_cast<std::uint16_t>(localIndexOf(voxels[i]));
  }
  blocks_.resize(block_index.size());
  // A repeated position leaves another unwritten and puts one voxel in twice: both are duplicates.
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const std::uint32_t p = pos(i);
    Block& blk = blocks_[block_of_[p]];
    const int local = localIndexOf(voxels[i]);
    if (blk.mask.test(local) || local_of_[p] != local) {
      throw std::invalid_argument("NeighborIndex: the voxel list or its positions have duplicates");
    }
    blk.mask.set(local);
  }
  std::uint32_t rank = 0;
  for (Block& b : blocks_) {
    for (int w = 0; w < kMaskWords; ++w) {
      b.rank_begin[w] = rank;
      rank += static_cast<std::uint32_t>(bitCount(b.mask.words[w]));
    }
  }
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Block& b = blocks_[block_of_[i]];  // i: a position in the caller's list
    const int local = local_of_[i];
    const int w = local >> 6;
    const std::uint64_t bit = std::uint64_t{1} << (local & 63);
    position_[b.rank_begin[w] + static_cast<std::uint32_t>(bitCount(b.mask.words[w] & (bit - 1)))] =
        static_cast<std::uint32_t>(i);
  }
  const auto link = [&](std::size_t id) {
    Block& b = blocks_[id];
    // The neighbouring blocks a voxel of the block can reach, per axis: the block before along x
    // when some voxel has x = 0, the one after when some has x = 7, and so on. Their product may name
    // a few blocks no single voxel reaches (one voxel at x = 0, another at y = 0); looking those up
    // as well changes nothing.
    std::uint64_t any = 0;
    for (const std::uint64_t w : b.mask.words) any |= w;
    const bool lo[3] = {(any & 0x0101010101010101ULL) != 0, (any & 0xffULL) != 0, b.mask.words[0] != 0};
    const bool hi[3] = {(any & 0x8080808080808080ULL) != 0, (any & 0xff00000000000000ULL) != 0,
                        b.mask.words[kMaskWords - 1] != 0};
    b.neighbors.fill(-1);
    b.neighbors[13] = static_cast<std::int32_t>(id);
    for (int dz = lo[2] ? -1 : 0; dz <= (hi[2] ? 1 : 0); ++dz)
      for (int dy = lo[1] ? -1 : 0; dy <= (hi[1] ? 1 : 0); ++dy)
        for (int dx = lo[0] ? -1 : 0; dx <= (hi[0] ? 1 : 0); ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const auto it = block_ids_.find(packBlockIndex(block_index[id] + Index3(dx, dy, dz)));
          if (it != block_ids_.end()) b.neighbors[(dx + 1) + 3 * (dy + 1) + 9 * (dz + 1)] = static_cast<std::int32_t>(it->second);
        }
    // All rows of the block and its margin: each is three byte extracts from the plane's mask words,
    // cheaper than finding out which rows the block's voxels read.
    for (int pz = 0; pz < kRows; ++pz) {
      const int lz = pz - 1, bz = (lz >> kBlockBits) + 1;
      std::uint64_t w[3][3];
      for (int by = 0; by < 3; ++by)
        for (int bx = 0; bx < 3; ++bx) {
          const std::int32_t nb = b.neighbors[bx + 3 * by + 9 * bz];
          w[by][bx] = nb < 0 ? 0U : blocks_[static_cast<std::size_t>(nb)].mask.words[lz & 7];
        }
      for (int py = 0; py < kRows; ++py) {
        const int ly = py - 1, by = (ly >> kBlockBits) + 1;
        const unsigned sh = static_cast<unsigned>((ly & 7) * 8);
        // x in [-1, 8] at bit x + 1: the left block's x = 7, the block's 0..7, the right's x = 0.
        const std::uint32_t row = static_cast<std::uint32_t>((w[by][0] >> (sh + 7)) & 1U) |
                                  static_cast<std::uint32_t>(((w[by][1] >> sh) & 0xffU) << 1) |
                                  static_cast<std::uint32_t>(((w[by][2] >> sh) & 1U) << 9);
        b.rows[py + kRows * pz] = static_cast<std::uint16_t>(row);
      }
    }
  };
  forRanges(blocks_.size(), 256, threaded, [&](std::size_t first, std::size_t last) {
    for (std::size_t id = first; id != last; ++id) link(id);
  });
}

std::int64_t NeighborIndex::find(const Index3& v) const {
  const auto it = block_ids_.find(packBlockIndex(blockIndexOf(v)));
  if (it == block_ids_.end()) return -1;
  return positionIn(blocks_[it->second], localIndexOf(v));
}

}  // namespace surfront
