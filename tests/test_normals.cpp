#include <surfront/kernels/normals.h>

#include <cmath>
#include <stdexcept>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "surface_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/internal/sym_eigen3.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::floorScene;
using test::kFloorY;
using test::kRimX;

// Serial reference: a plain loop over the cube through VoxelStore::state, the covariance formed the
// way the specification states it (integer sums, n^2 times the covariance), oriented by the stated
// rule.
struct RefNormal {
  Eigen::Vector3f n = Eigen::Vector3f::Zero();
  bool valid = false;
};

float dotWith(const Eigen::Vector3f& v, const Eigen::Vector3i& s) {
  return v.x() * static_cast<float>(s.x()) + v.y() * static_cast<float>(s.y()) +
         v.z() * static_cast<float>(s.z());
}

RefNormal referenceNormal(const VoxelStore& store, const Index3& v, int r) {
  long n = 0;
  Eigen::Vector3i sum = Eigen::Vector3i::Zero(), free_sum = sum, unknown_sum = sum;
  Eigen::Matrix3i sq = Eigen::Matrix3i::Zero();
  for (int dz = -r; dz <= r; ++dz)
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        const Index3 d(dx, dy, dz);
        switch (store.state(v + d)) {
          case VoxelState::kOccupied:
            ++n;
            sum += d;
            sq += d * d.transpose();
            break;
          case VoxelState::kFree: free_sum += d; break;
          case VoxelState::kUnknown: unknown_sum += d; break;
        }
      }
  RefNormal out;
  if (n - 1 < 3) return out;
  const Eigen::Matrix3i c = static_cast<int>(n) * sq - sum * sum.transpose();
  // The eigen-decomposition is sym_eigen3.h's, tested on its own (test_sym_eigen3.cpp).
  const SymEigen3 eig = symmetricEigen({c(0, 0), c(1, 1), c(2, 2), c(0, 1), c(0, 2), c(1, 2)});
  Eigen::Vector3f e = symmetricEigenvector(eig, 0).cast<float>();
  constexpr float kTie = 1e-3f;
  // Two equal smallest eigenvalues (a square corner of a thick surface): the direction of their plane
  // pointing away from the occupied centroid. The kernel tests lambda_1 - lambda_0 <= 1e-2 lambda_2 as
  // mu_1 - mu_0 <= 1e-2 (mu_2 + t), mu = 3 lambda - t.
  const double t = static_cast<double>(eig.trace);
  const double top = 1e-2 * (eig.mu[2] + t);
  if (eig.mu[1] - eig.mu[0] <= top) {
    const Eigen::Vector3f s = sum.cast<float>();
    Eigen::Vector3f away = -s;
    if (eig.mu[2] - eig.mu[0] > top) {  // a plane of fit, not all of space
      const Eigen::Vector3f major = symmetricEigenvector(eig, 2).cast<float>();
      away += major * major.dot(s);
    }
    if (away.norm() > kTie) e = away.normalized();
  }
  float d = -dotWith(e, sum);  // positive when e points away from the occupied centroid
  if (std::abs(d) <= kTie) d = dotWith(e, free_sum);
  if (std::abs(d) <= kTie) d = dotWith(e, unknown_sum);
  for (int a = 2; a >= 0 && std::abs(d) <= kTie; --a) d = e[a];
  out.n = d < -kTie ? Eigen::Vector3f(-e) : e;
  out.valid = true;
  return out;
}

// Compares computeNormals with the reference on every `stride`-th exposed voxel.
void expectMatchesReference(const VoxelStore& store, const SurfaceNormals& n, int r, std::size_t stride = 1) {
  ASSERT_EQ(n.voxels, store.exposedVoxels());
  ASSERT_EQ(n.normals.size(), n.voxels.size());
  ASSERT_EQ(n.valid.size(), n.voxels.size());
  ASSERT_EQ(n.index.size(), n.voxels.size());
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < n.voxels.size(); i += stride) {
    const RefNormal ref = referenceNormal(store, n.voxels[i], r);
    if ((ref.valid ? 1 : 0) != n.valid[i] || ref.n != n.normals[i]) {
      if (++mismatches <= 5) {
        ADD_FAILURE() << "voxel " << n.voxels[i].transpose() << ": kernel " << n.normals[i].transpose() << " valid "
                      << int(n.valid[i]) << ", reference " << ref.n.transpose() << " valid " << ref.valid;
      }
    }
    ASSERT_EQ(n.index.find(n.voxels[i]), static_cast<std::int64_t>(i));
  }
  EXPECT_EQ(mismatches, 0U);
}

void expectUnitOrZero(const SurfaceNormals& n) {
  for (std::size_t i = 0; i < n.normals.size(); ++i) {
    if (n.valid[i]) {
      ASSERT_NEAR(n.normals[i].norm(), 1.0f, 1e-5f) << n.voxels[i].transpose();
    } else {
      ASSERT_EQ(n.normals[i], Eigen::Vector3f::Zero());
    }
  }
}

// The normal never points toward the centroid of the occupied voxels of its cube.
void expectTowardOpenSpace(const VoxelStore& store, const SurfaceNormals& n, int r) {
  for (std::size_t i = 0; i < n.voxels.size(); ++i) {
    if (!n.valid[i]) continue;
    Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
    for (int dz = -r; dz <= r; ++dz)
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
          if (store.state(n.voxels[i] + Index3(dx, dy, dz)) == VoxelState::kOccupied)
            centroid += Eigen::Vector3f(dx, dy, dz);
    ASSERT_LE(n.normals[i].dot(centroid), 1e-3f) << n.voxels[i].transpose();
  }
}

TEST(Normals, ThinFloorPointsUp) {
  for (int r : {1, 2}) {
    const VoxelStore s = floorScene(1);
    const SurfaceNormals n = computeNormals(s, NormalParams{r});
    ASSERT_EQ(n.voxels.size(), static_cast<std::size_t>((kRimX + 1) * (kFloorY + 1)));
    for (std::size_t i = 0; i < n.voxels.size(); ++i) {
      ASSERT_TRUE(n.valid[i]);
      // Free on both sides and Unknown only beyond the rim: the tie-break falls through to +z.
      EXPECT_NEAR(n.normals[i].z(), 1.0f, 1e-6f) << "r " << r << " at " << n.voxels[i].transpose();
    }
    expectUnitOrZero(n);
    expectMatchesReference(s, n, r);
  }
}

TEST(Normals, ThinSheetTurnsTowardFree) {
  // A sheet seen from above only: Free above, Unknown below. The normal points to the Free side.
  VoxelStore s(0.1);
  s.fillBox(Index3(-8, -8, 1), Index3(8, 8, 5), VoxelState::kFree);
  s.fillBox(Index3(-6, -6, 0), Index3(6, 6, 0), VoxelState::kOccupied);
  s.refreshExposed();
  const SurfaceNormals n = computeNormals(s);
  for (std::size_t i = 0; i < n.voxels.size(); ++i) EXPECT_NEAR(n.normals[i].z(), 1.0f, 1e-6f);
  // And from below only.
  VoxelStore t(0.1);
  t.fillBox(Index3(-8, -8, -5), Index3(8, 8, -1), VoxelState::kFree);
  t.fillBox(Index3(-6, -6, 0), Index3(6, 6, 0), VoxelState::kOccupied);
  t.refreshExposed();
  const SurfaceNormals m = computeNormals(t);
  for (std::size_t i = 0; i < m.voxels.size(); ++i) EXPECT_NEAR(m.normals[i].z(), -1.0f, 1e-6f);
}

TEST(Normals, ThickFloorTopUpBottomDown) {
  const VoxelStore s = floorScene(3);
  const SurfaceNormals n = computeNormals(s);
  for (std::size_t i = 0; i < n.voxels.size(); ++i) {
    const Index3& v = n.voxels[i];
    const bool inner_xy = v.x() >= 1 && v.x() <= kRimX - 1 && v.y() >= 1 && v.y() <= kFloorY - 1;
    if (inner_xy && v.z() == 0) {
      EXPECT_NEAR(n.normals[i].z(), 1.0f, 1e-6f) << v.transpose();
    }
    if (inner_xy && v.z() == -2) {
      EXPECT_NEAR(n.normals[i].z(), -1.0f, 1e-6f) << v.transpose();
    }
    // The rim's side face looks into the unknown half.
    if (v.x() == kRimX && v.z() == -1 && v.y() >= 1 && v.y() <= kFloorY - 1) {
      EXPECT_NEAR(n.normals[i].x(), 1.0f, 1e-6f) << v.transpose();
    }
  }
  expectUnitOrZero(n);
  expectTowardOpenSpace(s, n, 1);
  expectMatchesReference(s, n, 1);
}

TEST(Normals, ThickRoomFacesPointIntoTheirOpenSide) {
  const Index3 lo(-3, -5, -2), hi = lo + Index3(19, 15, 11);
  const VoxelStore s = test::roomScene(3, lo);
  const SurfaceNormals n = computeNormals(s);
  int checked = 0;
  for (std::size_t i = 0; i < n.voxels.size(); ++i) {
    const Index3& v = n.voxels[i];
    // Face interiors only: two voxels clear of every edge of the face.
    for (int a = 0; a < 3; ++a) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      const auto clear = [&](int axis, int inset) {
        return v[axis] >= lo[axis] + inset && v[axis] <= hi[axis] - inset;
      };
      if (!clear(b, 5) || !clear(c, 5)) continue;
      float expect = 0;
      if (v[a] == lo[a] || v[a] == hi[a] - 2) expect = -1;  // outer face of the low wall, inner of high
      if (v[a] == hi[a] || v[a] == lo[a] + 2) expect = 1;
      if (expect == 0) continue;
      EXPECT_NEAR(n.normals[i][a], expect, 1e-6f) << v.transpose();
      ++checked;
    }
  }
  EXPECT_GT(checked, 200);
  expectTowardOpenSpace(s, n, 1);
}

TEST(Normals, FewerThanThreeNeighboursHaveNone) {
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);  // alone
  s.setState(Index3(10, 0, 0), VoxelState::kOccupied);  // a line of three: ends have 1, middle 2
  s.setState(Index3(11, 0, 0), VoxelState::kOccupied);
  s.setState(Index3(12, 0, 0), VoxelState::kOccupied);
  s.fillBox(Index3(20, 0, 0), Index3(21, 1, 0), VoxelState::kOccupied);  // 2 x 2: three neighbours each
  s.refreshExposed();
  const SurfaceNormals n = computeNormals(s);
  ASSERT_EQ(n.voxels.size(), 8U);
  for (std::size_t i = 0; i < n.voxels.size(); ++i) {
    const bool square = n.voxels[i].x() >= 20;
    EXPECT_EQ(n.valid[i], square ? 1 : 0) << n.voxels[i].transpose();
    if (square) {
      EXPECT_NEAR(std::abs(n.normals[i].z()), 1.0f, 1e-6f);
    }
  }
  expectUnitOrZero(n);
  expectMatchesReference(s, n, 1);
}

TEST(Normals, MatchesSerialReferenceOnRandomScenes) {
  for (std::uint32_t seed : {1U, 2U, 3U}) {
    const VoxelStore s = test::randomScene(seed);
    for (int r : {1, 2}) {
      const SurfaceNormals n = computeNormals(s, NormalParams{r});
      expectMatchesReference(s, n, r);
      expectUnitOrZero(n);
      expectTowardOpenSpace(s, n, r);
    }
  }
}

TEST(Normals, SameForAnyThreadCount) {
  const VoxelStore s = test::randomScene(7);
  SurfaceNormals a, b, serial;
  tbb::task_arena(1).execute([&] { a = computeNormals(s); });
  tbb::task_arena(2).execute([&] { b = computeNormals(s); });
  serial = computeNormals(s, {}, false);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.valid, b.valid);
  EXPECT_EQ(a.normals, serial.normals);
  EXPECT_EQ(a.valid, serial.valid);
}

TEST(Normals, RejectsBadParametersAndStaleStores) {
  VoxelStore s = test::floorScene(1);
  for (int r : {0, 3, -1}) {
    try {
      (void)computeNormals(s, NormalParams{r});
      ADD_FAILURE() << "radius " << r << " accepted";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find("radius_vox"), std::string::npos) << e.what();
    }
  }
  s.setState(Index3(0, 0, 3), VoxelState::kOccupied);
  EXPECT_THROW((void)computeNormals(s), std::logic_error);
}

TEST(Normals, RealMaps) {
  for (const auto& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap m = loadMap(path);
    const SurfaceNormals n = computeNormals(m.store);
    ASSERT_FALSE(n.voxels.empty()) << name;
    std::size_t valid = 0;
    for (auto v : n.valid) valid += v;
    EXPECT_GT(valid, n.voxels.size() * 9 / 10) << name;
    expectUnitOrZero(n);
    // The serial reference costs a hash lookup per cube cell: a sample of ~30k voxels per map.
    expectMatchesReference(m.store, n, 1, std::max<std::size_t>(1, n.voxels.size() / 30000));
    SurfaceNormals two;
    tbb::task_arena(2).execute([&] { two = computeNormals(m.store); });
    EXPECT_EQ(two.normals, n.normals) << name;
    SurfaceNormals one;
    tbb::task_arena(1).execute([&] { one = computeNormals(m.store); });
    EXPECT_EQ(one.normals, n.normals) << name;
  }
}

}  // namespace
}  // namespace surfront
