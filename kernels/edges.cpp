#include <surfront/kernels/edges.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <string>
#include <utility>

#include <surfront/core/error.h>
#include <surfront/kernels/internal/stage_reuse.h>
#include <surfront/kernels/internal/surface_index.h>

#if defined(__SSE2__)
#include <immintrin.h>
#endif

namespace surfront {

void EdgeParams::validate() const {
  using std::numbers::pi;
  if (!(theta_gap_rad > 0.0 && theta_gap_rad < pi)) {
    throw ParameterError("EdgeParams.theta_gap_rad must be in (0, pi) radians, got " +
                         std::to_string(theta_gap_rad));
  }
  if (!(theta_t_rad > 0.0 && theta_t_rad < pi / 2)) {
    throw ParameterError("EdgeParams.theta_t_rad must be in (0, pi/2) radians, got " +
                         std::to_string(theta_t_rad));
  }
  if (!(kappa > 0.0 && kappa < 1.0)) {
    throw ParameterError("EdgeParams.kappa must be in (0, 1) (mean sine of the normal deviation), got " +
                         std::to_string(kappa));
  }
}

namespace {

// Rounding slack of the gap test: grid-aligned gaps of exactly theta_gap stay non-edges, and two
// neighbours projecting onto the same direction do not read as a gap of 2 pi.
constexpr double kAngleSlackRad = 1e-3;
constexpr float kSinSlack = 1e-4f;
// Neighbours whose projection is shorter than 0.2 of their distance (within 11.5 degrees of the
// normal) carry no reliable direction in the tangent plane.
constexpr float kMinProjected2 = 0.2f * 0.2f;

// Pseudo-angle of (x, y) in [0, 4), monotonic in the true angle, with p(angle + pi) = p(angle) + 2,
// so sorting and the half-plane test need no atan2.
inline float diamondAngle(float x, float y) {
  if (y >= 0.0f) return x >= 0.0f ? y / (x + y) : 1.0f - x / (y - x);
  return x < 0.0f ? 2.0f - y / (-x - y) : 3.0f + x / (x - y);
}

// The 26 neighbour offsets projected onto a tangent plane (basis t1, t2), four at a time with SSE
// where there is SSE: per offset its coordinates, its pseudo-angle, and in `directed` (bits by
// kNeighborOffsets position) whether the projection is long enough to carry a direction. The SSE and
// the scalar code do the same float operations in the same order as Eigen's d.dot(t) and
// diamondAngle, so they give the same bits; the pseudo-angle is written as quadrant + |one
// coordinate| / (|x| + |y|), which is that same division in each quadrant.
struct TangentProjections {
  alignas(16) std::array<float, kOffsetLanes> x, y, angle;
  std::uint32_t directed = 0;

  TangentProjections(const Eigen::Vector3f& t1, const Eigen::Vector3f& t2) {
    const NeighborColumns& t = kNeighborColumns;
#if defined(__SSE2__)
    const __m128 ux = _mm_set1_ps(t1.x()), uy = _mm_set1_ps(t1.y()), uz = _mm_set1_ps(t1.z());
    const __m128 wx = _mm_set1_ps(t2.x()), wy = _mm_set1_ps(t2.y()), wz = _mm_set1_ps(t2.z());
    const __m128 min2 = _mm_set1_ps(kMinProjected2), zero = _mm_setzero_ps(), sign = _mm_set1_ps(-0.0f);
    for (int g = 0; g < kOffsetLanes; g += 4) {
      const __m128 ox = _mm_load_ps(&t.x[g]), oy = _mm_load_ps(&t.y[g]), oz = _mm_load_ps(&t.z[g]);
      // Eigen sums a 3-vector dot product as x + (y + z).
      const __m128 px = _mm_add_ps(_mm_mul_ps(ox, ux), _mm_add_ps(_mm_mul_ps(oy, uy), _mm_mul_ps(oz, uz)));
      const __m128 py = _mm_add_ps(_mm_mul_ps(ox, wx), _mm_add_ps(_mm_mul_ps(oy, wy), _mm_mul_ps(oz, wz)));
      const __m128 len2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(ox, ox), _mm_mul_ps(oy, oy)), _mm_mul_ps(oz, oz));
      const __m128 long_enough = _mm_cmpnlt_ps(_mm_add_ps(_mm_mul_ps(px, px), _mm_mul_ps(py, py)), _mm_mul_ps(min2, len2));
      directed |= static_cast<std::uint32_t>(_mm_movemask_ps(long_enough)) << g;
      const __m128 ax = _mm_andnot_ps(sign, px), ay = _mm_andnot_ps(sign, py);
      const __m128 x_pos = _mm_cmpge_ps(px, zero), y_pos = _mm_cmpge_ps(py, zero);
      // Quadrants 0 (x, y >= 0) and 2 (x, y < 0) divide |y|, quadrants 1 and 3 divide |x|.
      const __m128 same = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_castps_si128(x_pos), _mm_castps_si128(y_pos)));
      const __m128 num = _mm_or_ps(_mm_and_ps(same, ay), _mm_andnot_ps(same, ax));
      const __m128 quadrant = _mm_or_ps(_mm_and_ps(y_pos, _mm_andnot_ps(x_pos, _mm_set1_ps(1.0f))),
                                        _mm_andnot_ps(y_pos, _mm_or_ps(_mm_andnot_ps(x_pos, _mm_set1_ps(2.0f)),
                                                                       _mm_and_ps(x_pos, _mm_set1_ps(3.0f)))));
      _mm_store_ps(&x[g], px);
      _mm_store_ps(&y[g], py);
      _mm_store_ps(&angle[g], _mm_add_ps(quadrant, _mm_div_ps(num, _mm_add_ps(ax, ay))));
    }
#else
    for (int k = 0; k < kOffsetLanes; ++k) {
      const float ox = t.x[k], oy = t.y[k], oz = t.z[k];
      x[k] = ox * t1.x() + (oy * t1.y() + oz * t1.z());
      y[k] = ox * t2.x() + (oy * t2.y() + oz * t2.z());
      const float len2 = ox * ox + oy * oy + oz * oz;
      directed |= static_cast<std::uint32_t>(!(x[k] * x[k] + y[k] * y[k] < kMinProjected2 * len2)) << k;
      angle[k] = diamondAngle(x[k], y[k]);
    }
#endif
    directed &= (1U << 26) - 1;
  }
};

// Sectors of the pseudo-angle for a quick gap bound: 32 sectors of 1/8 pseudo unit each, 7.1 to 14.1
// degrees of true angle. A largest gap spanning r empty sectors is at least the narrowest r
// consecutive sectors and at most the widest r + 2, which decides most voxels without sorting.
constexpr int kSectors = 32;

struct SectorSpans {
  std::array<float, kSectors + 3> min_span{}, max_span{};
  SectorSpans() {
    const auto true_angle = [](double p) {
      const double q = std::floor(p), f = p - q;
      return q * std::numbers::pi / 2 + std::atan2(f, 1.0 - f);
    };
    for (int k = 0; k <= kSectors + 2; ++k) {
      double lo = 1e9, hi = 0;
      for (int s = 0; s < kSectors; ++s) {
        const double a = true_angle(s / 8.0), b = true_angle((s + k) / 8.0 - 4.0 * ((s + k) / kSectors)) +
                                                  2 * std::numbers::pi * ((s + k) / kSectors);
        lo = std::min(lo, b - a);
        hi = std::max(hi, b - a);
      }
      // Rounding margins: the sector of a vector on a border may go either way.
      min_span[k] = static_cast<float>(lo - 1e-4);
      max_span[k] = static_cast<float>(hi + 1e-4);
    }
  }
};
const SectorSpans kSectorSpans;

// Longest circular run of set bits of a 32-bit mask (32 when all set).
inline int longestCircularRun(std::uint32_t m) {
  int run = 0;
  while (m != 0 && run < kSectors) {
    m &= (m << 1) | (m >> 31);
    ++run;
  }
  return run;
}

// Results of the gap test by (occupied-neighbour mask, normal bits), the whole input of the test for
// given angles. Surfaces repeat few neighbourhoods and a pattern's normal is nearly always the same,
// so most voxels skip the projection and sorting. Direct-mapped; an entry is only used when its key
// matches exactly, so the cache changes no result. Per thread, so tasks share it without locks or
// per-task copies; it lasts one detectEdges call (CallCache), so its entries never outlive the angles
// they were computed with.
struct GapEntry {
  std::uint32_t tag = 0;  // neighbour mask | kFilled
  std::array<std::uint32_t, 3> n{};
  bool result = false;
  std::uint32_t generation = 0;  // CallCache's: 0 empty
};
struct GapCache : CallCache<GapEntry, 15> {
  using Entry = GapEntry;
  static constexpr std::uint32_t kFilled = 1U << 26;
  Entry& slot(std::uint32_t tag, const std::array<std::uint32_t, 3>& n) {
    std::uint32_t h = tag * 0x9E3779B1U;
    h ^= n[0] * 0x85EBCA77U;
    h ^= n[1] * 0xC2B2AE3DU;
    h ^= n[2] * 0x27D4EB2FU;
    h ^= h >> 15;
    return entries[(h * 0x9E3779B1U) >> (32 - kBits)];
  }
};

GapCache& gapCache() {
  static thread_local GapCache cache;
  return cache;
}


// Cells of a block and a one-voxel margin, numbered (x + 1) + 10 (y + 1) + 100 (z + 1), and per
// neighbour offset the step in that numbering.
constexpr int kPadSide = kBlockSide + 2;
constexpr int padIndex(int x, int y, int z) { return (x + 1) + kPadSide * ((y + 1) + kPadSide * (z + 1)); }
constexpr std::array<int, 26> kPadDelta = [] {
  std::array<int, 26> t{};
  for (int k = 0; k < 26; ++k)
    t[k] = kNeighborOffsets[k][0] + kPadSide * (kNeighborOffsets[k][1] + kPadSide * kNeighborOffsets[k][2]);
  return t;
}();

// For neighbour block bx + 3 by + 9 bz of a BlockNeighborhood, its voxels within one voxel of the
// centre block (the margin a 3^3 stencil reads): local mask words are z slices of eight rows y of
// eight bits x, so each axis picks its slice 7, all, or 0.
constexpr std::array<BlockMask, 27> kMarginMasks = [] {
  std::array<BlockMask, 27> t{};
  for (int i = 0; i < 27; ++i) {
    const int bx = i % 3, by = i / 3 % 3, bz = i / 9;
    const std::uint64_t row = bx == 0 ? 0x80U : (bx == 1 ? 0xffU : 0x01U);
    std::uint64_t word = 0;
    for (int y = 0; y < 8; ++y)
      if (by == 1 || (by == 0 && y == 7) || (by == 2 && y == 0)) word |= row << (8 * y);
    for (int z = 0; z < 8; ++z)
      if (bz == 1 || (bz == 0 && z == 7) || (bz == 2 && z == 0)) t[i].words[z] = word;
  }
  return t;
}();

// The normals of the exposed voxels with one, in a block and its one-voxel margin, by padIndex: the
// deviation test reads its patch from here. Per thread (12 KB), filled per block.
struct PatchNormals {
  std::array<Eigen::Vector3f, kPadSide * kPadSide * kPadSide> normal;
};

PatchNormals& patchNormals() {
  static thread_local PatchNormals scratch;
  return scratch;
}

class EdgeOp {
 public:
  EdgeOp(const VoxelStore& store, const SlotIndex& exposed, const SurfaceNormals& normals,
         const EdgeParams& p, std::uint8_t* flags, std::uint64_t call, const StageReuse* reuse = nullptr)
      : store_(&store),
        exposed_(&exposed),
        normals_(normals.normals.data()),
        valid_(normals.valid.data()),
        flags_(flags),
        // Gaps of exactly theta_gap (grid-aligned neighbours) are not edges, whatever the rounding.
        cos_gap_(static_cast<float>(std::cos(p.theta_gap_rad + kAngleSlackRad))),
        gap_limit_(static_cast<float>(p.theta_gap_rad + kAngleSlackRad)),
        sin_t_(static_cast<float>(std::sin(p.theta_t_rad))),
        kappa_(static_cast<float>(p.kappa)),
        reuse_(reuse),
        call_(call) {}

  void operator()(const VoxelBlock&, std::size_t slot) {
    if (exposed_->empty(slot)) return;
    const BlockMask* which = recomputedVoxels(reuse_, slot);
    const BlockNeighborhood nb = store_->neighborhood(slot);
    occ_.build(nb, [](const VoxelBlock& b) { return &b.occupied; }, 1);
    for (int i = 0; i < 27; ++i) views_[i] = exposed_->view(nb.blocks[i]);
    fillPatchNormals();
    cache_ = &gapCache();
    cache_->startCall(call_);
    std::uint32_t pos = exposed_->begin(slot);
    exposed_->mask(slot).forEachSet([&](int l) {
      if (which == nullptr || which->test(l)) flags_[pos] = valid_[pos] != 0 && isEdge(localCoords(l), pos);
      ++pos;
    });
  }

 private:
  // The normal-deviation test first: it is cheaper than the gap test (which projects and sorts the
  // neighbours) and decides most voxels of noisy maps, where far more voxels deviate than have a gap;
  // the gap test runs only where it does not.
  bool isEdge(const Index3& c, std::uint32_t pos) const {
    const Eigen::Vector3f n = normals_[pos];
    const std::uint32_t present = occ_.neighborMask(c.x(), c.y(), c.z());
    if (deviates(n, c)) return true;
    const std::uint32_t tag = GapCache::kFilled | present;
    const std::array<std::uint32_t, 3> nbits = {std::bit_cast<std::uint32_t>(n.x()),
                                                 std::bit_cast<std::uint32_t>(n.y()),
                                                 std::bit_cast<std::uint32_t>(n.z())};
    GapCache::Entry& e = cache_->slot(tag, nbits);
    if (!cache_->current(e) || e.tag != tag || e.n != nbits) {
      e.tag = tag;
      e.n = nbits;
      e.result = largestGapExceeds(n, present);
      cache_->stamp(e);
    }
    return e.result;
  }

  // The normals of the block's and its margin's exposed voxels that have one into patch_, and their
  // cells into with_normal_: one rank per such voxel, where a lookup per patch neighbour would rank
  // each voxel once for every neighbour that reads it.
  void fillPatchNormals() {
    patch_ = &patchNormals();
    with_normal_.rows.fill(0);
    for (int i = 0; i < 27; ++i) {
      const SlotIndex::BlockView& v = views_[i];
      if (v.mask == nullptr) continue;
      const int ox = (i % 3 - 1) * kBlockSide, oy = (i / 3 % 3 - 1) * kBlockSide, oz = (i / 9 - 1) * kBlockSide;
      for (int w = 0; w < kMaskWords; ++w) {
        const std::uint64_t word = v.mask->words[w];
        for (std::uint64_t bits = word & kMarginMasks[i].words[w]; bits != 0; bits &= bits - 1) {
          const int bit = std::countr_zero(bits);
          const std::uint32_t j = v.position((w << 6) | bit);
          if (valid_[j] == 0) continue;
          const int x = ox + (bit & 7), y = oy + (bit >> 3), z = oz + w;
          with_normal_.set(x, y, z);
          patch_->normal[padIndex(x, y, z)] = normals_[j];
        }
      }
    }
  }

  // `present`: the occupied neighbours, bits by kNeighborOffsets position.
  bool largestGapExceeds(const Eigen::Vector3f& n, std::uint32_t present) const {
    Eigen::Vector3f t1, t2;
    tangentBasis(n, &t1, &t2);
    struct Projected {
      float a, x, y;
    };
    const TangentProjections proj(t1, t2);
    Projected p[26];
    int c = 0;
    std::uint32_t sectors = 0;
    for (std::uint32_t b = present & proj.directed; b != 0; b &= b - 1) {
      const int k = std::countr_zero(b);
      p[c++] = Projected{proj.angle[k], proj.x[k], proj.y[k]};
      sectors |= 1U << std::min(kSectors - 1, static_cast<int>(proj.angle[k] * 8.0f));
    }
    if (c < 2) return true;
    const int empty_run = longestCircularRun(~sectors);
    if (kSectorSpans.max_span[empty_run + 2] <= gap_limit_) return false;
    if (kSectorSpans.min_span[empty_run] > gap_limit_) return true;
    for (int i = 1; i < c; ++i) {
      const Projected q = p[i];
      int j = i;
      for (; j > 0 && p[j - 1].a > q.a; --j) p[j] = p[j - 1];
      p[j] = q;
    }
    // All within less than a half plane: the gap from the last back to the first exceeds pi.
    if (p[c - 1].a - p[0].a < 2.0f) return true;
    for (int i = 0; i < c; ++i) {
      const Projected& a = p[i];
      const Projected& b = p[i + 1 == c ? 0 : i + 1];
      const float norms = std::sqrt((a.x * a.x + a.y * a.y) * (b.x * b.x + b.y * b.y));
      const float cross = a.x * b.y - a.y * b.x, dot = a.x * b.x + a.y * b.y;
      if (cross < -kSinSlack * norms) return true;  // counter-clockwise gap beyond pi
      if (dot < cos_gap_ * norms) return true;
    }
    return false;
  }

  bool deviates(const Eigen::Vector3f& n, const Index3& c) const {
    // The patch's normals gathered first, then |n_j x n| four at a time, then summed in patch order:
    // the same operations per term and the same order of additions as a plain loop.
    alignas(16) std::array<float, 28> ax, ay, az, term;
    int count = 0;
    const int home = padIndex(c.x(), c.y(), c.z());
    // The patch: neighbours within theta_t of the tangent plane (|n . o| / |o| <= sin theta_t) that
    // have a normal (exposed, hence occupied).
    const std::uint32_t patch = with_normal_.neighborMask(c.x(), c.y(), c.z()) & OffsetCosines(n).absAtMost(sin_t_);
    for (std::uint32_t b = patch; b != 0; b &= b - 1) {
      const Eigen::Vector3f& a = patch_->normal[home + kPadDelta[std::countr_zero(b)]];
      ax[count] = a.x(), ay[count] = a.y(), az[count] = a.z();
      ++count;
    }
    if (count == 0) return false;
    for (int i = count; i % 4 != 0; ++i) ax[i] = ay[i] = az[i] = 0.0f;  // the last group's spare lanes
#if defined(__SSE2__)
    const __m128 nx = _mm_set1_ps(n.x()), ny = _mm_set1_ps(n.y()), nz = _mm_set1_ps(n.z());
    for (int g = 0; g < count; g += 4) {
      const __m128 x = _mm_load_ps(&ax[g]), y = _mm_load_ps(&ay[g]), z = _mm_load_ps(&az[g]);
      const __m128 cx = _mm_sub_ps(_mm_mul_ps(y, nz), _mm_mul_ps(z, ny));
      const __m128 cy = _mm_sub_ps(_mm_mul_ps(z, nx), _mm_mul_ps(x, nz));
      const __m128 cz = _mm_sub_ps(_mm_mul_ps(x, ny), _mm_mul_ps(y, nx));
      _mm_store_ps(&term[g], _mm_sqrt_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(cx, cx), _mm_mul_ps(cy, cy)), _mm_mul_ps(cz, cz))));
    }
#else
    for (int i = 0; i < count; ++i) {
      const float cx = ay[i] * n.z() - az[i] * n.y();
      const float cy = az[i] * n.x() - ax[i] * n.z();
      const float cz = ax[i] * n.y() - ay[i] * n.x();
      term[i] = std::sqrt(cx * cx + cy * cy + cz * cz);
    }
#endif
    float sum = 0.0f;
    for (int i = 0; i < count; ++i) sum += term[i];
    return sum > static_cast<float>(count) * kappa_;
  }

  const VoxelStore* store_;
  const SlotIndex* exposed_;
  const Eigen::Vector3f* normals_;
  const std::uint8_t* valid_;
  std::uint8_t* flags_;
  float cos_gap_, gap_limit_, sin_t_, kappa_;
  std::array<SlotIndex::BlockView, 27> views_;  // the exposed voxels of the block's neighbourhood
  PaddedRows occ_;
  PaddedRows with_normal_;  // the cells of patch_ that hold a normal
  PatchNormals* patch_ = nullptr;
  GapCache* cache_ = nullptr;
  const StageReuse* reuse_;
  std::uint64_t call_;
};

VoxelSet edgesImpl(const VoxelStore& store, const SurfaceNormals& normals, const EdgeParams& params,
                   VoxelSet* previous, SlotIndex* previous_index, const StageReuse& reuse, SlotIndex* index,
                   bool threaded) {
  params.validate();
  checkNormalsMatch(store, normals, "detectEdges");
  SlotIndex own;
  const SlotIndex& exposed = exposedSlots(store, normals, &own, threaded);
  std::vector<std::uint8_t> flags(normals.voxels.size(), 0);
  const std::uint64_t call = newKernelCall();
  const EdgeOp op(store, exposed, normals, params, flags.data(), call, previous != nullptr ? &reuse : nullptr);
  if (previous == nullptr) {
    store.forEachBlock(op, threaded, 4);
    return selectVoxels(normals.voxels, normals.normals, flags, threaded);
  }
  const std::vector<std::size_t> redo = recomputedSlots(store, reuse);
  forEachListedBlock(store, redo, op, threaded, 4);
  return assembleSelection(store, exposed, normals.voxels, normals.normals, flags, reuse, redo, std::move(*previous),
                           std::move(*previous_index), index, nullptr);
}

}  // namespace

VoxelSet detectEdges(const VoxelStore& store, const SurfaceNormals& normals, const EdgeParams& params,
                     bool threaded) {
  return edgesImpl(store, normals, params, nullptr, nullptr, {}, nullptr, threaded);
}

VoxelSet detectEdgesReusing(const VoxelStore& store, const SurfaceNormals& normals, const EdgeParams& params,
                            VoxelSet&& previous_edges, SlotIndex&& previous_index, const StageReuse& reuse,
                            SlotIndex* index, bool threaded) {
  return edgesImpl(store, normals, params, &previous_edges, &previous_index, reuse, index, threaded);
}

}  // namespace surfront
