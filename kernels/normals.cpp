#include <surfront/kernels/normals.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <string>

#include <tbb/parallel_invoke.h>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/relayout.h>
#include <surfront/kernels/internal/stage_reuse.h>
#include <surfront/kernels/internal/surface_index.h>
#include <surfront/kernels/internal/sym_eigen3.h>

namespace surfront {

void NormalParams::validate() const {
  if (radius_vox < 1 || radius_vox > kRowPad) {
    throw ParameterError("NormalParams.radius_vox must be 1 or 2 (voxels), got " +
                         std::to_string(radius_vox));
  }
}

namespace {

// Per bit pattern of a (2R+1)-wide row: the sum and the sum of squares of the set bits' offsets
// from the row's centre, so a row contributes to the PCA sums with two table reads.
template <int R>
struct RowTables {
  static constexpr int kWidth = 2 * R + 1;
  std::array<int, 1 << kWidth> count{}, sum{}, sq{};
  constexpr RowTables() {
    for (int b = 0; b < (1 << kWidth); ++b)
      for (int i = 0; i < kWidth; ++i)
        if (b & (1 << i)) {
          ++count[b];
          sum[b] += i - R;
          sq[b] += (i - R) * (i - R);
        }
  }
};

// |n . s| below this (voxel units) is a tie: it only arises from symmetric neighbourhoods, where
// float noise of order 1e-6 decides the sign.
constexpr float kTie = 1e-3f;
// Voxels per range of the exposed list's copy.
constexpr std::size_t kCopyRange = 1 << 15;
// Two smallest eigenvalues closer than this fraction of the largest are one plane of fit.
constexpr double kDegenerate = 1e-2;
// Cache misses fitted per call of the eigen solver's lanes (a multiple of their four).
constexpr int kFitGroup = 64;

// The PCA sums of a neighbourhood, in voxel offsets from its centre; n counts the centre.
struct Moments {
  int n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
};

// n^2 times the covariance, exactly in integers, so any summation order, serial or parallel, gives the
// same eigenvector: sym_eigen3.h decomposes it in closed form from its integer invariants.
SymMatrix3 covariance(const Moments& m) {
  return {m.n * m.sxx - m.sx * m.sx, m.n * m.syy - m.sy * m.sy, m.n * m.szz - m.sz * m.sz,
          m.n * m.sxy - m.sx * m.sy, m.n * m.sxz - m.sx * m.sz, m.n * m.syz - m.sy * m.sz};
}

// kDegenerate times the largest eigenvalue, in the solver's frame (mu = 3 lambda - t): the two
// smallest are one plane of fit when lambda_1 - lambda_0 <= kDegenerate lambda_2, that is when
// mu_1 - mu_0 <= kDegenerate (mu_2 + t).
double degenerateBound(const Eigen::Vector3d& mu, std::int64_t trace) {
  return kDegenerate * (mu[2] + static_cast<double>(trace));
}
bool degenerate(const Eigen::Vector3d& mu, std::int64_t trace) { return mu[1] - mu[0] <= degenerateBound(mu, trace); }

// The fitted (unoriented) normal: the smallest eigenvector, or for a degenerate fit the direction
// away from the occupied centroid. The normals of 3^3 patterns are fitted four at a time instead
// (fitMisses), with the same result bit for bit.
Eigen::Vector3f fitNormal(const Moments& m) {
  const SymMatrix3 c = covariance(m);
  const SymEigen3 e = symmetricEigen(c);
  if (degenerate(e.mu, e.trace)) {
    // Any direction of the plane of the two smallest axes fits equally (a thick slab's square rim, a
    // thick crease), or any direction at all (a box corner); the solver's pick is arbitrary and may lie
    // along one face, so take the direction of that plane (or space) pointing away from the occupied
    // centroid: the diagonal of the rim or corner.
    const double top = degenerateBound(e.mu, e.trace);
    const Eigen::Vector3f s(static_cast<float>(m.sx), static_cast<float>(m.sy), static_cast<float>(m.sz));
    Eigen::Vector3f away = -s;
    if (e.mu[2] - e.mu[0] > top) {
      const Eigen::Vector3f major = symmetricEigenvector(e, 2).cast<float>();
      away += major * major.dot(s);
    }
    if (away.norm() > kTie) return away.normalized();
  }
  return symmetricEigenvector(e, 0).cast<float>();
}

float orientationDot(const Eigen::Vector3f& v, const Eigen::Vector3i& s) {
  return v.x() * static_cast<float>(s.x()) + v.y() * static_cast<float>(s.y()) +
         v.z() * static_cast<float>(s.z());
}

Eigen::Vector3f orientationFallback(const Eigen::Vector3f& v) {
  for (int a = 2; a >= 0; --a) {
    if (v[a] > kTie) return v;
    if (v[a] < -kTie) return -v;
  }
  return v;
}

// The cells of a 3^3 cube (bit (dx+1) + 3 (dy+1) + 9 (dz+1)) on each side of its centre, by axis:
// [axis][0] where the offset along it is -1, [axis][1] where it is +1.
constexpr std::array<std::array<std::uint32_t, 2>, 3> kCubeSide = [] {
  std::array<std::array<std::uint32_t, 2>, 3> t{};
  for (int b = 0; b < 27; ++b) {
    const int d[3] = {b % 3 - 1, (b / 3) % 3 - 1, b / 9 - 1};
    for (int a = 0; a < 3; ++a)
      if (d[a] != 0) t[a][d[a] > 0 ? 1 : 0] |= 1U << b;
  }
  return t;
}();

// Per 3 x 3 plane of a cube (bits (dx+1) + 3 (dy+1)): its count and its sums of dx, dy, dx^2, dy^2
// and dx dy; the plane's dz gives the rest.
struct PlaneMoments {
  int n = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
};
constexpr std::array<PlaneMoments, 512> kPlaneMoments = [] {
  std::array<PlaneMoments, 512> t{};
  for (int bits = 0; bits < 512; ++bits)
    for (int b = 0; b < 9; ++b) {
      if (((bits >> b) & 1) == 0) continue;
      const int dx = b % 3 - 1, dy = b / 3 - 1;
      PlaneMoments& m = t[bits];
      ++m.n, m.sx += dx, m.sy += dy, m.sxx += dx * dx, m.syy += dy * dy, m.sxy += dx * dy;
    }
  return t;
}();

// Fitted (unoriented) normals by 3^3 occupancy pattern. The fit is a pure function of the pattern and
// surfaces repeat patterns, so many voxels skip the eigen solve. Direct-mapped; an entry is only used
// when its full pattern matches. Per thread, so tasks share it without locks or per-task copies; it
// lasts one computeNormals call (CallCache), so a call's time does not depend on the calls before
// it. A larger table does not make a call that starts empty any faster.
struct FitEntry {
  std::uint32_t pattern = 0;
  Eigen::Vector3f fit = Eigen::Vector3f::Zero();
  std::uint32_t generation = 0;  // CallCache's: 0 empty
};
struct FitCache : CallCache<FitEntry, 15> {
  using Entry = FitEntry;
  Entry& slot(std::uint32_t pattern) { return entries[(pattern * 0x9E3779B1U) >> (32 - kBits)]; }
};

FitCache& fitCache() {
  static thread_local FitCache cache;
  return cache;
}

template <int R>
class NormalOp {
 public:
  NormalOp(const VoxelStore& store, const SlotIndex& exposed, Eigen::Vector3f* normals, std::uint8_t* valid,
           std::uint64_t call, const StageReuse* reuse = nullptr)
      : store_(&store), exposed_(&exposed), normals_(normals), valid_(valid), reuse_(reuse), call_(call) {}

  void operator()(const VoxelBlock&, std::size_t slot) {
    if (exposed_->empty(slot)) return;
    const BlockMask* which = recomputedVoxels(reuse_, slot);
    nb_ = store_->neighborhood(slot);
    pad_.occupied.build(nb_, [](const VoxelBlock& b) { return &b.occupied; }, R);
    known_built_ = false;  // only ties of the orientation read Free and Unknown cells
    std::uint32_t pos = exposed_->begin(slot);
    if constexpr (R == 1) {
      // The block's patterns first, each one's cache slot prefetched, so that the lookups below do
      // not wait on the cache's memory one at a time.
      FitCache& cache = fitCache();
      cache.startCall(call_);
      // On the stack: the op is copied per task.
      std::array<std::uint32_t, kBlockVoxels> patterns;
      std::array<std::uint16_t, kBlockVoxels> locals, ranks;
      int count = 0;
      std::uint16_t rank = 0;
      exposed_->mask(slot).forEachSet([&](int l) {
        const std::uint16_t r = rank++;
        if (which != nullptr && !which->test(l)) return;
        ranks[count] = r;
        const Index3 p = localCoords(l);
        const std::uint32_t pattern = pad_.occupied.cube(p.x(), p.y(), p.z());
        patterns[count] = pattern;
        locals[count] = static_cast<std::uint16_t>(l);
        ++count;
#if defined(__SSE2__)
        _mm_prefetch(reinterpret_cast<const char*>(&cache.slot(pattern)), _MM_HINT_T0);
#endif
      });
      // The lookups; the patterns they miss are fitted together, in the eigen solver's SIMD lanes.
      std::array<Eigen::Vector3f, kBlockVoxels> fits;
      std::array<std::uint16_t, kBlockVoxels> missed;
      int misses = 0;
      for (int i = 0; i < count; ++i) {
        const std::uint32_t pattern = patterns[i];
        if (bitCount(pattern) - 1 < 3) continue;  // too few neighbours: no fit (n counts the voxel)
        const FitEntry& e = cache.slot(pattern);
        if (cache.current(e) && e.pattern == pattern) {
          fits[i] = e.fit;
        } else {
          missed[misses++] = static_cast<std::uint16_t>(i);
        }
      }
      for (int first = 0; first < misses; first += kFitGroup) {
        fitMisses(cache, patterns.data(), missed.data() + first, std::min(kFitGroup, misses - first), fits.data());
      }
      for (int i = 0; i < count; ++i) {
        const Index3 p = localCoords(locals[i]);
        orientPattern(patterns[i], fits[i], p.x(), p.y(), p.z(), pos + ranks[i]);
      }
    } else {
      exposed_->mask(slot).forEachSet([&](int l) {
        if (which == nullptr || which->test(l)) {
          const Index3 p = localCoords(l);
          computeFromRows(p.x(), p.y(), p.z(), pos);
        }
        ++pos;
      });
    }
  }

 private:
  static constexpr RowTables<R> kTables{};
  static constexpr unsigned kRowMask = (1U << (2 * R + 1)) - 1;

  // Sums of the offsets of the cube cells selected by bits_of(occupied row, known row).
  template <class BitsOf>
  Eigen::Vector3i offsetSum(int x, int y, int z, BitsOf&& bits_of) {
    if (!known_built_) {
      pad_.known.build(nb_, [](const VoxelBlock& b) { return &b.known; }, R);
      known_built_ = true;
    }
    const unsigned shift = static_cast<unsigned>(x + kRowPad - R);
    Eigen::Vector3i s = Eigen::Vector3i::Zero();
    for (int dz = -R; dz <= R; ++dz)
      for (int dy = -R; dy <= R; ++dy) {
        const unsigned bits = bits_of(static_cast<unsigned>(pad_.occupied.row(y + dy, z + dz)),
                                      static_cast<unsigned>(pad_.known.row(y + dy, z + dz))) >>
                                  shift & kRowMask;
        const int c = kTables.count[bits];
        s += Eigen::Vector3i(kTables.sum[bits], dy * c, dz * c);
      }
    return s;
  }


  // R = 2: the 5^3 moments row by row, and a fit per voxel (5^3 patterns do not repeat enough for a
  // cache).
  void computeFromRows(int x, int y, int z, std::uint32_t pos) {
    const unsigned shift = static_cast<unsigned>(x + kRowPad - R);
    Moments m;
    for (int dz = -R; dz <= R; ++dz) {
      for (int dy = -R; dy <= R; ++dy) {
        const unsigned bits = (static_cast<unsigned>(pad_.occupied.row(y + dy, z + dz)) >> shift) & kRowMask;
        if (bits == 0) continue;
        const int c = kTables.count[bits], t1 = kTables.sum[bits], t2 = kTables.sq[bits];
        m.n += c;
        m.sx += t1;
        m.sy += dy * c;
        m.sz += dz * c;
        m.sxx += t2;
        m.syy += dy * dy * c;
        m.szz += dz * dz * c;
        m.sxy += dy * t1;
        m.sxz += dz * t1;
        m.syz += dy * dz * c;
      }
    }
    // n counts the voxel itself.
    if (m.n - 1 < 3) {
      normals_[pos] = Eigen::Vector3f::Zero();
      valid_[pos] = 0;
      return;
    }
    normals_[pos] = orient(fitNormal(m), Eigen::Vector3i(m.sx, m.sy, m.sz), x, y, z);
    valid_[pos] = 1;
  }

  // R = 1: the moments of a 3^3 occupancy pattern, from popcounts and per-plane tables.
  static Moments patternMoments(std::uint32_t pattern) {
    Moments m;
    m.n = bitCount(pattern);
    const Eigen::Vector3i s = occupiedSum(pattern);
    m.sx = s.x(), m.sy = s.y(), m.sz = s.z();
    for (int dz = -1; dz <= 1; ++dz) {
      const PlaneMoments& q = kPlaneMoments[(pattern >> (9 * (dz + 1))) & 511U];
      m.sxx += q.sxx, m.syy += q.syy, m.szz += dz * dz * q.n;
      m.sxy += q.sxy, m.sxz += dz * q.sx, m.syz += dz * q.sy;
    }
    return m;
  }

  // The sum of the occupied offsets of a 3^3 pattern.
  static Eigen::Vector3i occupiedSum(std::uint32_t pattern) {
    const auto count = [pattern](std::uint32_t mask) { return bitCount(pattern & mask); };
    return {count(kCubeSide[0][1]) - count(kCubeSide[0][0]), count(kCubeSide[1][1]) - count(kCubeSide[1][0]),
            count(kCubeSide[2][1]) - count(kCubeSide[2][0])};
  }

  // Fits the patterns of the `n` (at most kFitGroup) voxels `which` into `fits` and the cache: the
  // eigen solver's lanes where they cover the covariance and the fit is not degenerate, else
  // fitNormal, which gives the same bits where both apply.
  static void fitMisses(FitCache& cache, const std::uint32_t* patterns, const std::uint16_t* which, int n,
                        Eigen::Vector3f* fits) {
    std::array<Moments, kFitGroup> moments;
    std::array<SymMatrix3, kFitGroup> covs;
    for (int j = 0; j < n; ++j) {
      moments[j] = patternMoments(patterns[which[j]]);
      covs[j] = covariance(moments[j]);
    }
    std::array<Eigen::Vector3d, kFitGroup> mu, v;
    std::array<std::uint8_t, kFitGroup> ok;
    smallestEigenvectors(covs.data(), static_cast<std::size_t>(n), mu.data(), v.data(), ok.data());
    for (int j = 0; j < n; ++j) {
      const SymMatrix3& c = covs[j];
      const bool lanes = ok[j] != 0 && !degenerate(mu[j], c.xx + c.yy + c.zz);
      const Eigen::Vector3f fit = lanes ? v[j].cast<float>() : fitNormal(moments[j]);
      fits[which[j]] = fit;
      FitEntry& e = cache.slot(patterns[which[j]]);
      e.pattern = patterns[which[j]];
      e.fit = fit;
      cache.stamp(e);
    }
  }

  // R = 1: the 3^3 occupancy pattern decides everything but the orientation ties, so it is read once
  // (nine row reads) and the counts the orientation needs come from popcounts.
  void orientPattern(std::uint32_t pattern, const Eigen::Vector3f& fit, int x, int y, int z, std::uint32_t pos) {
    if (bitCount(pattern) - 1 < 3) {  // n counts the voxel itself
      normals_[pos] = Eigen::Vector3f::Zero();
      valid_[pos] = 0;
      return;
    }
    normals_[pos] = orient(fit, occupiedSum(pattern), x, y, z);
    valid_[pos] = 1;
  }

  Eigen::Vector3f orient(Eigen::Vector3f v, const Eigen::Vector3i& occ_sum, int x, int y, int z) {
    float d = orientationDot(v, occ_sum);
    if (d > kTie) return -v;
    if (d < -kTie) return v;
    d = orientationDot(v, offsetSum(x, y, z, [](unsigned occ, unsigned known) { return known & ~occ; }));
    if (std::abs(d) <= kTie) {
      d = orientationDot(v, offsetSum(x, y, z, [](unsigned, unsigned known) { return ~known; }));
    }
    if (d < -kTie) return -v;
    if (d > kTie) return v;
    return orientationFallback(v);
  }

  const VoxelStore* store_;
  const SlotIndex* exposed_;
  Eigen::Vector3f* normals_;
  std::uint8_t* valid_;
  BlockNeighborhood nb_;
  PaddedBlock pad_;
  bool known_built_ = false;
  const StageReuse* reuse_;
  std::uint64_t call_;
};

SurfaceNormals normalsImpl(const VoxelStore& store, const NormalParams& params, SurfaceNormals* previous,
                           const StageReuse& reuse, bool threaded) {
  params.validate();
  SurfaceNormals out;
  const std::vector<Index3>& exposed_list = store.exposedVoxels();
  const std::uint64_t call = newKernelCall();
  std::vector<std::size_t> redo;
  if (previous == nullptr) {
    out.index = ExposedIndex(store);
    // A copy of the exposed list (a few MB on large maps), in parallel ranges.
    out.voxels.resize(exposed_list.size());
    forRanges(exposed_list.size(), kCopyRange, threaded, [&](std::size_t first, std::size_t last) {
      std::copy(exposed_list.begin() + static_cast<std::ptrdiff_t>(first),
                exposed_list.begin() + static_cast<std::ptrdiff_t>(last),
                out.voxels.begin() + static_cast<std::ptrdiff_t>(first));
    });
    out.normals.resize(out.voxels.size());
    out.valid.resize(out.voxels.size());
  } else {
    // The previous arrays and index, brought to the new layout in place: a slot kept from the previous
    // run has the same exposed voxels and normals, so its run moves (and its mask stays); a recomputed
    // slot gets its voxels (and its mask) from the store, and, where it is recomputed in part, the
    // normals of the voxels it keeps (exposed before and now) from the previous run, saved before the
    // runs move.
    redo = recomputedSlots(store, reuse);
    const SlotIndex& was = previous->index.slots();
    struct Kept {
      std::size_t slot;
      BlockMask mask;  // the slot's exposed voxels before
      std::vector<Eigen::Vector3f> normals;  // the slot's run before
      std::vector<std::uint8_t> valid;
    };
    std::vector<Kept> partial;
    for (const std::size_t s : redo) {
      if (reuse.which(s) == nullptr) continue;
      const std::uint32_t from = was.begin(s), n = was.count(s);
      partial.push_back({s, was.mask(s),
                         std::vector<Eigen::Vector3f>(previous->normals.begin() + from, previous->normals.begin() + from + n),
                         std::vector<std::uint8_t>(previous->valid.begin() + from, previous->valid.begin() + from + n)});
    }
    KeptRuns kept(was, redo);
    out.index = ExposedIndex::edited(store, std::move(previous->index), redo);
    const SlotIndex& exposed = out.index.slots();
    kept.place(exposed);
    out.voxels = std::move(previous->voxels);
    out.normals = std::move(previous->normals);
    out.valid = std::move(previous->valid);
    moveKeptRanges(kept.moves, exposed_list.size(), out.voxels, out.normals, out.valid);
    for (const std::size_t s : redo)
      std::copy_n(exposed_list.begin() + exposed.begin(s), exposed.count(s), out.voxels.begin() + exposed.begin(s));
    for (const Kept& k : partial) {
      // The kept voxels (exposed now, not recomputed: exposed before too), word by word, each at its
      // rank among the voxels now (to) and before (at).
      const BlockMask& which = *reuse.which(k.slot);
      const BlockMask& is = exposed.mask(k.slot);
      std::uint32_t to = exposed.begin(k.slot), at = 0;  // the ranks of the word's first voxel
      for (int w = 0; w < kMaskWords; ++w) {
        for (std::uint64_t bits = is.words[w] & ~which.words[w]; bits != 0; bits &= bits - 1) {
          const std::uint64_t below = (bits & (~bits + 1)) - 1;
          const auto i = to + static_cast<std::uint32_t>(std::popcount(is.words[w] & below));
          const auto j = at + static_cast<std::uint32_t>(std::popcount(k.mask.words[w] & below));
          out.normals[i] = k.normals[j];
          out.valid[i] = k.valid[j];
        }
        to += static_cast<std::uint32_t>(std::popcount(is.words[w]));
        at += static_cast<std::uint32_t>(std::popcount(k.mask.words[w]));
      }
    }
  }
  const SlotIndex& exposed = out.index.slots();
  auto run = [&](auto op) {
    if (previous == nullptr) {
      store.forEachBlock(op, threaded, 4);
    } else {
      forEachListedBlock(store, redo, op, threaded, 4);
    }
  };
  if (params.radius_vox == 1) {
    run(NormalOp<1>(store, exposed, out.normals.data(), out.valid.data(), call, previous ? &reuse : nullptr));
  } else {
    run(NormalOp<2>(store, exposed, out.normals.data(), out.valid.data(), call, previous ? &reuse : nullptr));
  }
  return out;
}

}  // namespace

SurfaceNormals computeNormals(const VoxelStore& store, const NormalParams& params, bool threaded) {
  return normalsImpl(store, params, nullptr, {}, threaded);
}

SurfaceNormals computeNormalsReusing(const VoxelStore& store, const NormalParams& params, SurfaceNormals&& previous,
                                     const StageReuse& reuse, bool threaded) {
  return normalsImpl(store, params, &previous, reuse, threaded);
}

}  // namespace surfront
