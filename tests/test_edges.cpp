#include <surfront/kernels/edges.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "surface_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/normals.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::asSet;
using test::floorScene;
using test::kFloorY;
using test::kRimX;
using test::offsetOf;

// Serial reference of the edge test, written from the specification: true angles by atan2 in a frame
// of Eigen's choosing, sorted, largest gap including the wrap-around; neighbour normals through the
// hash index.
bool referenceIsEdge(const VoxelStore& store, const SurfaceNormals& normals, const EdgeParams& p, std::size_t i) {
  if (!normals.valid[i]) return false;
  const Index3& v = normals.voxels[i];
  const Eigen::Vector3f n = normals.normals[i];
  const Eigen::Vector3f t1 = n.unitOrthogonal(), t2 = n.cross(t1);
  std::vector<double> angles;
  std::vector<int> occupied;
  for (int k = 0; k < 26; ++k) {
    if (store.state(v + offsetOf(k)) != VoxelState::kOccupied) continue;
    occupied.push_back(k);
    const Eigen::Vector3f d = offsetOf(k).cast<float>();
    const Eigen::Vector3f proj = d - d.dot(n) * n;
    if (proj.squaredNorm() < 0.04f * d.squaredNorm()) continue;  // within 11.5 degrees of the normal
    angles.push_back(std::atan2(proj.dot(t2), proj.dot(t1)));
  }
  if (angles.size() < 2) return true;
  std::sort(angles.begin(), angles.end());
  double largest = 2 * std::numbers::pi - (angles.back() - angles.front());
  for (std::size_t j = 1; j < angles.size(); ++j) largest = std::max(largest, angles[j] - angles[j - 1]);
  if (largest > p.theta_gap_rad + 1e-3) return true;
  float sum = 0;
  int count = 0;
  for (int k : occupied) {
    const Eigen::Vector3f d = offsetOf(k).cast<float>();
    const double off_plane = std::asin(std::min(1.0f, std::abs(d.normalized().dot(n))));
    if (off_plane > p.theta_t_rad) continue;
    const std::int64_t j = normals.index.find(v + offsetOf(k));
    if (j < 0 || !normals.valid[j]) continue;
    sum += normals.normals[j].cross(n).norm();
    ++count;
  }
  return count > 0 && sum > static_cast<float>(count) * static_cast<float>(p.kappa);
}

void expectMatchesReference(const VoxelStore& store, const SurfaceNormals& n, const VoxelSet& edges,
                            const EdgeParams& p = {}, std::size_t stride = 1) {
  test::expectInExposedOrder(n, edges);
  const auto got = asSet(edges.voxels);
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < n.voxels.size(); i += stride) {
    const bool ref = referenceIsEdge(store, n, p, i);
    const bool kernel = got.count({n.voxels[i].x(), n.voxels[i].y(), n.voxels[i].z()}) > 0;
    if (ref != kernel && ++mismatches <= 5) {
      ADD_FAILURE() << "voxel " << n.voxels[i].transpose() << " normal " << n.normals[i].transpose()
                    << ": kernel " << kernel << ", reference " << ref;
    }
  }
  EXPECT_EQ(mismatches, 0U);
}

TEST(Edges, ThinFloorEdgesAreItsBorder) {
  const VoxelStore s = floorScene(1);
  const SurfaceNormals n = computeNormals(s);
  const VoxelSet e = detectEdges(s, n);
  for (const Index3& v : e.voxels) {
    const bool border = v.x() == 0 || v.x() == kRimX || v.y() == 0 || v.y() == kFloorY;
    EXPECT_TRUE(border) << v.transpose();
  }
  // Every voxel of the rim is an edge: its neighbours fill only a half plane.
  const auto got = asSet(e.voxels);
  for (int y = 0; y <= kFloorY; ++y) EXPECT_TRUE(got.count({kRimX, y, 0})) << y;
  EXPECT_EQ(e.voxels.size(), static_cast<std::size_t>(2 * (kRimX + 1) + 2 * (kFloorY - 1)));
  expectMatchesReference(s, n, e);
}

TEST(Edges, ThickFloorRimIsAnEdgeAndItsTopIsNot) {
  const VoxelStore s = floorScene(3);
  const SurfaceNormals n = computeNormals(s);
  const VoxelSet e = detectEdges(s, n);
  const auto got = asSet(e.voxels);
  // The middle of the rim's side face sees the rounded corners above and below it.
  for (int y = 1; y <= kFloorY - 1; ++y) EXPECT_TRUE(got.count({kRimX, y, -1})) << y;
  for (const Index3& v : e.voxels) {
    const bool near_border = v.x() <= 1 || v.x() >= kRimX - 1 || v.y() <= 1 || v.y() >= kFloorY - 1;
    EXPECT_TRUE(near_border) << v.transpose();
  }
  expectMatchesReference(s, n, e);
}

TEST(Edges, FacesOfClosedRoomsAreNotEdges) {
  // Whether a crease is an edge depends on kappa (a thin room's creases score about 0.34); the
  // boundary filter removes creases either way (test_boundary_filter feeds it every voxel). Face
  // interiors must never be edges.
  for (int thickness : {1, 3}) {
    const Index3 lo(-3, -5, -2), hi = lo + Index3(19, 15, 11);
    const VoxelStore s = test::roomScene(thickness, lo);
    const SurfaceNormals n = computeNormals(s);
    const VoxelSet e = detectEdges(s, n);
    const auto got = asSet(e.voxels);
    for (const Index3& v : n.voxels) {
      int near_wall = 0;
      for (int a = 0; a < 3; ++a)
        near_wall += v[a] <= lo[a] + thickness || v[a] >= hi[a] - thickness;
      if (near_wall == 1) {
        EXPECT_FALSE(got.count({v.x(), v.y(), v.z()})) << "face interior " << v.transpose();
      }
    }
    expectMatchesReference(s, n, e);
  }
}

TEST(Edges, VoxelsWithoutNormalAreNotEdges) {
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  s.setState(Index3(5, 0, 0), VoxelState::kOccupied);
  s.setState(Index3(6, 0, 0), VoxelState::kOccupied);
  s.refreshExposed();
  const SurfaceNormals n = computeNormals(s);
  EXPECT_TRUE(detectEdges(s, n).voxels.empty());
}

TEST(Edges, MatchesSerialReferenceOnRandomScenes) {
  for (std::uint32_t seed : {1U, 2U, 3U}) {
    const VoxelStore s = test::randomScene(seed);
    for (int r : {1, 2}) {
      const SurfaceNormals n = computeNormals(s, NormalParams{r});
      expectMatchesReference(s, n, detectEdges(s, n));
      EdgeParams p;
      p.theta_gap_rad = 2.5;
      p.theta_t_rad = 0.3;
      p.kappa = 0.2;
      expectMatchesReference(s, n, detectEdges(s, n, p), p);
    }
  }
}

TEST(Edges, SameForAnyThreadCount) {
  const VoxelStore s = test::randomScene(9);
  const SurfaceNormals n = computeNormals(s);
  VoxelSet a, b;
  tbb::task_arena(1).execute([&] { a = detectEdges(s, n); });
  tbb::task_arena(2).execute([&] { b = detectEdges(s, n); });
  const VoxelSet serial = detectEdges(s, n, {}, false);
  EXPECT_EQ(a.voxels, b.voxels);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.voxels, serial.voxels);
}

TEST(Edges, NormalsOfAnEqualCopyOfTheStoreWork) {
  // The normals' voxel index refers to the store they were computed on; a copy has its own blocks,
  // and the kernels index it themselves.
  const VoxelStore s = test::randomScene(4);
  const SurfaceNormals n = computeNormals(s);
  const VoxelStore copy = s;
  EXPECT_TRUE(n.index.slots().builtFor(s));
  EXPECT_FALSE(n.index.slots().builtFor(copy));
  const VoxelSet a = detectEdges(s, n), b = detectEdges(copy, n);
  EXPECT_EQ(a.voxels, b.voxels);
  EXPECT_EQ(a.normals, b.normals);
  for (std::size_t i = 0; i < n.voxels.size(); i += 7) EXPECT_EQ(n.index.find(n.voxels[i]), static_cast<std::int64_t>(i));
  EXPECT_EQ(n.index.find(Index3(100000, 100000, 100000)), -1);
}

TEST(Edges, RejectsBadParametersAndForeignNormals) {
  const VoxelStore s = floorScene(1);
  const SurfaceNormals n = computeNormals(s);
  const auto expectNamed = [&](const EdgeParams& p, const char* field) {
    try {
      (void)detectEdges(s, n, p);
      ADD_FAILURE() << field << " accepted";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  for (double bad : {0.0, -1.0, std::numbers::pi, 4.0, std::nan("")}) {
    EdgeParams p;
    p.theta_gap_rad = bad;
    expectNamed(p, "theta_gap_rad");
  }
  for (double bad : {0.0, std::numbers::pi / 2, 2.0}) {
    EdgeParams p;
    p.theta_t_rad = bad;
    expectNamed(p, "theta_t_rad");
  }
  for (double bad : {0.0, 1.0, -0.5, std::nan("")}) {
    EdgeParams p;
    p.kappa = bad;
    expectNamed(p, "kappa");
  }
  const VoxelStore other = floorScene(3);
  EXPECT_THROW((void)detectEdges(other, n), ParameterError);
}

TEST(Edges, RealMaps) {
  for (const auto& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap m = loadMap(path);
    const SurfaceNormals n = computeNormals(m.store);
    const VoxelSet e = detectEdges(m.store, n);
    EXPECT_FALSE(e.voxels.empty()) << name;
    EXPECT_LT(e.voxels.size(), n.voxels.size()) << name;
    expectMatchesReference(m.store, n, e, {}, std::max<std::size_t>(1, n.voxels.size() / 30000));
    VoxelSet one, two;
    tbb::task_arena(1).execute([&] { one = detectEdges(m.store, n); });
    tbb::task_arena(2).execute([&] { two = detectEdges(m.store, n); });
    EXPECT_EQ(one.voxels, e.voxels) << name;
    EXPECT_EQ(two.voxels, e.voxels) << name;
  }
}

}  // namespace
}  // namespace surfront
