// The hashed voxel block store (docs/design.md §2): 8^3 blocks holding an occupied and a known bitmask,
// looked up through a robin-hood hash map with a mixing hash.
#pragma once

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <tbb/blocked_range.h>
#include <tsl/robin_map.h>

#include <surfront/core/parallel.h>

namespace surfront {

// Voxel index in Z^3: the voxel's centre is (index + 0.5) * resolution. It equals OctoMap's key minus
// 32768, so the two convert exactly.
using Index3 = Eigen::Vector3i;

// Lexicographic order of voxel indices: x first, then y, then z. The order every kernel that sorts
// voxels (thinning, contours) and the ground truth's voxel lists use.
[[nodiscard]] inline bool lexLess(const Index3& a, const Index3& b) {
  if (a.x() != b.x()) return a.x() < b.x();
  if (a.y() != b.y()) return a.y() < b.y();
  return a.z() < b.z();
}

enum class VoxelState : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2 };

// Neighbourhoods by the number of neighbours: faces, faces+edges, faces+edges+vertices.
enum class Connectivity : int { k6 = 6, k18 = 18, k26 = 26 };

inline constexpr int kBlockBits = 3;
inline constexpr int kBlockSide = 1 << kBlockBits;
inline constexpr int kBlockVoxels = kBlockSide * kBlockSide * kBlockSide;
inline constexpr int kMaskWords = kBlockVoxels / 64;
// Offset between OctoMap keys and voxel indices (OctoMap's tree_max_val for depth 16).
inline constexpr int kOctomapKeyOffset = 32768;

// The 26 neighbour offsets ordered so that the first 6 are faces, the first 18 faces and edges.
inline constexpr std::array<std::array<int, 3>, 26> kNeighborOffsets = {{
    {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1},
    {-1, -1, 0}, {1, -1, 0}, {-1, 1, 0}, {1, 1, 0}, {-1, 0, -1}, {1, 0, -1},
    {-1, 0, 1}, {1, 0, 1}, {0, -1, -1}, {0, 1, -1}, {0, -1, 1}, {0, 1, 1},
    {-1, -1, -1}, {1, -1, -1}, {-1, 1, -1}, {1, 1, -1}, {-1, -1, 1}, {1, -1, 1},
    {-1, 1, 1}, {1, 1, 1},
}};

// Linear index of a voxel inside its block: x + 8 y + 64 z, so mask word z is the z-th 8 x 8 slice.
[[nodiscard]] constexpr int localIndex(int x, int y, int z) { return x | (y << 3) | (z << 6); }
// The local index of voxel v inside its block.
[[nodiscard]] inline int localIndexOf(const Index3& v) {
  return localIndex(v.x() & 7, v.y() & 7, v.z() & 7);
}
// The index of the block holding voxel v: v >> 3, rounding down on every axis.
[[nodiscard]] inline Index3 blockIndexOf(const Index3& v) {
  return Index3(v.x() >> kBlockBits, v.y() >> kBlockBits, v.z() >> kBlockBits);
}
// The coordinates inside its block, each in [0, 8), of local index `local`.
[[nodiscard]] inline Index3 localCoords(int local) {
  return Index3(local & 7, (local >> 3) & 7, local >> 6);
}

// 512 bits, one per voxel of a block.
struct BlockMask {
  std::array<std::uint64_t, kMaskWords> words{};

  // Bit i (a local index, in [0, 512)): read, set, clear; fill() sets all 512.
  [[nodiscard]] bool test(int i) const { return (words[i >> 6] >> (i & 63)) & 1U; }
  void set(int i) { words[i >> 6] |= std::uint64_t{1} << (i & 63); }
  void reset(int i) { words[i >> 6] &= ~(std::uint64_t{1} << (i & 63)); }
  void fill() { words.fill(~std::uint64_t{0}); }
  // The number of set bits; whether any is set; whether all are.
  [[nodiscard]] int count() const {
    int n = 0;
    for (auto w : words) n += std::popcount(w);
    return n;
  }
  [[nodiscard]] bool any() const {
    for (auto w : words) if (w) return true;
    return false;
  }
  [[nodiscard]] bool all() const {
    for (auto w : words) if (~w) return false;
    return true;
  }
  // Calls op(local_index) for every set bit, in increasing order.
  template <class Op>
  void forEachSet(Op&& op) const {
    for (int wi = 0; wi < kMaskWords; ++wi) {
      for (std::uint64_t w = words[wi]; w; w &= w - 1) op((wi << 6) | std::countr_zero(w));
    }
  }
  friend bool operator==(const BlockMask&, const BlockMask&) = default;
};

// One 8^3 block of the store: where it is, which of its voxels are known and occupied, and when it
// last changed.
struct VoxelBlock {
  Index3 index = Index3::Zero();  // block index: voxel index >> 3
  BlockMask occupied;             // subset of known
  BlockMask known;
  std::uint64_t version = 0;      // store version of the last change to this block

  // The state of voxel `local`.
  [[nodiscard]] VoxelState state(int local) const {
    if (!known.test(local)) return VoxelState::kUnknown;
    return occupied.test(local) ? VoxelState::kOccupied : VoxelState::kFree;
  }
  // The voxel index of voxel `local`.
  [[nodiscard]] Index3 voxelIndex(int local) const {
    return index * kBlockSide + localCoords(local);
  }
};

// Packs a block index (each coordinate in [-2^20, 2^20)) into 63 bits.
[[nodiscard]] inline std::uint64_t packBlockIndex(const Index3& b) {
  constexpr std::uint64_t kOff = std::uint64_t{1} << 20;
  constexpr std::uint64_t kMask = (std::uint64_t{1} << 21) - 1;
  return ((static_cast<std::uint64_t>(b.x()) + kOff) & kMask) |
         (((static_cast<std::uint64_t>(b.y()) + kOff) & kMask) << 21) |
         (((static_cast<std::uint64_t>(b.z()) + kOff) & kMask) << 42);
}

// splitmix64's finaliser. Packed block keys differ in few low bits, so an identity hash on
// power-of-two tables would crowd them into few buckets (docs/design.md §2).
struct BlockKeyHash {
  // The hash of a packed key (packBlockIndex, packVoxelIndex).
  [[nodiscard]] std::size_t operator()(std::uint64_t k) const {
    k ^= k >> 30;
    k *= 0xbf58476d1ce4e5b9ULL;
    k ^= k >> 27;
    k *= 0x94d049bb133111ebULL;
    k ^= k >> 31;
    return static_cast<std::size_t>(k);
  }
};

// The 27 blocks around a block (the centre included), nullptr where absent. Index
// (dx + 1) + 3 (dy + 1) + 9 (dz + 1) for dx, dy, dz in {-1, 0, 1}.
struct BlockNeighborhood {
  std::array<const VoxelBlock*, 27> blocks{};

  // The block the neighbourhood is around (never nullptr for VoxelStore::neighborhood's).
  [[nodiscard]] const VoxelBlock* centre() const { return blocks[13]; }
  // State of the voxel at local coordinates (x, y, z) of the centre block, each in [-8, 16).
  [[nodiscard]] VoxelState state(int x, int y, int z) const {
    const int bx = (x >> kBlockBits) + 1, by = (y >> kBlockBits) + 1, bz = (z >> kBlockBits) + 1;
    const VoxelBlock* b = blocks[bx + 3 * by + 9 * bz];
    if (b == nullptr) return VoxelState::kUnknown;
    return b->state(localIndex(x & 7, y & 7, z & 7));
  }
  // Whether that voxel is occupied (state(x, y, z) == kOccupied, without the known mask).
  [[nodiscard]] bool occupied(int x, int y, int z) const {
    const VoxelBlock* b = blocks[((x >> 3) + 1) + 3 * ((y >> 3) + 1) + 9 * ((z >> 3) + 1)];
    return b != nullptr && b->occupied.test(localIndex(x & 7, y & 7, z & 7));
  }
  // Occupancy of the 3 x 3 x 3 cube around local voxel (x, y, z) of the centre block (each in
  // [0, 8)), bit (dx + 1) + 3 (dy + 1) + 9 (dz + 1); the centre is bit 13. Voxels away from the block's
  // faces are answered from three mask words of the centre block.
  [[nodiscard]] std::uint32_t occupancy27(int x, int y, int z) const {
    if (x >= 1 && x <= 6 && y >= 1 && y <= 6 && z >= 1 && z <= 6) {
      const auto& w = blocks[13]->occupied.words;
      std::uint32_t m = 0;
      for (int dz = 0; dz < 3; ++dz) {
        const std::uint64_t row = w[z - 1 + dz] >> ((x - 1) + 8 * (y - 1));
        m |= static_cast<std::uint32_t>((row & 7) | (((row >> 8) & 7) << 3) | (((row >> 16) & 7) << 6))
             << (9 * dz);
      }
      return m;
    }
    // On a block face: nine rows of three voxels, each row from one or two blocks.
    std::uint32_t m = 0;
    const bool x_inside = x >= 1 && x <= 6;
    for (int dz = 0; dz < 3; ++dz) {
      const int zz = z + dz - 1, bz = (zz >> kBlockBits) + 1, lz = zz & 7;
      for (int dy = 0; dy < 3; ++dy) {
        const int yy = y + dy - 1, by = (yy >> kBlockBits) + 1, ly = yy & 7;
        std::uint32_t row = 0;
        if (x_inside) {
          const VoxelBlock* b = blocks[1 + 3 * by + 9 * bz];
          if (b) row = static_cast<std::uint32_t>((b->occupied.words[lz] >> ((x - 1) + 8 * ly)) & 7);
        } else {
          for (int dx = 0; dx < 3; ++dx) {
            const int xx = x + dx - 1;
            const VoxelBlock* b = blocks[((xx >> kBlockBits) + 1) + 3 * by + 9 * bz];
            if (b) row |= static_cast<std::uint32_t>((b->occupied.words[lz] >> ((xx & 7) + 8 * ly)) & 1) << dx;
          }
        }
        m |= row << (3 * dy + 9 * dz);
      }
    }
    return m;
  }
  // Calls visitor(offset, state) for each neighbour of the centre block's voxel `local` in the
  // given connectivity.
  template <class Visitor>
  void forEachNeighbor(int local, Connectivity c, Visitor&& visitor) const {
    const Index3 l = localCoords(local);
    const int n = static_cast<int>(c);
    for (int i = 0; i < n; ++i) {
      const auto& o = kNeighborOffsets[i];
      visitor(o, state(l.x() + o[0], l.y() + o[1], l.z() + o[2]));
    }
  }
};

// The map: voxels of one resolution in 8^3 blocks, each block known or Unknown voxel by voxel; a
// block that was never touched is absent and all Unknown. Blocks are kept in slots (a vector, in the
// order they were added) found through a hash table of their indices. Reading from several threads is
// safe; an edit must not run alongside anything else on the store.
class VoxelStore {
 public:
  // An empty store (everything Unknown). Throws ParameterError unless resolution_m is finite and
  // positive.
  explicit VoxelStore(double resolution_m);

  // Edge of a voxel, metres.
  [[nodiscard]] double resolution() const { return resolution_m_; }
  // The blocks, by slot.
  [[nodiscard]] std::size_t blockCount() const { return blocks_.size(); }
  [[nodiscard]] const VoxelBlock& block(std::size_t slot) const { return blocks_[slot]; }
  [[nodiscard]] const std::vector<VoxelBlock>& blocks() const { return blocks_; }

  // Slot of a block, or -1 when absent.
  [[nodiscard]] std::int64_t findSlot(const Index3& block_index) const {
    auto it = slots_.find(packBlockIndex(block_index));
    return it == slots_.end() ? -1 : static_cast<std::int64_t>(it->second);
  }
  // The block, or nullptr when absent.
  [[nodiscard]] const VoxelBlock* findBlock(const Index3& block_index) const {
    const std::int64_t s = findSlot(block_index);
    return s < 0 ? nullptr : &blocks_[static_cast<std::size_t>(s)];
  }
  // The state of a voxel (one hash lookup; VoxelAccessor caches the block).
  [[nodiscard]] VoxelState state(const Index3& voxel) const {
    const VoxelBlock* b = findBlock(blockIndexOf(voxel));
    return b == nullptr ? VoxelState::kUnknown : b->state(localIndexOf(voxel));
  }
  // The 27 blocks around the block in `slot`: from the neighbour table when it is ready, else by 26
  // hash lookups.
  [[nodiscard]] BlockNeighborhood neighborhood(std::size_t slot) const;
  // True while the table of each block's 26 neighbours' slots is up to date (refreshExposed builds it;
  // any edit makes it stale): then neighborSlot() may be called.
  [[nodiscard]] bool neighborTableReady() const {
    return exposed_version_ == version_ && neighbor_slots_.size() == blocks_.size();
  }
  // The slot of the block at offset (dx, dy, dz) from block `slot`, i = (dx+1) + 3 (dy+1) + 9 (dz+1),
  // or -1 when there is none. Requires neighborTableReady().
  [[nodiscard]] std::int32_t neighborSlot(std::size_t slot, int i) const {
    return neighbor_slots_[slot][static_cast<std::size_t>(i)];
  }

  // Edits. Each bumps the store version and stamps the touched blocks with it. Blocks are appended,
  // so references to blocks and accessors made before an edit must not be used after it.
  void setState(const Index3& voxel, VoxelState s);
  // setState(voxels[i], states[i]) for every i (the spans have one length; the last state of a voxel
  // given twice wins), as one edit: one version bump, one block lookup per run of voxels in the same
  // block. Unknown written to an absent block makes none, and an edit that writes nothing bumps nothing.
  void setStates(std::span<const Index3> voxels, std::span<const VoxelState> states);
  // Sets every voxel of the inclusive box [lo, hi].
  void fillBox(const Index3& lo, const Index3& hi, VoxelState s);
  // Adopts blocks built elsewhere (the converter), which must have distinct indices. Stamps them.
  void adoptBlocks(std::vector<VoxelBlock> blocks);

  // Change tracking: the store version grows with every edit; blocks keep the version of their last
  // change, so a stage can redo only the blocks changed since the version it last saw.
  [[nodiscard]] std::uint64_t version() const { return version_; }
  // The slots of the blocks changed after `version`, ascending.
  [[nodiscard]] std::vector<std::size_t> changedSince(std::uint64_t version) const;

  // Exposed occupied voxels: occupied with at least one face neighbour not occupied. Kept sorted by
  // (block slot, local index); brought up to date by refreshExposed(), which conversion calls. After
  // the first refresh, a refresh redoes only the blocks edited since the last one and their face
  // neighbours (plus a pass over the per-block masks to write the list); the list is the same as a
  // refresh of every block would give.
  void refreshExposed(bool threaded = true);
  // The mask of block `slot`'s exposed voxels. Requires exposedUpToDate().
  [[nodiscard]] const BlockMask& exposedMask(std::size_t slot) const { return exposed_masks_[slot]; }
  // All blocks' exposed masks, by slot. Requires exposedUpToDate().
  [[nodiscard]] const std::vector<BlockMask>& exposedMasks() const { return exposed_masks_; }
  // Whether the exposed list reflects the last edit.
  [[nodiscard]] bool exposedUpToDate() const { return exposed_version_ == version_; }
  // Throws std::logic_error when the store was edited after the last refreshExposed().
  [[nodiscard]] const std::vector<Index3>& exposedVoxels() const;

  // Counts over all blocks, at full resolution: occupied, known (occupied or Free) and Free voxels.
  [[nodiscard]] std::uint64_t occupiedCount() const;
  [[nodiscard]] std::uint64_t knownCount() const;
  [[nodiscard]] std::uint64_t freeCount() const { return knownCount() - occupiedCount(); }
  // Bytes held by blocks, the hash table and the exposed list.
  [[nodiscard]] std::size_t memoryBytes() const;
  // Inclusive voxel-index bounds of known voxels; false when nothing is known.
  [[nodiscard]] bool knownBounds(Index3* lo, Index3* hi) const;

  // The centre of voxel v, metres.
  [[nodiscard]] Eigen::Vector3d centre(const Index3& v) const {
    return (v.cast<double>().array() + 0.5).matrix() * resolution_m_;
  }
  // The voxel holding point p (metres): floor(p / resolution) per axis.
  [[nodiscard]] Index3 indexOf(const Eigen::Vector3d& p) const;

  // Runs op(block, slot) over every block, in parallel over chunks of `grain` blocks when threaded.
  // op is copied per task, so it may own an accessor.
  template <class Op>
  void forEachBlock(const Op& op, bool threaded = true, std::size_t grain = 16) const {
    if (!threaded) {
      Op local = op;
      for (std::size_t s = 0; s < blocks_.size(); ++s) local(blocks_[s], s);
      return;
    }
    parallelFor(tbb::blocked_range<std::size_t>(0, blocks_.size(), grain),
                [&](const tbb::blocked_range<std::size_t>& r) {
                  Op local = op;
                  for (std::size_t s = r.begin(); s != r.end(); ++s) local(blocks_[s], s);
                });
  }

  // Same states in every voxel (versions and slot order are not compared).
  [[nodiscard]] bool sameStates(const VoxelStore& other) const;

 private:
  VoxelBlock& touchBlock(const Index3& block_index);
  // Stamps an edited block with the current version (and notes it among the blocks touched since the
  // last refresh).
  void stamp(VoxelBlock& b);
  // refreshExposed's list after an incremental refresh, from the list of the first old_count slots
  // (exposed_offset_ their offsets in it): the slots in `rewrite` (ascending; those whose exposed
  // voxels changed, and every slot from old_count on) are written anew, the others move.
  void refreshList(std::size_t old_count, const std::vector<std::size_t>& rewrite);
  [[nodiscard]] BlockNeighborhood fromTable(std::size_t slot) const;

  double resolution_m_;
  std::vector<VoxelBlock> blocks_;
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> slots_;
  std::uint64_t version_ = 0;
  std::vector<Index3> exposed_;
  std::vector<BlockMask> exposed_masks_;  // per slot, as of exposed_version_
  std::vector<std::size_t> exposed_offset_;  // per slot (and one past the last), where its run starts in exposed_
  std::uint64_t exposed_version_ = 0;
  std::vector<std::uint32_t> touched_;  // the slots edited since the last refresh, each once
  // Per block, the slots of its 27 neighbours (-1: absent), built by refreshExposed and valid while
  // exposed_version_ == version_; saves the 26 hash lookups of each neighborhood() call.
  std::vector<std::array<std::int32_t, 27>> neighbor_slots_;
};

// Reads voxel states, caching the last block it touched. Not thread-safe: one per task.
class VoxelAccessor {
 public:
  // Reads `store`, which must outlive the accessor and not be edited while it is used.
  explicit VoxelAccessor(const VoxelStore& store) : store_(&store) {}

  // The state of a voxel, as VoxelStore::state.
  [[nodiscard]] VoxelState state(const Index3& voxel) {
    const Index3 b = blockIndexOf(voxel);
    if (!cached_valid_ || b != cached_index_) {
      cached_index_ = b;
      cached_ = store_->findBlock(b);
      cached_valid_ = true;
    }
    return cached_ == nullptr ? VoxelState::kUnknown : cached_->state(localIndexOf(voxel));
  }
  // Whether the voxel is occupied; whether it is known (occupied or Free).
  [[nodiscard]] bool occupied(const Index3& v) { return state(v) == VoxelState::kOccupied; }
  [[nodiscard]] bool known(const Index3& v) { return state(v) != VoxelState::kUnknown; }

 private:
  const VoxelStore* store_;
  const VoxelBlock* cached_ = nullptr;
  Index3 cached_index_ = Index3::Zero();
  bool cached_valid_ = false;
};

}  // namespace surfront
