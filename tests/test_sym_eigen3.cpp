// The closed-form eigen-decomposition of integer symmetric 3 x 3 matrices (kernels/sym_eigen3.h):
// known answers, exact double and triple roots, and agreement with Eigen's iterative double-precision
// solver on the kernels' own matrices (covariances of random 3^3 and 5^3 occupancy patterns) and on
// general integer matrices up to the entry limit.
#include "surfront/kernels/sym_eigen3.h"

#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

namespace surfront {
namespace {

Eigen::Matrix3d dense(const SymMatrix3& m) {
  Eigen::Matrix3d a;
  a << static_cast<double>(m.xx), static_cast<double>(m.xy), static_cast<double>(m.xz),
      static_cast<double>(m.xy), static_cast<double>(m.yy), static_cast<double>(m.yz),
      static_cast<double>(m.xz), static_cast<double>(m.yz), static_cast<double>(m.zz);
  return a;
}

SymMatrix3 fromDense(const Eigen::Matrix3d& a) {
  const auto i = [&](int r, int c) { return static_cast<std::int64_t>(std::llround(a(r, c))); };
  return {i(0, 0), i(1, 1), i(2, 2), i(0, 1), i(0, 2), i(1, 2)};
}

// n^2 times the covariance of the cells of a (2r+1)^3 cube set in `bits` (bit (dx+r) + w (dy+r) +
// w^2 (dz+r), w = 2r + 1), as the kernels form it.
SymMatrix3 patternCovariance(std::uint64_t bits_lo, std::uint64_t bits_hi, int r) {
  const int w = 2 * r + 1;
  std::int64_t n = 0, s[3] = {0, 0, 0}, q[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  for (int b = 0; b < w * w * w; ++b) {
    const bool set = b < 64 ? ((bits_lo >> b) & 1U) != 0 : ((bits_hi >> (b - 64)) & 1U) != 0;
    if (!set) continue;
    const int d[3] = {b % w - r, (b / w) % w - r, b / (w * w) - r};
    ++n;
    for (int i = 0; i < 3; ++i) {
      s[i] += d[i];
      for (int j = 0; j < 3; ++j) q[i][j] += d[i] * d[j];
    }
  }
  const auto c = [&](int i, int j) { return n * q[i][j] - s[i] * s[j]; };
  return {c(0, 0), c(1, 1), c(2, 2), c(0, 1), c(0, 2), c(1, 2)};
}

struct Agreement {
  double value_error = 0.0;     // largest |lambda - reference| / max(1, |lambda_max|)
  double residual = 0.0;        // largest |A v - lambda v| / max(1, |lambda_max|), all three vectors
  double unit_error = 0.0;      // largest | |v| - 1 |
  double direction_error = 0.0;  // largest 1 - |v . reference|, for eigenvalues apart from the others
};

void accumulate(const SymMatrix3& m, Agreement* a) {
  const Eigen::Matrix3d d = dense(m);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> ref(d);
  const Eigen::Vector3d want = ref.eigenvalues();
  const Eigen::Vector3d got = symmetricEigenvalues(m);
  const double scale = std::max(1.0, want.cwiseAbs().maxCoeff());
  ASSERT_LE(got[0], got[1]);
  ASSERT_LE(got[1], got[2]);
  a->value_error = std::max(a->value_error, (got - want).cwiseAbs().maxCoeff() / scale);
  // The solver's frame: B = 3 m - t I, mu = 3 lambda - t, the same eigenvalues once mapped back.
  const SymEigen3 e = symmetricEigen(m);
  ASSERT_EQ(e.lambda(), got);
  ASSERT_EQ(e.trace, m.xx + m.yy + m.zz);
  ASSERT_EQ(e.b.xx, 3 * m.xx - e.trace);
  ASSERT_EQ(e.b.xy, 3 * m.xy);
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d v = symmetricEigenvector(e, k);
    a->residual = std::max(a->residual, (d * v - got[k] * v).norm() / scale);
    a->unit_error = std::max(a->unit_error, std::abs(v.norm() - 1.0));
    const double gap = std::min(k > 0 ? want[k] - want[k - 1] : 1e300, k < 2 ? want[k + 1] - want[k] : 1e300);
    if (gap > 1e-6 * scale) {
      a->direction_error = std::max(a->direction_error, 1.0 - std::abs(v.dot(ref.eigenvectors().col(k))));
    }
  }
}

void expectAgreement(const Agreement& a) {
  EXPECT_LE(a.value_error, 1e-13);
  EXPECT_LE(a.residual, 1e-12);
  EXPECT_LE(a.unit_error, 1e-14);
  EXPECT_LE(a.direction_error, 1e-12);
}

TEST(SymEigen3, DiagonalMatrices) {
  const SymMatrix3 m{3, -1, 2, 0, 0, 0};
  const SymEigen3 e = symmetricEigen(m);
  const Eigen::Vector3d l = e.lambda();
  EXPECT_NEAR(l[0], -1.0, 1e-14);
  EXPECT_NEAR(l[1], 2.0, 1e-14);
  EXPECT_NEAR(l[2], 3.0, 1e-14);
  EXPECT_NEAR(std::abs(symmetricEigenvector(e, 0).y()), 1.0, 1e-15);
  EXPECT_NEAR(std::abs(symmetricEigenvector(e, 1).z()), 1.0, 1e-15);
  EXPECT_NEAR(std::abs(symmetricEigenvector(e, 2).x()), 1.0, 1e-15);
}

TEST(SymEigen3, RotatedKnownSystem) {
  // Q = [[3, 4, 0], [-4, 3, 0], [0, 0, 5]] / 5 is a rotation; 25 Q D Q^T has integer entries and the
  // eigenvalues 25 D with the columns of Q as eigenvectors.
  Eigen::Matrix3d q;
  q << 3, 4, 0, -4, 3, 0, 0, 0, 5;
  const Eigen::Vector3d d(1, 7, 4);
  const SymEigen3 e = symmetricEigen(fromDense(q * d.asDiagonal() * q.transpose()));
  const Eigen::Vector3d l = e.lambda();
  EXPECT_NEAR(l[0], 25.0, 1e-12);
  EXPECT_NEAR(l[1], 100.0, 1e-12);
  EXPECT_NEAR(l[2], 175.0, 1e-12);
  const int column_of[3] = {0, 2, 1};  // eigenvalue k belongs to column column_of[k] of Q
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d v = symmetricEigenvector(e, k);
    EXPECT_NEAR(std::abs(v.dot(q.col(column_of[k]) / 5.0)), 1.0, 1e-14) << k;
  }
}

TEST(SymEigen3, ExactDoubleAndTripleRootsComeOutEqual) {
  // A full 3 x 3 plane of voxels: covariance diag(54, 54, 0), a double largest eigenvalue.
  const SymEigen3 plane = symmetricEigen(patternCovariance(0x1ffULL << 9, 0, 1));
  Eigen::Vector3d l = plane.lambda();
  EXPECT_EQ(l[1], l[2]);
  EXPECT_NEAR(l[0], 0.0, 1e-12);
  EXPECT_NEAR(std::abs(symmetricEigenvector(plane, 0).z()), 1.0, 1e-14);
  for (const int k : {1, 2}) {
    const Eigen::Vector3d v = symmetricEigenvector(plane, k);
    EXPECT_NEAR(v.z(), 0.0, 1e-14);  // in the plane's eigenspace
    EXPECT_NEAR(v.norm(), 1.0, 1e-15);
  }
  // Three voxels along the diagonal (1, 1, 1): a double smallest eigenvalue (0), the line's direction
  // for the largest.
  const SymEigen3 line = symmetricEigen(patternCovariance((1ULL << 0) | (1ULL << 13) | (1ULL << 26), 0, 1));
  l = line.lambda();
  EXPECT_EQ(l[0], l[1]);
  EXPECT_NEAR(l[0], 0.0, 1e-12);
  const Eigen::Vector3d axis = symmetricEigenvector(line, 2);
  EXPECT_NEAR(std::abs(axis.dot(Eigen::Vector3d::Ones().normalized())), 1.0, 1e-14);
  const Eigen::Vector3d across = symmetricEigenvector(line, 0);
  EXPECT_NEAR(across.dot(axis), 0.0, 1e-14);
  EXPECT_NEAR(across.norm(), 1.0, 1e-15);
  // The full cube and multiples of the identity: one triple root; the vector is the x axis.
  for (const SymMatrix3& m : {patternCovariance(~0ULL, 0, 1), SymMatrix3{7, 7, 7, 0, 0, 0}, SymMatrix3{}}) {
    const SymEigen3 e = symmetricEigen(m);
    l = e.lambda();
    EXPECT_EQ(l[0], l[1]);
    EXPECT_EQ(l[1], l[2]);
    EXPECT_EQ(symmetricEigenvector(e, 0), Eigen::Vector3d::UnitX());
  }
}

TEST(SymEigen3, AgreesWithEigensIterativeSolverOnRandomPatterns) {
  std::mt19937_64 rng(20261214);
  for (const int r : {1, 2}) {
    for (const double density : {0.15, 0.4, 0.7}) {
      Agreement a;
      std::bernoulli_distribution on(density);
      for (int i = 0; i < (r == 1 ? 60000 : 20000); ++i) {
        std::uint64_t bits[2] = {0, 0};
        const int w = 2 * r + 1;
        for (int b = 0; b < w * w * w; ++b)
          if (on(rng)) bits[b / 64] |= 1ULL << (b % 64);
        accumulate(patternCovariance(bits[0], bits[1], r), &a);
      }
      expectAgreement(a);
    }
  }
}

TEST(SymEigen3, AgreesWithEigensIterativeSolverOnGeneralIntegerMatrices) {
  std::mt19937_64 rng(7);
  for (const std::int64_t range : {std::int64_t{3}, std::int64_t{1000}, kSymMatrix3Limit}) {
    Agreement a;
    std::uniform_int_distribution<std::int64_t> entry(-range, range);
    for (int i = 0; i < 50000; ++i) {
      accumulate({entry(rng), entry(rng), entry(rng), entry(rng), entry(rng), entry(rng)}, &a);
    }
    expectAgreement(a);
  }
}

TEST(SymEigen3, TrisectedCosineIsExactToTheLastBits) {
  for (int i = 0; i <= 100000; ++i) {
    const double c = i / 100000.0;
    ASSERT_NEAR(detail::trisectedCosine(c), std::cos(std::acos(c) / 3.0), 4e-16) << c;
  }
}

TEST(SymEigen3, EntriesBeyondTheLimitAreRefused) {
  EXPECT_NO_THROW((void)symmetricEigenvalues({kSymMatrix3Limit, -kSymMatrix3Limit, 0, kSymMatrix3Limit, 0, 0}));
  EXPECT_THROW((void)symmetricEigenvalues({kSymMatrix3Limit + 1, 0, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW((void)symmetricEigenvalues({0, 0, 0, 0, 0, -kSymMatrix3Limit - 1}), std::invalid_argument);
}

}  // namespace
}  // namespace surfront
