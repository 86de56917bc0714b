// The closed-form eigen-decomposition of integer symmetric 3 x 3 matrices (kernels/internal/sym_eigen3.h):
// known answers, exact double and triple roots, and agreement with Eigen's iterative double-precision
// solver on the kernels' own matrices (covariances of random 3^3 and 5^3 occupancy patterns) and on
// general integer matrices up to the entry limit.
#include <surfront/kernels/internal/sym_eigen3.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <stdexcept>
#include <vector>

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

// The lane sets this CPU runs, each once: automatic is one of the others.
std::vector<EigenLanes> runnableLanes() {
  std::vector<EigenLanes> out{EigenLanes::baseline};
  if (eigenLanesAvailable(EigenLanes::avx)) out.push_back(EigenLanes::avx);
  return out;
}

bool sameBits(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * 3) == 0;
}

// smallestEigenvectors on `ms` with `lanes`: every matrix it takes gets the scalar path's bits.
// Returns how many it took.
std::size_t expectLanesMatchScalarWith(const std::vector<SymMatrix3>& ms, EigenLanes lanes) {
  std::vector<Eigen::Vector3d> mu(ms.size()), v(ms.size());
  std::vector<std::uint8_t> ok(ms.size(), 7);
  smallestEigenvectors(ms.data(), ms.size(), mu.data(), v.data(), ok.data(), lanes);
  std::size_t taken = 0;
  for (std::size_t i = 0; i < ms.size(); ++i) {
    EXPECT_LE(ok[i], 1);
    if (ok[i] == 0) continue;
    ++taken;
    const SymEigen3 e = symmetricEigen(ms[i]);
    EXPECT_TRUE(sameBits(mu[i], e.mu)) << i << ": " << mu[i].transpose() << " vs " << e.mu.transpose();
    EXPECT_TRUE(sameBits(v[i], symmetricEigenvector(e, 0))) << i;
  }
  return taken;
}

// The same on every lane set this CPU runs; they all take the same number.
std::size_t expectLanesMatchScalar(const std::vector<SymMatrix3>& ms) {
  const std::vector<EigenLanes> sets = runnableLanes();
  const std::size_t taken = expectLanesMatchScalarWith(ms, sets[0]);
  for (std::size_t i = 1; i < sets.size(); ++i) EXPECT_EQ(expectLanesMatchScalarWith(ms, sets[i]), taken);
  return taken;
}

TEST(SymEigen3, LanesGiveTheScalarBitsOnPatternCovariances) {
  std::mt19937_64 rng(20261215);
  for (const double density : {0.15, 0.4, 0.7, 0.9}) {
    std::vector<SymMatrix3> ms;
    std::bernoulli_distribution on(density);
    for (int i = 0; i < 40000; ++i) {
      std::uint64_t bits = 1ULL << 13;  // the centre, as the normals' patterns have it
      for (int b = 0; b < 27; ++b)
        if (on(rng)) bits |= 1ULL << b;
      ms.push_back(patternCovariance(bits, 0, 1));
    }
    // The rest go back to the scalar path: P = 0 (a full cube) and a double smallest root (sparse
    // and nearly full cubes have many symmetric ones). 36,350, 39,970, 39,969 and 37,298 of 40,000.
    const double taken = static_cast<double>(expectLanesMatchScalar(ms)) / static_cast<double>(ms.size());
    EXPECT_GE(taken, density == 0.4 || density == 0.7 ? 0.995 : 0.85) << density;
  }
}

TEST(SymEigen3, LanesGiveTheScalarBitsOnGeneralSmallMatrices) {
  std::mt19937_64 rng(11);
  for (const std::int64_t range : {std::int64_t{2}, std::int64_t{40}, std::int64_t{200}}) {
    std::uniform_int_distribution<std::int64_t> entry(-range, range);
    std::vector<SymMatrix3> ms;
    for (int i = 0; i < 30001; ++i) ms.push_back({entry(rng), entry(rng), entry(rng), entry(rng), entry(rng), entry(rng)});
    // Entries of +-200 mostly give P beyond the lanes' 200,000 (2,472 of 30,001 taken).
    const std::size_t taken = expectLanesMatchScalar(ms);
    EXPECT_GE(taken, range == 200 ? ms.size() / 20 : ms.size() * 95 / 100) << range;
  }
}

TEST(SymEigen3, LanesLeaveWhatTheyDoNotCoverToTheScalarPath) {
  const SymMatrix3 plane = patternCovariance(0x1ffULL << 9, 0, 1);            // double largest root: taken
  const SymMatrix3 line = patternCovariance((1ULL << 0) | (1ULL << 13) | (1ULL << 26), 0, 1);  // rank 1
  const std::vector<SymMatrix3> ms = {
      plane, line, SymMatrix3{}, SymMatrix3{7, 7, 7, 0, 0, 0},  // P = 0
      SymMatrix3{300, -300, 0, 0, 0, 0},                        // P = 810,000: beyond the lanes' range
      SymMatrix3{kSymMatrix3Limit + 1, 0, 0, 0, 0, 0},          // beyond the solver's limit
      SymMatrix3{3, -1, 2, 0, 0, 0}};
  const std::uint8_t want[] = {1, 0, 0, 0, 0, 0, 1};
  for (const EigenLanes lanes : runnableLanes()) {
    for (std::size_t count = 0; count <= ms.size(); ++count) {  // every tail length of the last group
      std::vector<Eigen::Vector3d> mu(count), v(count);
      std::vector<std::uint8_t> ok(count, 7);
      smallestEigenvectors(ms.data(), count, mu.data(), v.data(), ok.data(), lanes);
      for (std::size_t i = 0; i < count; ++i) {
        EXPECT_EQ(ok[i], want[i]) << i;
        if (ok[i] == 1) {
          const SymEigen3 e = symmetricEigen(ms[i]);
          EXPECT_TRUE(sameBits(mu[i], e.mu)) << i;
          EXPECT_TRUE(sameBits(v[i], symmetricEigenvector(e, 0))) << i;
        }
      }
    }
  }
  if (!eigenLanesAvailable(EigenLanes::avx)) {
    Eigen::Vector3d mu, v;
    std::uint8_t ok = 0;
    EXPECT_THROW(smallestEigenvectors(ms.data(), 1, &mu, &v, &ok, EigenLanes::avx), std::invalid_argument);
  }
}

TEST(SymEigen3, EntriesBeyondTheLimitAreRefused) {
  EXPECT_NO_THROW((void)symmetricEigenvalues({kSymMatrix3Limit, -kSymMatrix3Limit, 0, kSymMatrix3Limit, 0, 0}));
  EXPECT_THROW((void)symmetricEigenvalues({kSymMatrix3Limit + 1, 0, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW((void)symmetricEigenvalues({0, 0, 0, 0, 0, -kSymMatrix3Limit - 1}), std::invalid_argument);
}

}  // namespace
}  // namespace surfront
