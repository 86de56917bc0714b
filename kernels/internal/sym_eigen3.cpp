// smallestEigenvectors: the closed form of sym_eigen3.h, kLanes matrices at a time in SIMD lanes.
//
// Exactness. The scalar path forms B, P, R and the discriminant 4 P^3 - 27 R^2 in integers and rounds
// the discriminant to double once. The lanes form them in doubles, and for 0 < P < kLaneLimitP every
// step is exact:
// - entries within +-2^17 are exact doubles, and so are the trace (< 2^19), B's entries (< 2^21),
//   their squares and P (a sum of squares, halved where it is even, as in integers);
// - P < 200,000 bounds B's entries by sqrt(2 P) < 633, so R's products stay below 2^30;
// - P^3 < 8e15 < 2^53; the discriminant is never negative, so 27 R^2 <= 4 P^3 and R^2 < 2^53;
// - P^3 - 8 R^2 lies in [-5 P^3 / 27, P^3], so it is an exact double, and so are its quadruple and
//   5 R^2; their sum is the exact discriminant, rounded once, as the scalar conversion rounds it.
// From there the lanes run the scalar path's floating-point steps in the same order (no FMA, no
// reassociation), so their results are the scalar ones bit for bit; tests/test_sym_eigen3.cpp checks it
// on every instruction set this CPU has.
#include <surfront/kernels/internal/sym_eigen3.h>

#include <cmath>

#include <surfront/core/target_isa.h>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define SURFRONT_EIGEN_LANES_X86 1
#endif

namespace surfront {
namespace {
namespace eigen_lanes {  // named: a unity build shares one anonymous namespace among several sources

constexpr int kLanes = 4;
// The lanes' bound on P (exclusive): see the top of this file.
constexpr double kLaneLimitP = 200000.0;

typedef double Lanes4 __attribute__((vector_size(32)));

// Plain vector code: on x86-64 without AVX, the compiler runs each operation as two SSE2 halves.
namespace baseline {
using D = Lanes4;
// In place: a 32-byte vector passed or returned by value would change the ABI where AVX is off.
inline void sqrtInPlace(D& x) {
#if defined(SURFRONT_EIGEN_LANES_X86)
  typedef double Half __attribute__((vector_size(16)));
  Half a = {x[0], x[1]}, b = {x[2], x[3]};
  a = reinterpret_cast<Half>(_mm_sqrt_pd(reinterpret_cast<__m128d>(a)));
  b = reinterpret_cast<Half>(_mm_sqrt_pd(reinterpret_cast<__m128d>(b)));
  x = D{a[0], a[1], b[0], b[1]};
#else
  for (int k = 0; k < kLanes; ++k) x[k] = std::sqrt(x[k]);
#endif
}
#include <surfront/kernels/internal/sym_eigen3_lanes.inc>
}  // namespace baseline

#if defined(SURFRONT_EIGEN_LANES_X86)
SURFRONT_TARGET_BEGIN("avx")
namespace avx {
using D = Lanes4;
inline void sqrtInPlace(D& x) { x = reinterpret_cast<D>(_mm256_sqrt_pd(reinterpret_cast<__m256d>(x))); }
#include <surfront/kernels/internal/sym_eigen3_lanes.inc>
}  // namespace avx
SURFRONT_TARGET_END
#endif

bool cpuHasAvx() {
#if defined(SURFRONT_EIGEN_LANES_X86)
  static const bool has = __builtin_cpu_supports("avx");
  return has;
#else
  return false;
#endif
}

}  // namespace eigen_lanes
}  // namespace

using namespace eigen_lanes;

bool eigenLanesAvailable(EigenLanes lanes) {
  switch (lanes) {
    case EigenLanes::automatic:
    case EigenLanes::baseline:
      return true;
    case EigenLanes::avx:
      return cpuHasAvx();
  }
  return false;
}

void smallestEigenvectors(const SymMatrix3* m, std::size_t count, Eigen::Vector3d* mu, Eigen::Vector3d* v,
                          std::uint8_t* ok, EigenLanes lanes) {
  if (!eigenLanesAvailable(lanes)) {
    throw std::invalid_argument("smallestEigenvectors: this CPU lacks the requested instruction set");
  }
#if defined(SURFRONT_EIGEN_LANES_X86)
  const bool use_avx = lanes == EigenLanes::avx || (lanes == EigenLanes::automatic && cpuHasAvx());
#endif
  for (std::size_t first = 0; first < count; first += kLanes) {
    const int n = static_cast<int>(std::min<std::size_t>(kLanes, count - first));
    alignas(32) double in[6][kLanes] = {};  // lanes past the end: the zero matrix, never taken
    bool in_limit[kLanes] = {};
    for (int k = 0; k < n; ++k) {
      const SymMatrix3& a = m[first + static_cast<std::size_t>(k)];
      in_limit[k] = withinSymMatrix3Limit(a);
      if (!in_limit[k]) continue;  // stays zero: P = 0, not taken
      in[0][k] = static_cast<double>(a.xx), in[1][k] = static_cast<double>(a.yy);
      in[2][k] = static_cast<double>(a.zz), in[3][k] = static_cast<double>(a.xy);
      in[4][k] = static_cast<double>(a.xz), in[5][k] = static_cast<double>(a.yz);
    }
    alignas(32) double mu_lanes[3][kLanes], v_lanes[3][kLanes];
#if defined(SURFRONT_EIGEN_LANES_X86)
    const unsigned done = use_avx ? avx::solveLanes(&in[0][0], &mu_lanes[0][0], &v_lanes[0][0])
                                  : baseline::solveLanes(&in[0][0], &mu_lanes[0][0], &v_lanes[0][0]);
#else
    const unsigned done = baseline::solveLanes(&in[0][0], &mu_lanes[0][0], &v_lanes[0][0]);
#endif
    for (int k = 0; k < n; ++k) {
      const std::size_t i = first + static_cast<std::size_t>(k);
      ok[i] = in_limit[k] && ((done >> k) & 1U) != 0 ? 1 : 0;
      mu[i] = Eigen::Vector3d(mu_lanes[0][k], mu_lanes[1][k], mu_lanes[2][k]);
      v[i] = Eigen::Vector3d(v_lanes[0][k], v_lanes[1][k], v_lanes[2][k]);
    }
  }
}

}  // namespace surfront
