// Eigenvalues and eigenvectors of symmetric 3 x 3 matrices with integer entries: the kernels' scaled
// covariances (n^2 times the covariance of the voxel centres of a neighbourhood, which the normals
// and the boundary filter's edge axis form exactly in integers).
//
// Closed form, from the characteristic cubic. With t the trace, B = 3 A - t I is traceless with integer
// entries, and its eigenvalues mu = 3 lambda - t solve mu^3 - P mu - R = 0, where P = tr(B^2) / 2 and
// R = det(B) are exact integers. Writing mu = 2 sqrt(P / 3) y turns it into 4 y^3 - 3 y = C with
// C = 3 sqrt(3) R / (2 P^(3/2)) in [-1, 1]: the largest root is cos(acos(C) / 3). For C >= 0 that root
// lies in [cos(pi/6), 1], where the cubic is steep, and gives mu_max; for C < 0 the same equation for
// -C gives -mu_min. A polynomial in C and one Halley step find it to double precision without any
// trigonometric call; the other two roots follow from the quadratic left over, their separation from
// the cubic's exact integer discriminant. Exact double roots come out exactly equal.
//
// Why not Eigen's SelfAdjointEigenSolver::computeDirect: its float version's eigenvalue and
// eigenvector errors on the real maps' covariances are far above float rounding, and it is slower;
// this one agrees with Eigen's iterative double-precision solver to near double precision
// (tests/test_sym_eigen3.cpp checks it against that solver).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace surfront {

struct SymMatrix3 {
  std::int64_t xx = 0, yy = 0, zz = 0, xy = 0, xz = 0, yz = 0;
};

// Entries must lie within +-kSymMatrix3Limit, so that det(3 A - t I) fits in 64 bits. The kernels'
// largest (n^2 times a 5^3 covariance) reach 62,500.
inline constexpr std::int64_t kSymMatrix3Limit = std::int64_t{1} << 17;

namespace detail {

// 128-bit integers (a GCC and Clang extension) for the cubic's discriminant, of order P^3.
__extension__ typedef __int128 Int128;

// cos(acos(c) / 3) for c in [0, 1], to 5e-6: the cubic that interpolates it at the four Chebyshev
// nodes of [0, 1] is 4e-5 off; this quartic, through the five, leaves 5e-6, which one Halley step of
// 4 y^3 - 3 y = c takes to the last bit (its error cubes, times about 2).
inline double trisectedCosine(double c) {
  double y = (((-0.004035398716655251 * c + 0.01751218857521032) * c - 0.045921933130763676) * c +
              0.16641172178759583) * c + 0.866030432022691;
  const double f = (4.0 * y * y - 3.0) * y - c;
  const double df = 12.0 * y * y - 3.0;
  const double ddf = 24.0 * y;
  y -= 2.0 * f * df / (2.0 * df * df - f * ddf);
  return y;
}

}  // namespace detail

// The decomposition in the solver's own frame: B = 3 m - t I (t the trace of m), traceless with
// integer entries, the same eigenvectors as m and the eigenvalues mu = 3 lambda - t. The kernels use
// it directly: their tests and vectors need no division by 3.
struct SymEigen3 {
  SymMatrix3 b;             // B
  std::int64_t trace = 0;   // t
  Eigen::Vector3d mu;       // B's eigenvalues, ascending
  // m's eigenvalues, ascending.
  [[nodiscard]] Eigen::Vector3d lambda() const {
    return (mu.array() / 3.0 + static_cast<double>(trace) / 3.0).matrix();
  }
};

namespace detail {

// A unit vector orthogonal to the rows r0, r1, r2 of a singular symmetric matrix: their largest cross
// product, normalised. Where the rows span a line (a double eigenvalue) one orthogonal to the largest
// row; where they are all zero, the x axis.
inline Eigen::Vector3d unitKernel(const Eigen::Vector3d& r0, const Eigen::Vector3d& r1, const Eigen::Vector3d& r2) {
  const Eigen::Vector3d c01 = r0.cross(r1), c02 = r0.cross(r2), c12 = r1.cross(r2);
  const double n01 = c01.squaredNorm(), n02 = c02.squaredNorm(), n12 = c12.squaredNorm();
  const double s0 = r0.squaredNorm(), s1 = r1.squaredNorm(), s2 = r2.squaredNorm();
  const double s = std::max({s0, s1, s2});
  // Rank 2: the cross products of the rows span the kernel; the largest (the first of equals) is
  // taken, by selects rather than branches (which one wins is data-dependent and unpredictable).
  // Rounding of the eigenvalue leaves products of order 1e-16 s where the rank is 1, far below the
  // bound.
  double best = n01;
  Eigen::Vector3d v = c01;
  if (n02 > best) best = n02, v = c02;
  if (n12 > best) best = n12, v = c12;
  if (best > 1e-24 * s * s) return v * (1.0 / std::sqrt(best));
  if (s == 0.0) return Eigen::Vector3d::UnitX();
  // Rank 1: every vector orthogonal to the rows is in the kernel. The largest row crossed with the
  // axis it has the smallest component along (so never parallel to it) is one.
  const Eigen::Vector3d& row = s0 == s ? r0 : (s1 == s ? r1 : r2);
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (std::abs(row[a]) < std::abs(row[axis])) axis = a;
  const Eigen::Vector3d w = row.cross(Eigen::Vector3d::Unit(axis));
  return w / w.norm();
}

}  // namespace detail

// Whether every entry of m lies within +-kSymMatrix3Limit.
[[nodiscard]] inline bool withinSymMatrix3Limit(const SymMatrix3& m) {
  const std::int64_t e[6] = {m.xx, m.yy, m.zz, m.xy, m.xz, m.yz};
  bool in = true;
  for (const std::int64_t v : e) in &= v >= -kSymMatrix3Limit && v <= kSymMatrix3Limit;
  return in;
}

// The decomposition of m. Throws std::invalid_argument for an entry beyond kSymMatrix3Limit.
inline SymEigen3 symmetricEigen(const SymMatrix3& m) {
  if (!withinSymMatrix3Limit(m)) throw std::invalid_argument("symmetricEigen: an entry lies beyond +-2^17");
  SymEigen3 out;
  const std::int64_t t = m.xx + m.yy + m.zz;
  out.trace = t;
  const std::int64_t b00 = 3 * m.xx - t, b11 = 3 * m.yy - t, b22 = 3 * m.zz - t;
  const std::int64_t b01 = 3 * m.xy, b02 = 3 * m.xz, b12 = 3 * m.yz;
  out.b = {b00, b11, b22, b01, b02, b12};
  // b00^2 + b11^2 + b22^2 is even: b22 = -(b00 + b11).
  const std::int64_t p = (b00 * b00 + b11 * b11 + b22 * b22) / 2 + b01 * b01 + b02 * b02 + b12 * b12;
  if (p == 0) {  // B = 0: m is t/3 times the identity
    out.mu = Eigen::Vector3d::Zero();
    return out;
  }
  const std::int64_t r = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) +
                         b02 * (b01 * b12 - b11 * b02);
  const double pd = static_cast<double>(p);
  const double sqrt_p = std::sqrt(pd);
  const double c = std::clamp(3.0 * std::sqrt(3.0) * static_cast<double>(r) / (2.0 * pd * sqrt_p), -1.0, 1.0);
  // The root of the steep branch: mu_max for c >= 0, mu_min for c < 0.
  const double scale = 2.0 * sqrt_p / std::sqrt(3.0);  // 2 sqrt(P / 3)
  const double y = detail::trisectedCosine(std::abs(c));
  const double mu = c >= 0.0 ? scale * y : -scale * y;
  // The other two: they sum to -mu and their product is mu^2 - P, so they are (-mu +- sqrt(D)) / 2
  // with D their squared difference. D = 4 P - 3 mu^2 loses all precision where they nearly coincide;
  // instead D is the cubic's discriminant 4 P^3 - 27 R^2 (the product of the three squared
  // differences, exact in integers) divided by the squared derivative at mu, (mu - lo)^2 (mu - hi)^2,
  // which on the steep branch is at least (2 P)^2. So D is as accurate as mu, and exactly 0 for an
  // exact double root.
  const detail::Int128 disc = detail::Int128{4} * p * p * p - detail::Int128{27} * r * r;
  const double slope = 3.0 * mu * mu - pd;
  const double d = disc <= 0 ? 0.0 : static_cast<double>(disc) / (slope * slope);
  const double half_root = 0.5 * std::sqrt(d);
  const double lo = -0.5 * mu - half_root, hi = -0.5 * mu + half_root;
  out.mu = c >= 0.0 ? Eigen::Vector3d(lo, hi, mu) : Eigen::Vector3d(mu, lo, hi);
  return out;
}

// A unit eigenvector of eigenvalue k (ascending) of the decomposed matrix: the kernel of B - mu_k I
// (see detail::unitKernel; the sign is arbitrary but fixed).
inline Eigen::Vector3d symmetricEigenvector(const SymEigen3& e, int k) {
  const double mu = e.mu[k];
  const SymMatrix3& b = e.b;
  return detail::unitKernel(
      Eigen::Vector3d(static_cast<double>(b.xx) - mu, static_cast<double>(b.xy), static_cast<double>(b.xz)),
      Eigen::Vector3d(static_cast<double>(b.xy), static_cast<double>(b.yy) - mu, static_cast<double>(b.yz)),
      Eigen::Vector3d(static_cast<double>(b.xz), static_cast<double>(b.yz), static_cast<double>(b.zz) - mu));
}

// The eigenvalues of m, ascending. Throws std::invalid_argument for an entry beyond kSymMatrix3Limit.
inline Eigen::Vector3d symmetricEigenvalues(const SymMatrix3& m) { return symmetricEigen(m).lambda(); }

// The instruction sets of smallestEigenvectors' lanes: `baseline` is the target's own (SSE2 on
// x86-64), `avx` needs a CPU with AVX, `automatic` takes the best this CPU has. All give the same bits.
enum class EigenLanes { automatic, baseline, avx };

// Whether this CPU runs `lanes`.
[[nodiscard]] bool eigenLanesAvailable(EigenLanes lanes);

// Many matrices at once, four to a group of SIMD lanes (sym_eigen3.cpp), for kernels whose matrices
// are small: for each i < count, ok[i] = 1 and mu[i], v[i] equal symmetricEigen(m[i]).mu and
// symmetricEigenvector(of it, 0) bit for bit; or ok[i] = 0, mu[i] and v[i] unspecified, for a matrix
// the lanes do not cover, which the caller gives to the scalar functions: P = tr(B^2) / 2 of 0 or at
// least 200,000 (every covariance of a 3^3 pattern lies below: at most 155,952), an entry beyond
// kSymMatrix3Limit, or a smallest eigenvalue whose kernel needs unitKernel's rank-1 rule (a double
// root there). Throws std::invalid_argument where !eigenLanesAvailable(lanes).
void smallestEigenvectors(const SymMatrix3* m, std::size_t count, Eigen::Vector3d* mu, Eigen::Vector3d* v,
                          std::uint8_t* ok, EigenLanes lanes = EigenLanes::automatic);

}  // namespace surfront
