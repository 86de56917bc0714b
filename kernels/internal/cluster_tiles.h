// The pieces of the free-space clustering (clustering.h) that the full run and the incremental one
// (free_space_tracker.h) share: the frontier's spatial hash, the greedy claiming of one tile and a
// patch's centroid and normal.
#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include <tsl/robin_map.h>

#include <surfront/core/error.h>
#include <surfront/kernels/clustering.h>
#include <surfront/map/voxel_store.h>

namespace surfront::detail {

[[nodiscard]] inline int floorDiv(int a, int b) {
  const int q = a / b;
  return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;
}

[[nodiscard]] inline Index3 floorDiv(const Index3& a, int b) {
  return Index3(floorDiv(a.x(), b), floorDiv(a.y(), b), floorDiv(a.z(), b));
}

// One 8^3 block of the frontier. `unclaimed` is shared between the tasks of a phase (each touches only
// bits of its own tile's reach, but neighbouring tiles' bits may share a word), so it is read and
// cleared through atomic_ref.
struct FrontierBlock {
  Index3 index = Index3::Zero();
  BlockMask member;
  BlockMask unclaimed;
  std::array<std::uint32_t, kMaskWords> word_rank{};  // members in the words below
  std::uint32_t first = 0;                            // offset of this block's ids in local order
};

[[nodiscard]] inline std::uint64_t loadWord(const std::uint64_t& w) {
  return std::atomic_ref<const std::uint64_t>(w).load(std::memory_order_relaxed);
}
inline void clearBits(std::uint64_t& w, std::uint64_t bits) {
  std::atomic_ref<std::uint64_t>(w).fetch_and(~bits, std::memory_order_relaxed);
}

// The spatial hash: the frontier's blocks, each voxel's id (position in the input) found by the rank of
// its bit, and tiles of `tile_blocks`^3 blocks listing their voxel ids in input order.
class FrontierHash {
 public:
  FrontierHash(const std::vector<Index3>& voxels, int tile_blocks) {
    std::vector<std::uint32_t> block_of(voxels.size());
    // Inputs in store order come block by block: caching the last block skips most hash lookups.
    Index3 last(INT32_MAX, 0, 0);
    std::uint32_t last_slot = 0;
    for (std::size_t i = 0; i < voxels.size(); ++i) {
      const Index3 b = blockIndexOf(voxels[i]);
      if (b != last) {
        auto [it, inserted] =
            slots_.try_emplace(packBlockIndex(b), static_cast<std::uint32_t>(blocks_.size()));
        if (inserted) blocks_.emplace_back().index = b;
        last = b;
        last_slot = it->second;
      }
      FrontierBlock& fb = blocks_[last_slot];
      const int l = localIndexOf(voxels[i]);
      if (fb.member.test(l)) {
        const Index3& v = voxels[i];
        throw ParameterError("clusterFrontiers: the frontier holds voxel (" + std::to_string(v.x()) +
                             ", " + std::to_string(v.y()) + ", " + std::to_string(v.z()) +
                             ") more than once");
      }
      fb.member.set(l);
      block_of[i] = last_slot;
    }
    rankBlocks();
    ids_by_local_.resize(voxels.size());
    for (std::size_t i = 0; i < voxels.size(); ++i) {
      ids_by_local_[idPosition(blocks_[block_of[i]], localIndexOf(voxels[i]))] =
          static_cast<std::uint32_t>(i);
    }

    // Tiles in order of first appearance in the input, each with its ids in input order.
    std::vector<std::uint32_t> tile_of(voxels.size());
    std::vector<std::uint32_t> count;
    std::uint32_t prev_block = UINT32_MAX, prev_tile = 0;
    for (std::size_t i = 0; i < voxels.size(); ++i) {
      if (block_of[i] != prev_block) {
        const Index3 t = floorDiv(blocks_[block_of[i]].index, tile_blocks);
        auto [it, inserted] =
            tile_slots_.try_emplace(packBlockIndex(t), static_cast<std::uint32_t>(tiles_.size()));
        if (inserted) {
          tiles_.push_back(t);
          count.push_back(0);
        }
        prev_block = block_of[i];
        prev_tile = it->second;
      }
      tile_of[i] = prev_tile;
      ++count[prev_tile];
    }
    tile_start_.assign(tiles_.size() + 1, 0);
    for (std::size_t t = 0; t < tiles_.size(); ++t) tile_start_[t + 1] = tile_start_[t] + count[t];
    tile_ids_.resize(voxels.size());
    std::vector<std::uint32_t> fill(tile_start_.begin(), tile_start_.end() - 1);
    for (std::size_t i = 0; i < voxels.size(); ++i)
      tile_ids_[fill[tile_of[i]]++] = static_cast<std::uint32_t>(i);
  }

  // The same hash for the list of the voxels of masks[k] in block blocks[k] (distinct blocks), block
  // by block, each in local order, as the blocks' masks give them: without a lookup per voxel. Empty
  // masks add nothing, as their blocks add no voxel to the list.
  FrontierHash(const std::vector<Index3>& blocks, const std::vector<const BlockMask*>& masks, int tile_blocks) {
    if (masks.size() != blocks.size()) throw std::logic_error("FrontierHash: the masks and the blocks differ in length");
    for (std::size_t k = 0; k < blocks.size(); ++k) {
      if (!masks[k]->any()) continue;
      const auto [it, inserted] =
          slots_.try_emplace(packBlockIndex(blocks[k]), static_cast<std::uint32_t>(blocks_.size()));
      if (!inserted) throw std::logic_error("FrontierHash: a block listed twice");
      FrontierBlock& fb = blocks_.emplace_back();
      fb.index = blocks[k];
      fb.member = *masks[k];
    }
    const std::uint32_t total = rankBlocks();
    // Voxel i of the list is the i-th by (block, rank): its id is its position.
    ids_by_local_.resize(total);
    std::iota(ids_by_local_.begin(), ids_by_local_.end(), 0u);
    // A block's voxels lie in one tile and come in a row: tiles in order of first appearance, each
    // listing its blocks' ranges of ids in order.
    std::vector<std::uint32_t> tile_of(blocks_.size());
    std::vector<std::uint32_t> count;
    for (std::size_t b = 0; b < blocks_.size(); ++b) {
      const Index3 t = floorDiv(blocks_[b].index, tile_blocks);
      const auto [it, inserted] = tile_slots_.try_emplace(packBlockIndex(t), static_cast<std::uint32_t>(tiles_.size()));
      if (inserted) {
        tiles_.push_back(t);
        count.push_back(0);
      }
      tile_of[b] = it->second;
      count[it->second] += static_cast<std::uint32_t>(blocks_[b].member.count());
    }
    tile_start_.assign(tiles_.size() + 1, 0);
    for (std::size_t t = 0; t < tiles_.size(); ++t) tile_start_[t + 1] = tile_start_[t] + count[t];
    tile_ids_.resize(total);
    std::vector<std::uint32_t> fill(tile_start_.begin(), tile_start_.end() - 1);
    for (std::size_t b = 0; b < blocks_.size(); ++b) {
      const auto n = static_cast<std::uint32_t>(blocks_[b].member.count());
      std::uint32_t& at = fill[tile_of[b]];
      std::iota(tile_ids_.begin() + at, tile_ids_.begin() + at + n, blocks_[b].first);
      at += n;
    }
  }

  [[nodiscard]] std::int64_t find(const Index3& block_index) const {
    auto it = slots_.find(packBlockIndex(block_index));
    return it == slots_.end() ? -1 : static_cast<std::int64_t>(it->second);
  }
  [[nodiscard]] FrontierBlock& block(std::size_t slot) { return blocks_[slot]; }
  [[nodiscard]] std::uint32_t idAt(const FrontierBlock& b, int local) const {
    return ids_by_local_[idPosition(b, local)];
  }
  [[nodiscard]] std::size_t tileCount() const { return tiles_.size(); }
  // The position of the tile with coordinates `t` among tile(), or -1 when no voxel lies in it.
  [[nodiscard]] std::int64_t findTile(const Index3& t) const {
    auto it = tile_slots_.find(packBlockIndex(t));
    return it == tile_slots_.end() ? -1 : static_cast<std::int64_t>(it->second);
  }
  // Marks a voxel as claimed before any tile runs (a claim of an earlier phase, kept from a previous
  // run); does nothing for a voxel not in the hash. Not for use while tiles run.
  void claim(const Index3& v) {
    // Claims come patch by patch, whose voxels come block by block: the last block is cached.
    const Index3 b = blockIndexOf(v);
    if (b != claim_block_) {
      claim_block_ = b;
      claim_slot_ = find(b);
    }
    if (claim_slot_ >= 0) blocks_[static_cast<std::size_t>(claim_slot_)].unclaimed.reset(localIndexOf(v));
  }
  [[nodiscard]] const Index3& tile(std::size_t t) const { return tiles_[t]; }
  [[nodiscard]] const std::uint32_t* tileBegin(std::size_t t) const {
    return tile_ids_.data() + tile_start_[t];
  }
  [[nodiscard]] const std::uint32_t* tileEnd(std::size_t t) const {
    return tile_ids_.data() + tile_start_[t + 1];
  }

 private:
  // Each block's unclaimed voxels (all), its first id and its words' ranks, blocks in order; returns
  // the voxel count.
  std::uint32_t rankBlocks() {
    std::uint32_t total = 0;
    for (FrontierBlock& fb : blocks_) {
      fb.unclaimed = fb.member;
      fb.first = total;
      std::uint32_t below = 0;
      for (int w = 0; w < kMaskWords; ++w) {
        fb.word_rank[w] = below;
        below += static_cast<std::uint32_t>(std::popcount(fb.member.words[w]));
      }
      total += below;
    }
    return total;
  }

  [[nodiscard]] static std::size_t idPosition(const FrontierBlock& b, int local) {
    const int w = local >> 6;
    const std::uint64_t below = (std::uint64_t{1} << (local & 63)) - 1;
    return b.first + b.word_rank[w] + static_cast<std::uint32_t>(std::popcount(b.member.words[w] & below));
  }

  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> slots_;
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> tile_slots_;
  Index3 claim_block_ = Index3::Constant(INT32_MAX);  // claim()'s cache
  std::int64_t claim_slot_ = -1;
  std::vector<FrontierBlock> blocks_;
  std::vector<std::uint32_t> ids_by_local_;
  std::vector<Index3> tiles_;
  std::vector<std::uint32_t> tile_start_;
  std::vector<std::uint32_t> tile_ids_;
};

// Bits of a z-slice word with x in [x0, x1] and y in [y0, y1].
[[nodiscard]] inline std::uint64_t sliceMask(int x0, int x1, int y0, int y1) {
  const std::uint64_t row = ((std::uint64_t{2} << x1) - 1) & ~((std::uint64_t{1} << x0) - 1);
  std::uint64_t m = 0;
  for (int y = y0; y <= y1; ++y) m |= row << (8 * y);
  return m;
}

// The patches one tile seeds: their voxel ids, flat, patch k ending at ends[k].
struct TilePatches {
  std::vector<std::uint32_t> ids;
  std::vector<std::uint32_t> ends;
};

// Greedy claiming within one tile.
struct TileClusterOp {
  const std::vector<Index3>* voxels;
  FrontierHash* hash;
  int tile_blocks;   // tile side in blocks
  int ring;          // blocks around the tile that a claim can reach
  int reach;         // floor of the radius in voxels: the claim box's half width
  std::int64_t radius2;  // squared radius in voxel units, integer-exact

  void operator()(std::size_t t, TilePatches* out) const {
    const std::vector<Index3>& v = *voxels;
    // The blocks within the tile and its ring, looked up once per tile rather than once per seed.
    const int side = tile_blocks + 2 * ring;
    const Index3 origin = hash->tile(t) * tile_blocks - Index3::Constant(ring);
    std::vector<std::int64_t> table(static_cast<std::size_t>(side) * side * side);
    for (int z = 0; z < side; ++z)
      for (int y = 0; y < side; ++y)
        for (int x = 0; x < side; ++x)
          table[(static_cast<std::size_t>(z) * side + y) * side + x] = hash->find(origin + Index3(x, y, z));
    auto blockAt = [&](const Index3& b) -> FrontierBlock* {
      const Index3 d = b - origin;
      const std::int64_t slot = table[(static_cast<std::size_t>(d.z()) * side + d.y()) * side + d.x()];
      return slot < 0 ? nullptr : &hash->block(static_cast<std::size_t>(slot));
    };

    // A tile's patches hold about as many voxels as the tile (claims across its border even out).
    out->ids.reserve(static_cast<std::size_t>(hash->tileEnd(t) - hash->tileBegin(t)));
    for (const std::uint32_t* s = hash->tileBegin(t); s != hash->tileEnd(t); ++s) {
      const Index3& seed = v[*s];
      FrontierBlock* sb = blockAt(blockIndexOf(seed));
      const int sl = localIndexOf(seed);
      const std::uint64_t seed_bit = std::uint64_t{1} << (sl & 63);
      if (!(loadWord(sb->unclaimed.words[sl >> 6]) & seed_bit)) continue;
      clearBits(sb->unclaimed.words[sl >> 6], seed_bit);
      const std::size_t patch_begin = out->ids.size();
      out->ids.push_back(*s);

      const Index3 lo = seed - Index3::Constant(reach), hi = seed + Index3::Constant(reach);
      const Index3 blo = blockIndexOf(lo), bhi = blockIndexOf(hi);
      for (int bz = blo.z(); bz <= bhi.z(); ++bz)
        for (int by = blo.y(); by <= bhi.y(); ++by)
          for (int bx = blo.x(); bx <= bhi.x(); ++bx) {
            FrontierBlock* b = blockAt(Index3(bx, by, bz));
            if (b == nullptr) continue;
            const Index3 base = b->index * kBlockSide;
            const Index3 a = (lo - base).cwiseMax(0), e = (hi - base).cwiseMin(kBlockSide - 1);
            const std::uint64_t slice = sliceMask(a.x(), e.x(), a.y(), e.y());
            for (int z = a.z(); z <= e.z(); ++z) {
              std::uint64_t& word = b->unclaimed.words[z];
              std::uint64_t taken = 0;
              for (std::uint64_t w = loadWord(word) & slice; w; w &= w - 1) {
                const int bit = std::countr_zero(w);
                const Index3 d = base + Index3(bit & 7, bit >> 3, z) - seed;
                const std::int64_t d2 = static_cast<std::int64_t>(d.x()) * d.x() +
                                        static_cast<std::int64_t>(d.y()) * d.y() +
                                        static_cast<std::int64_t>(d.z()) * d.z();
                if (d2 > radius2) continue;
                taken |= std::uint64_t{1} << bit;
                out->ids.push_back(hash->idAt(*b, (z << 6) | bit));
              }
              if (taken) clearBits(word, taken);
            }
          }
      // Claim order follows the blocks; input order makes the list independent of the hashing.
      std::sort(out->ids.begin() + static_cast<std::ptrdiff_t>(patch_begin) + 1, out->ids.end());
      out->ends.push_back(static_cast<std::uint32_t>(out->ids.size()));
    }
  }
};

// Centroid and normal of one patch.
struct PatchStatsOp {
  double resolution_m;

  void operator()(VoxelAccessor& acc, FrontierPatch* patch) const {
    Eigen::Vector3d sum_p = Eigen::Vector3d::Zero();
    Eigen::Vector3d sum_n = Eigen::Vector3d::Zero();
    Eigen::Vector3d fallback = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < patch->voxels.size(); ++i) {
      const Index3& v = patch->voxels[i];
      sum_p += v.cast<double>();
      for (int f = 0; f < 6; ++f) {
        const auto& o = kNeighborOffsets[f];
        if (acc.state(v + Index3(o[0], o[1], o[2])) != VoxelState::kUnknown) continue;
        const Eigen::Vector3d dir(o[0], o[1], o[2]);
        sum_n += dir;
        if (i == 0 && fallback.isZero()) fallback = dir;
      }
    }
    const double count = static_cast<double>(patch->voxels.size());
    patch->p = ((sum_p / count).array() + 0.5).matrix() * resolution_m;
    // Face directions are integer vectors, so an exact cancellation gives an exact zero.
    patch->n = sum_n.isZero() ? fallback : sum_n.normalized();
    patch->nvx = static_cast<std::uint32_t>(patch->voxels.size());
  }
};


// The integer geometry of a clustering radius at a resolution (see clusterFrontiers).
struct ClusterGeometry {
  std::int64_t radius2 = 0;  // squared radius in voxel units, with the 1e-9 relative tolerance
  int reach = 0;             // floor of the radius in voxels
  int tile_blocks = 1;       // tile side in blocks: at least 2 * reach voxels
  int ring = 0;              // blocks around a tile that its claims can reach

  ClusterGeometry(double radius_m, double resolution_m) {
    const double radius_vox = radius_m / resolution_m;
    radius2 = static_cast<std::int64_t>(std::floor(radius_vox * radius_vox * (1.0 + 1e-9)));
    reach = static_cast<int>(std::floor(std::sqrt(static_cast<double>(radius2))));
    tile_blocks = std::max(1, (2 * reach + kBlockSide - 1) / kBlockSide);
    ring = (reach + kBlockSide - 1) / kBlockSide;
  }
};

// The phase (0-7) of a tile: the parity of its coordinates.
[[nodiscard]] inline int tileColour(const Index3& t) {
  return (t.x() & 1) | ((t.y() & 1) << 1) | ((t.z() & 1) << 2);
}

}  // namespace surfront::detail
