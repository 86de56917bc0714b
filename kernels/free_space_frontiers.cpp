#include <surfront/kernels/free_space_frontiers.h>

#include <cstddef>

namespace surfront {

namespace {

// Bits of one 64-bit z-slice word (bit = x + 8 y) on the slice's borders.
constexpr std::uint64_t kColumnX0 = 0x0101010101010101ULL;
constexpr std::uint64_t kColumnX7 = 0x8080808080808080ULL;

// Slots of the face neighbours in BlockNeighborhood's 27-entry table.
constexpr int kBlockXMinus = 12, kBlockXPlus = 14, kBlockYMinus = 10, kBlockYPlus = 16,
              kBlockZMinus = 4, kBlockZPlus = 22;

[[nodiscard]] std::uint64_t knownWord(const VoxelBlock* b, int z) {
  return b == nullptr ? 0 : b->known.words[z];
}

// The frontier mask of the centre block. Absent neighbour blocks are entirely Unknown, so their
// known words read as zero.
struct FrontierMaskOp {
  [[nodiscard]] BlockMask operator()(const BlockNeighborhood& nb) const {
    const VoxelBlock& b = *nb.centre();
    BlockMask out;
    const VoxelBlock* xm_block = nb.blocks[kBlockXMinus];
    const VoxelBlock* xp_block = nb.blocks[kBlockXPlus];
    const VoxelBlock* ym_block = nb.blocks[kBlockYMinus];
    const VoxelBlock* yp_block = nb.blocks[kBlockYPlus];
    for (int z = 0; z < kMaskWords; ++z) {
      const std::uint64_t known = b.known.words[z];
      const std::uint64_t free = known & ~b.occupied.words[z];
      if (free == 0) continue;
      // Knownness of each voxel's neighbour at x-1, x+1, y-1, y+1, z-1, z+1, bit-aligned with it.
      const std::uint64_t xm = ((known << 1) & ~kColumnX0) | ((knownWord(xm_block, z) >> 7) & kColumnX0);
      const std::uint64_t xp = ((known >> 1) & ~kColumnX7) | ((knownWord(xp_block, z) << 7) & kColumnX7);
      const std::uint64_t ym = (known << 8) | (knownWord(ym_block, z) >> 56);
      const std::uint64_t yp = (known >> 8) | (knownWord(yp_block, z) << 56);
      const std::uint64_t zm = z > 0 ? b.known.words[z - 1] : knownWord(nb.blocks[kBlockZMinus], 7);
      const std::uint64_t zp =
          z < kMaskWords - 1 ? b.known.words[z + 1] : knownWord(nb.blocks[kBlockZPlus], 0);
      out.words[z] = free & ~(xm & xp & ym & yp & zm & zp);
    }
    return out;
  }
};

[[nodiscard]] bool hasFree(const VoxelBlock& b) {
  for (int w = 0; w < kMaskWords; ++w)
    if (b.known.words[w] & ~b.occupied.words[w]) return true;
  return false;
}

}  // namespace

std::vector<BlockMask> freeSpaceFrontierMasks(const VoxelStore& store, bool threaded) {
  std::vector<BlockMask> masks(store.blockCount());
  store.forEachBlock(
      [&](const VoxelBlock& b, std::size_t slot) {
        // Most blocks of a map are all-free interiors or surface-only: the neighbourhood's six hash
        // lookups are the expensive part, so skip blocks that cannot hold a frontier first.
        if (!hasFree(b)) return;
        masks[slot] = FrontierMaskOp{}(store.neighborhood(slot));
      },
      threaded, 64);
  return masks;
}

BlockMask freeSpaceFrontierMask(const VoxelStore& store, std::size_t slot) {
  if (!hasFree(store.block(slot))) return {};
  return FrontierMaskOp{}(store.neighborhood(slot));
}

std::vector<Index3> maskedVoxels(const VoxelStore& store, const std::vector<BlockMask>& masks, bool threaded) {
  // Exclusive prefix sum of the per-block counts gives each block its output range, so the parallel
  // fill writes the (slot, local index) order without per-block vectors.
  std::vector<std::size_t> offset(masks.size() + 1, 0);
  for (std::size_t s = 0; s < masks.size(); ++s) offset[s + 1] = offset[s] + masks[s].count();
  std::vector<Index3> out(offset.back());
  store.forEachBlock(
      [&](const VoxelBlock& b, std::size_t slot) {
        std::size_t i = offset[slot];
        masks[slot].forEachSet([&](int l) { out[i++] = b.voxelIndex(l); });
      },
      threaded, 64);
  return out;
}

std::vector<Index3> detectFreeSpaceFrontiers(const VoxelStore& store, bool threaded) {
  return maskedVoxels(store, freeSpaceFrontierMasks(store, threaded), threaded);
}

}  // namespace surfront
