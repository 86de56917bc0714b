// Shared machinery of the surface stencil kernels (normals, edges, boundary filter): where each exposed
// voxel sits in the per-voxel arrays, without a hash lookup per neighbour, and a block with a margin
// of its neighbours' bits laid out as rows, so a stencil reads a row of neighbours with one shift.
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// For bit (dx+1) + 3 (dy+1) + 9 (dz+1) of a 3 x 3 x 3 cube, the position of (dx, dy, dz) in
// kNeighborOffsets (26 for the centre).
inline constexpr std::array<std::uint8_t, 27> kOffsetOfCubeBit = [] {
  std::array<std::uint8_t, 27> t{};
  t[13] = 26;
  for (int k = 0; k < 26; ++k) {
    const auto& o = kNeighborOffsets[k];
    t[(o[0] + 1) + 3 * (o[1] + 1) + 9 * (o[2] + 1)] = static_cast<std::uint8_t>(k);
  }
  return t;
}();

// For each 9-bit plane dz of a 3 x 3 x 3 cube (bits (dx+1) + 3 (dy+1)), the same cells as bits by
// kNeighborOffsets position (the centre left out), so a cube converts with three table reads.
inline constexpr std::array<std::array<std::uint32_t, 512>, 3> kOffsetMaskOfPlane = [] {
  std::array<std::array<std::uint32_t, 512>, 3> t{};
  for (int dz = 0; dz < 3; ++dz)
    for (int bits = 0; bits < 512; ++bits)
      for (int b = 0; b < 9; ++b) {
        const int cube_bit = b + 9 * dz;
        if (((bits >> b) & 1) != 0 && cube_bit != 13) t[dz][bits] |= 1U << kOffsetOfCubeBit[cube_bit];
      }
  return t;
}();

// A 3 x 3 x 3 cube (bit (dx+1) + 3 (dy+1) + 9 (dz+1)) as bits by kNeighborOffsets position, the
// centre left out.
[[nodiscard]] inline std::uint32_t offsetMaskOfCube(std::uint32_t cube) {
  return kOffsetMaskOfPlane[0][cube & 511U] | kOffsetMaskOfPlane[1][(cube >> 9) & 511U] | kOffsetMaskOfPlane[2][cube >> 18];
}

// Margin of neighbour voxels kept around a block: enough for a (2r+1)^3 stencil with r <= 2.
inline constexpr int kRowPad = 2;
inline constexpr int kRowSide = kBlockSide + 2 * kRowPad;  // 12

// One bit mask of a block and a kRowPad margin, as kRowSide x kRowSide rows of kRowSide bits along x.
// Row (y, z) holds local coordinates x in [-kRowPad, 8 + kRowPad) at bits x + kRowPad.
struct PaddedRows {
  std::array<std::uint16_t, kRowSide * kRowSide> rows{};

  [[nodiscard]] static constexpr std::size_t rowIndex(int y, int z) {
    return static_cast<std::size_t>((y + kRowPad) + kRowSide * (z + kRowPad));
  }
  [[nodiscard]] std::uint16_t row(int y, int z) const { return rows[rowIndex(y, z)]; }
  [[nodiscard]] bool test(int x, int y, int z) const { return (row(y, z) >> (x + kRowPad)) & 1U; }
  // Sets the bit of (x, y, z), each in [-kRowPad, 8 + kRowPad).
  void set(int x, int y, int z) { rows[rowIndex(y, z)] |= static_cast<std::uint16_t>(1U << (x + kRowPad)); }
  // The 3 x 3 x 3 cube around (x, y, z) (each in [1 - kRowPad, 6 + kRowPad]) as 27 bits, bit
  // (dx+1) + 3 (dy+1) + 9 (dz+1).
  [[nodiscard]] std::uint32_t cube(int x, int y, int z) const {
    std::uint32_t c = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        c |= ((static_cast<std::uint32_t>(row(y + dy, z + dz)) >> (x - 1 + kRowPad)) & 7U) << (3 * (dy + 1) + 9 * (dz + 1));
    return c;
  }
  // The set neighbours of (x, y, z) as a 26-bit mask by kNeighborOffsets position.
  [[nodiscard]] std::uint32_t neighborMask(int x, int y, int z) const {
    return offsetMaskOfCube(cube(x, y, z));
  }

  // Fills the rows of y, z in [-pad, 8 + pad) from the 27 blocks of nb (the rest stay as they were);
  // mask_of(block) gives the mask to read (nullptr: empty). A 3^3 stencil needs pad 1: 100 rows of 144.
  template <class MaskOf>
  void build(const BlockNeighborhood& nb, MaskOf&& mask_of, int pad = kRowPad) {
    // The 27 masks once, not three per row: a row costs loads and shifts only.
    std::array<const BlockMask*, 27> masks;
    for (int i = 0; i < 27; ++i) masks[i] = nb.blocks[i] == nullptr ? nullptr : mask_of(*nb.blocks[i]);
    for (int pz = kRowPad - pad; pz < kRowSide - kRowPad + pad; ++pz) {
      const int z = pz - kRowPad;
      const int bz = (z >> kBlockBits) + 1, lz = z & 7;
      // The plane's 3 x 3 mask words (8 x 8 slices), zero for absent blocks: each row is then three
      // byte extracts, with no test per row.
      std::uint64_t w[3][3];
      for (int by = 0; by < 3; ++by)
        for (int bx = 0; bx < 3; ++bx) {
          const BlockMask* m = masks[bx + 3 * by + 9 * bz];
          w[by][bx] = m == nullptr ? 0U : m->words[lz];
        }
      for (int py = kRowPad - pad; py < kRowSide - kRowPad + pad; ++py) {
        const int y = py - kRowPad;
        const int by = (y >> kBlockBits) + 1;
        const unsigned sh = static_cast<unsigned>((y & 7) * 8);
        const auto r8 = [&](int bx) { return static_cast<std::uint32_t>((w[by][bx] >> sh) & 0xffU); };
        rows[py + kRowSide * pz] = static_cast<std::uint16_t>(
            (r8(0) >> (8 - kRowPad)) | (r8(1) << kRowPad) | ((r8(2) & ((1U << kRowPad) - 1)) << 10));
      }
    }
  }
};

// Occupied and known bits around a block.
struct PaddedBlock {
  PaddedRows occupied;
  PaddedRows known;

  void build(const BlockNeighborhood& nb, int pad = kRowPad) {
    occupied.build(nb, [](const VoxelBlock& b) { return &b.occupied; }, pad);
    known.build(nb, [](const VoxelBlock& b) { return &b.known; }, pad);
  }
  [[nodiscard]] bool isOccupied(int x, int y, int z) const { return occupied.test(x, y, z); }
  [[nodiscard]] bool isKnown(int x, int y, int z) const { return known.test(x, y, z); }
  // True when one of the six faces of (x, y, z) is Unknown.
  [[nodiscard]] bool touchesUnknown(int x, int y, int z) const {
    const unsigned sh = static_cast<unsigned>(x + kRowPad);
    const unsigned xs = (known.row(y, z) >> (sh - 1)) & 5U;  // bits of x - 1 and x + 1
    return xs != 5U || !known.test(x, y - 1, z) || !known.test(x, y + 1, z) ||
           !known.test(x, y, z - 1) || !known.test(x, y, z + 1);
  }
};

// A fixed right-handed tangent frame (t1, t2, n) for a unit normal. t1 comes from the global axis
// least aligned with n, so neighbouring voxels with similar normals get similar frames.
inline void tangentBasis(const Eigen::Vector3f& n, Eigen::Vector3f* t1, Eigen::Vector3f* t2) {
  const Eigen::Vector3f a = std::abs(n.x()) <= std::abs(n.y()) && std::abs(n.x()) <= std::abs(n.z())
                                ? Eigen::Vector3f::UnitX()
                                : (std::abs(n.y()) <= std::abs(n.z()) ? Eigen::Vector3f::UnitY()
                                                                      : Eigen::Vector3f::UnitZ());
  *t1 = (a - a.dot(n) * n).normalized();
  *t2 = n.cross(*t1);
}

// Slot in BlockNeighborhood::blocks of the block holding local coordinates (x, y, z), each in [-8, 16).
[[nodiscard]] constexpr int neighborBlockSlot(int x, int y, int z) {
  return ((x >> kBlockBits) + 1) + 3 * ((y >> kBlockBits) + 1) + 9 * ((z >> kBlockBits) + 1);
}

// kNeighborOffsets as columns of floats, padded to whole groups of four with zero offsets (inverse
// length 0), for four-wide loops over all offsets; and the offset back along each. Built from the constexpr offsets
// (globals of other sources may not be constructed yet), with the same float operations as
// NeighborTables, so the same values.
inline constexpr int kOffsetLanes = 28;  // 26 rounded up to whole groups of four
struct NeighborColumns {
  alignas(16) std::array<float, kOffsetLanes> x{}, y{}, z{}, inv_len{};
  std::array<std::int8_t, 26> opposite{};
  NeighborColumns() {
    for (int k = 0; k < 26; ++k) {
      const auto& o = kNeighborOffsets[k];
      x[k] = static_cast<float>(o[0]);
      y[k] = static_cast<float>(o[1]);
      z[k] = static_cast<float>(o[2]);
      inv_len[k] = 1.0f / std::sqrt(x[k] * x[k] + y[k] * y[k] + z[k] * z[k]);
      for (int j = 0; j < 26; ++j)
        if (kNeighborOffsets[j][0] == -o[0] && kNeighborOffsets[j][1] == -o[1] && kNeighborOffsets[j][2] == -o[2])
          opposite[k] = static_cast<std::int8_t>(j);
    }
  }
};
inline const NeighborColumns kNeighborColumns;

// The cosines (v . o) / |o| between a vector and the 26 neighbour offsets o (0 in the padding lanes),
// four at a time with SSE where there is SSE, and masks of the offsets they select (bits by
// kNeighborOffsets position). The SSE and the scalar code do the same float operations in the same
// order, so they give the same bits.
struct OffsetCosines {
  static constexpr int kLanes = kOffsetLanes;
  alignas(16) std::array<float, kLanes> cos;

  explicit OffsetCosines(const Eigen::Vector3f& v) {
    const NeighborColumns& t = kNeighborColumns;
#if defined(__SSE2__)
    const __m128 vx = _mm_set1_ps(v.x()), vy = _mm_set1_ps(v.y()), vz = _mm_set1_ps(v.z());
    for (int g = 0; g < kLanes; g += 4) {
      const __m128 dot = _mm_add_ps(_mm_add_ps(_mm_mul_ps(vx, _mm_load_ps(&t.x[g])), _mm_mul_ps(vy, _mm_load_ps(&t.y[g]))),
                                    _mm_mul_ps(vz, _mm_load_ps(&t.z[g])));
      _mm_store_ps(&cos[g], _mm_mul_ps(dot, _mm_load_ps(&t.inv_len[g])));
    }
#else
    for (int k = 0; k < kLanes; ++k) cos[k] = (v.x() * t.x[k] + v.y() * t.y[k] + v.z() * t.z[k]) * t.inv_len[k];
#endif
  }
  // The offsets with cosine above c.
  [[nodiscard]] std::uint32_t above(float c) const {
    std::uint32_t out = 0;
#if defined(__SSE2__)
    // A compare and a sign mask per four: a scalar loop is a compare and a shift per offset.
    const __m128 limit = _mm_set1_ps(c);
    for (int g = 0; g < kLanes; g += 4)
      out |= static_cast<std::uint32_t>(_mm_movemask_ps(_mm_cmpgt_ps(_mm_load_ps(&cos[g]), limit))) << g;
#else
    for (int k = 0; k < kLanes; ++k) out |= static_cast<std::uint32_t>(cos[k] > c) << k;
#endif
    return out & kAllOffsets;
  }
  // The offsets with |cosine| at most c.
  [[nodiscard]] std::uint32_t absAtMost(float c) const {
    std::uint32_t out = 0;
#if defined(__SSE2__)
    const __m128 limit = _mm_set1_ps(c), sign = _mm_set1_ps(-0.0f);
    for (int g = 0; g < kLanes; g += 4)
      out |= static_cast<std::uint32_t>(_mm_movemask_ps(_mm_cmple_ps(_mm_andnot_ps(sign, _mm_load_ps(&cos[g])), limit))) << g;
#else
    for (int k = 0; k < kLanes; ++k) out |= static_cast<std::uint32_t>(std::abs(cos[k]) <= c) << k;
#endif
    return out & kAllOffsets;
  }

 private:
  static constexpr std::uint32_t kAllOffsets = (1U << 26) - 1;
};

// kNeighborOffsets as float vectors, their squared lengths and inverse lengths.
struct NeighborTables {
  std::array<Eigen::Vector3f, 26> offsets;
  std::array<float, 26> len2, len, inv_len;
  NeighborTables();
};
extern const NeighborTables kNeighborTables;

// Throws ParameterError when `normals` was not computed for the store's current exposed voxels.
void checkNormalsMatch(const VoxelStore& store, const SurfaceNormals& normals, const char* caller);

// The exposed voxels' SlotIndex for `store`: the normals' own, or, when they were computed on another
// (equal) copy of the store, one built into *own.
[[nodiscard]] inline const SlotIndex& exposedSlots(const VoxelStore& store, const SurfaceNormals& normals,
                                                   SlotIndex* own, bool threaded = true) {
  if (normals.index.slots().builtFor(store)) return normals.index.slots();
  *own = SlotIndex(store, normals.voxels, threaded);
  return *own;
}

// The voxels whose flag is non-zero, in order, with their normals (`voxels`, `normals` and `flags`
// aligned); counted and copied in parallel ranges when `threaded`.
[[nodiscard]] VoxelSet selectVoxels(const std::vector<Index3>& voxels, const std::vector<Eigen::Vector3f>& normals,
                                    const std::vector<std::uint8_t>& flags, bool threaded = true);

// The 27-block neighbourhood of any block index, including absent centres.
[[nodiscard]] BlockNeighborhood neighborhoodOf(const VoxelStore& store, const Index3& block_index);

// Per-thread, direct-mapped caches of the kernels (the normals' fits, the edge stage's gap tests) last
// one kernel call: a task starts a call with startCall(number), after which what an earlier call left
// reads as empty, so that a call's time does not depend on earlier calls (a benchmark repeating one map
// would otherwise time a cache already holding that map's entries). The entries never change a result.
// Each entry carries the generation it was written in (Entry::generation, 0 in an empty one) and counts
// only in its own: starting a call costs nothing, where emptying the 2^15 entries (half a megabyte) cost
// more than an incremental update's few hundred lookups.
template <class Entry, int Bits>
struct CallCache {
  static constexpr int kBits = Bits;
  std::array<Entry, 1 << Bits> entries{};

  // Starts call c unless it is the current one: entries written before read as empty.
  void startCall(std::uint64_t c) {
    if (call_ == c) return;
    call_ = c;
    if (++generation_ == 0) {  // wrapped: the old entries' generations come round again
      entries.fill(Entry{});
      generation_ = 1;
    }
  }
  // Whether entry e was written in the current call (and then holds its key and value).
  [[nodiscard]] bool current(const Entry& e) const { return e.generation == generation_; }
  // Marks e as written in the current call.
  void stamp(Entry& e) const { e.generation = generation_; }

 private:
  std::uint64_t call_ = 0;        // 0: none yet
  std::uint32_t generation_ = 0;  // of call_; entries start at 0, never current
};

// A number for a new kernel call, for CallCache::startCall: from 1, never the same twice.
[[nodiscard]] std::uint64_t newKernelCall();

}  // namespace surfront
