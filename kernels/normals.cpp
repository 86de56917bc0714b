#include "normals.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <string>

#include <tbb/parallel_invoke.h>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include "../engine/error.h"
#include "../engine/parallel.h"
#include "surface_index.h"
#include "sym_eigen3.h"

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

// The covariance is formed exactly in integers (n^2 times the covariance) and decomposed in closed
// form from its integer invariants (sym_eigen3.h), so any summation order, serial or parallel, gives
// the same eigenvector.
Eigen::Vector3f fitNormal(int n, int sx, int sy, int sz, int sxx, int syy, int szz, int sxy, int sxz,
                          int syz) {
  const SymEigen3 e = symmetricEigen({n * sxx - sx * sx, n * syy - sy * sy, n * szz - sz * sz,
                                      n * sxy - sx * sy, n * sxz - sx * sz, n * syz - sy * sz});
  // In the solver's frame (mu = 3 lambda - t): lambda_1 - lambda_0 <= kDegenerate lambda_2 reads
  // mu_1 - mu_0 <= kDegenerate (mu_2 + t).
  const Eigen::Vector3d& mu = e.mu;
  const double top = kDegenerate * (mu[2] + static_cast<double>(e.trace));
  if (mu[1] - mu[0] <= top) {
    // Any direction of the plane of the two smallest axes fits equally (a thick slab's square rim, a
    // thick crease), or any direction at all (a box corner); the solver's pick is arbitrary and may lie
    // along one face, so take the direction of that plane (or space) pointing away from the occupied
    // centroid: the diagonal of the rim or corner.
    const Eigen::Vector3f s(static_cast<float>(sx), static_cast<float>(sy), static_cast<float>(sz));
    Eigen::Vector3f away = -s;
    if (mu[2] - mu[0] > top) {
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
// lasts one computeNormals call (CallCache): kept between calls, geb079.bt's normals took 6.6 ms
// against 7.9 ms for a call that starts empty (2 threads), which is what a single call costs. Larger
// caches (2^16, 2^17 entries) were no faster for a call that starts empty.
struct FitEntry {
  std::uint32_t pattern = 0;  // 0: empty (a real pattern has the centre bit)
  Eigen::Vector3f fit = Eigen::Vector3f::Zero();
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
           std::uint64_t call)
      : store_(&store), exposed_(&exposed), normals_(normals), valid_(valid), call_(call) {}

  void operator()(const VoxelBlock&, std::size_t slot) {
    if (exposed_->empty(slot)) return;
    nb_ = store_->neighborhood(slot);
    pad_.occupied.build(nb_, [](const VoxelBlock& b) { return &b.occupied; }, R);
    known_built_ = false;  // only ties of the orientation read Free and Unknown cells
    std::uint32_t pos = exposed_->begin(slot);
    if constexpr (R == 1) {
      // The block's patterns first, each one's cache slot prefetched, so that the lookups below do
      // not wait on the cache's memory one at a time.
      FitCache& cache = fitCache();
      cache.startCall(call_);
      std::array<std::uint32_t, kBlockVoxels> patterns;  // on the stack: the op is copied per task
      std::array<std::uint16_t, kBlockVoxels> locals;
      int count = 0;
      exposed_->mask(slot).forEachSet([&](int l) {
        const Index3 p = localCoords(l);
        const std::uint32_t pattern = pad_.occupied.cube(p.x(), p.y(), p.z());
        patterns[count] = pattern;
        locals[count] = static_cast<std::uint16_t>(l);
        ++count;
#if defined(__SSE2__)
        _mm_prefetch(reinterpret_cast<const char*>(&cache.slot(pattern)), _MM_HINT_T0);
#endif
      });
      for (int i = 0; i < count; ++i) {
        const Index3 p = localCoords(locals[i]);
        computeFromPattern(patterns[i], p.x(), p.y(), p.z(), pos++);
      }
    } else {
      exposed_->mask(slot).forEachSet([&](int l) {
        const Index3 p = localCoords(l);
        computeFromRows(p.x(), p.y(), p.z(), pos++);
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
    int n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
    for (int dz = -R; dz <= R; ++dz) {
      for (int dy = -R; dy <= R; ++dy) {
        const unsigned bits = (static_cast<unsigned>(pad_.occupied.row(y + dy, z + dz)) >> shift) & kRowMask;
        if (bits == 0) continue;
        const int c = kTables.count[bits], t1 = kTables.sum[bits], t2 = kTables.sq[bits];
        n += c;
        sx += t1;
        sy += dy * c;
        sz += dz * c;
        sxx += t2;
        syy += dy * dy * c;
        szz += dz * dz * c;
        sxy += dy * t1;
        sxz += dz * t1;
        syz += dy * dz * c;
      }
    }
    // n counts the voxel itself.
    if (n - 1 < 3) {
      normals_[pos] = Eigen::Vector3f::Zero();
      valid_[pos] = 0;
      return;
    }
    const Eigen::Vector3f fit = fitNormal(n, sx, sy, sz, sxx, syy, szz, sxy, sxz, syz);
    normals_[pos] = orient(fit, Eigen::Vector3i(sx, sy, sz), x, y, z);
    valid_[pos] = 1;
  }

  // R = 1: the 3^3 occupancy pattern decides everything but the orientation ties, so it is read
  // once (nine row reads) and the counts the orientation needs come from popcounts; the full moments
  // are only formed when the fit cache misses.
  void computeFromPattern(std::uint32_t pattern, int x, int y, int z, std::uint32_t pos) {
    const int n = bitCount(pattern);  // counts the voxel itself
    if (n - 1 < 3) {
      normals_[pos] = Eigen::Vector3f::Zero();
      valid_[pos] = 0;
      return;
    }
    const auto count = [pattern](std::uint32_t mask) { return bitCount(pattern & mask); };
    const Eigen::Vector3i occ_sum(count(kCubeSide[0][1]) - count(kCubeSide[0][0]),
                                  count(kCubeSide[1][1]) - count(kCubeSide[1][0]),
                                  count(kCubeSide[2][1]) - count(kCubeSide[2][0]));
    FitCache::Entry& e = fitCache().slot(pattern);
    if (e.pattern != pattern) {
      int sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
      for (int dz = -1; dz <= 1; ++dz) {
        const PlaneMoments& m = kPlaneMoments[(pattern >> (9 * (dz + 1))) & 511U];
        sxx += m.sxx, syy += m.syy, szz += dz * dz * m.n;
        sxy += m.sxy, sxz += dz * m.sx, syz += dz * m.sy;
      }
      e.pattern = pattern;
      e.fit = fitNormal(n, occ_sum.x(), occ_sum.y(), occ_sum.z(), sxx, syy, szz, sxy, sxz, syz);
    }
    normals_[pos] = orient(e.fit, occ_sum, x, y, z);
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
  std::uint64_t call_;
};

}  // namespace

SurfaceNormals computeNormals(const VoxelStore& store, const NormalParams& params, bool threaded) {
  params.validate();
  SurfaceNormals out;
  // A copy of the exposed list (a few MB on large maps), in parallel ranges.
  const std::vector<Index3>& exposed_list = store.exposedVoxels();
  out.voxels.resize(exposed_list.size());
  forRanges(exposed_list.size(), kCopyRange, threaded, [&](std::size_t first, std::size_t last) {
    std::copy(exposed_list.begin() + static_cast<std::ptrdiff_t>(first),
              exposed_list.begin() + static_cast<std::ptrdiff_t>(last),
              out.voxels.begin() + static_cast<std::ptrdiff_t>(first));
  });
  out.normals.resize(out.voxels.size());
  out.valid.resize(out.voxels.size());
  out.index = ExposedIndex(store, out.voxels, threaded);
  const SlotIndex& exposed = out.index.slots();
  const std::uint64_t call = newKernelCall();
  auto fit = [&] {
    if (params.radius_vox == 1) {
      store.forEachBlock(NormalOp<1>(store, exposed, out.normals.data(), out.valid.data(), call), threaded, 4);
    } else {
      store.forEachBlock(NormalOp<2>(store, exposed, out.normals.data(), out.valid.data(), call), threaded, 4);
    }
  };
  fit();
  return out;
}

}  // namespace surfront
