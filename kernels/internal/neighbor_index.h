// 26-neighbour queries on an arbitrary list of voxels (the frontier, the thinned voxels), by 8^3 block:
// one hash lookup per block and neighbouring block when the index is built, then bit tests and a
// popcount per neighbour, where a VoxelIndexMap costs a hash lookup per voxel and offset.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <span>
#include <vector>

#include <surfront/kernels/internal/surface_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

class NeighborIndex {
 public:
  NeighborIndex() = default;
  // `voxels` must be distinct; any order. Parallel over blocks when `threaded`; the result does not
  // depend on it.
  explicit NeighborIndex(const std::vector<Index3>& voxels, bool threaded = true);
  // The index of a list that holds `voxels` in another order: voxels[i] at position at[i] of it (a
  // permutation of 0 .. n - 1). Built in the order of `voxels`, which costs one hash lookup per run
  // of one block's voxels: pass the list grouped by block (as the store's exposed order is) and the
  // positions of the order the caller works in.
  NeighborIndex(const std::vector<Index3>& voxels, std::span<const std::uint32_t> at, bool threaded = true);

  [[nodiscard]] std::size_t size() const { return block_of_.size(); }

  // The offsets k of kNeighborOffsets whose neighbour of voxel i is in the list, bit k.
  [[nodiscard]] std::uint32_t neighborMask(std::size_t i) const {
    const Block& home = blocks_[block_of_[i]];
    const int local = local_of_[i];
    const int x = local & 7, y = (local >> 3) & 7, z = local >> 6;
    // The 3 x 3 x 3 neighbourhood from three bits of nine rows, bit (dx+1) + 3 (dy+1) + 9 (dz+1).
    std::uint32_t cube = 0;
    for (int dz = 0; dz < 3; ++dz)
      for (int dy = 0; dy < 3; ++dy)
        cube |= ((static_cast<std::uint32_t>(home.rows[(y + dy) + kRows * (z + dz)]) >> x) & 7U) << (3 * dy + 9 * dz);
    return offsetMaskOfCube(cube);
  }

  // Calls f(k, j) for every offset k of kNeighborOffsets, in order, whose neighbour of voxel i is in
  // the list; j is its position.
  template <class F>
  void forEachNeighbor(std::size_t i, F&& f) const {
    const Block& home = blocks_[block_of_[i]];
    const int local = local_of_[i];
    const int x = local & 7, y = (local >> 3) & 7, z = local >> 6;
    const std::uint32_t present = neighborMask(i);
    for (std::uint32_t m = present; m != 0; m &= m - 1) {
      const int k = std::countr_zero(m);
      const auto& o = kNeighborOffsets[k];
      const int nx = x + o[0], ny = y + o[1], nz = z + o[2];
      const Block& b = blocks_[static_cast<std::size_t>(home.neighbors[neighborBlockSlot(nx, ny, nz)])];
      f(k, static_cast<std::size_t>(positionIn(b, localIndex(nx & 7, ny & 7, nz & 7))));
    }
  }

  // Position of voxel v in the list, or -1 (one hash lookup).
  [[nodiscard]] std::int64_t find(const Index3& v) const;

 private:
  // Rows of the block and a one-voxel margin: row (y + 1) + 10 (z + 1) holds x in [-1, 8] at bit x + 1.
  static constexpr int kRows = kBlockSide + 2;
  struct Block {
    BlockMask mask;
    std::array<std::uint16_t, kRows * kRows> rows{};
    std::array<std::uint32_t, kMaskWords> rank_begin{};  // rank of each mask word's first voxel
    std::array<std::int32_t, 27> neighbors{};             // block ids, -1: none (13: itself)
  };

  [[nodiscard]] std::int64_t positionIn(const Block& b, int local) const {
    const int w = local >> 6;
    const std::uint64_t bit = std::uint64_t{1} << (local & 63);
    if ((b.mask.words[w] & bit) == 0) return -1;
    return position_[b.rank_begin[w] + static_cast<std::uint32_t>(bitCount(b.mask.words[w] & (bit - 1)))];
  }

  std::vector<Block> blocks_;
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> block_ids_;
  std::vector<std::uint32_t> block_of_;  // per voxel: its block id
  std::vector<std::uint16_t> local_of_;  // per voxel: its local index
  std::vector<std::uint32_t> position_;  // by (block, local) rank: position in the list
};

}  // namespace surfront
