#include <surfront/kernels/boundary_filter.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "surface_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/edges.h>
#include <surfront/kernels/internal/sym_eigen3.h>
#include <surfront/kernels/normals.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::asSet;
using test::floorScene;
using test::hasUnknownFace;
using test::kFloorY;
using test::kRimX;
using test::offsetOf;

// Serial reference of the boundary filter, written from the specification with VoxelStore::state and
// hash lookups. Where the specification leaves a choice it makes the kernel's documented one: the
// fallback trace direction is the tangent axis from the global axis least aligned with n, ties between
// equally aligned steps go to the first neighbour in kNeighborOffsets order.
bool referenceKeep(const VoxelStore& store, const SurfaceNormals& normals, const VoxelIndexMap& edges,
                   const BoundaryParams& p, const Index3& v) {
  if (!hasUnknownFace(store, v)) return false;
  const std::int64_t self = normals.index.find(v);
  if (self < 0) return false;
  if (!normals.valid[self]) return true;
  const Eigen::Vector3f n = normals.normals[self];

  int a = 0;
  for (int i = 1; i < 3; ++i)
    if (std::abs(n[i]) < std::abs(n[a])) a = i;
  const Eigen::Vector3f axis = Eigen::Vector3f::Unit(a);
  Eigen::Vector3f u = (axis - axis.dot(n) * n).normalized();

  const int r = p.edge_axis_radius_vox;
  int count = 0;
  Eigen::Vector3i sum = Eigen::Vector3i::Zero();
  Eigen::Matrix3i sq = Eigen::Matrix3i::Zero();
  for (int dz = -r; dz <= r; ++dz)
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        const Index3 d(dx, dy, dz);
        if (!edges.contains(v + d)) continue;
        ++count;
        sum += d;
        sq += d * d.transpose();
      }
  if (count >= 2) {
    const Eigen::Matrix3i c = count * sq - sum * sum.transpose();
    const Eigen::Vector3f axis_e =
        symmetricEigenvector(symmetricEigen({c(0, 0), c(1, 1), c(2, 2), c(0, 1), c(0, 2), c(1, 2)}), 2).cast<float>();
    const Eigen::Vector3f w = axis_e.cross(n);
    if (w.norm() > 1e-3f) u = w.normalized();
  }

  struct Walk {
    Index3 p, prev;
    Eigen::Vector3f u;
    float run = 0;
    bool done = false;
  };
  const float cos_step = static_cast<float>(std::cos(p.max_step_angle_rad));
  const float d_vox = static_cast<float>(p.d_thickness_m / store.resolution());
  // False when no exposed neighbour lies within max_step_angle of the walk's direction.
  const auto step = [&](Walk* w) {
    int best = -1;
    float best_score = cos_step;
    for (int k = 0; k < 26; ++k) {
      const Index3 q = w->p + offsetOf(k);
      if (q == w->prev || !normals.index.contains(q)) continue;
      const Eigen::Vector3f d = offsetOf(k).cast<float>();
      const float score = w->u.dot(d) * (1.0f / std::sqrt(d.squaredNorm()));
      if (score > best_score) {
        best = k;
        best_score = score;
      }
    }
    if (best < 0) return false;
    w->prev = w->p;
    w->p += offsetOf(best);
    w->run += std::sqrt(offsetOf(best).cast<float>().squaredNorm());
    const std::int64_t j = normals.index.find(w->p);
    if (normals.valid[j]) {
      const Eigen::Vector3f m = normals.normals[j];
      const Eigen::Vector3f t = w->u - w->u.dot(m) * m;
      if (t.norm() > 1e-3f) w->u = t.normalized();
    }
    return true;
  };
  Walk w1{v, v, u}, w2{v, v, -u};
  for (;;) {
    if (!w1.done) {
      if (!step(&w1)) return true;
      w1.done = w1.run >= d_vox;
    }
    if (!w2.done) {
      if (!step(&w2)) return true;
      w2.done = w2.run >= d_vox;
    }
    if (w1.u.dot(w2.u) > static_cast<float>(std::cos(p.fold_angle_rad))) return true;
    if (w1.done && w2.done) return false;
  }
}

void expectMatchesReference(const VoxelStore& store, const SurfaceNormals& n, const VoxelSet& edges,
                            const VoxelSet& frontier, const BoundaryParams& p = {}, std::size_t stride = 1) {
  const VoxelIndexMap edge_index(edges.voxels);
  const auto got = asSet(frontier.voxels);
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < edges.voxels.size(); i += stride) {
    const Index3& v = edges.voxels[i];
    const bool ref = referenceKeep(store, n, edge_index, p, v);
    const bool kernel = got.count({v.x(), v.y(), v.z()}) > 0;
    if (ref != kernel && ++mismatches <= 5) {
      ADD_FAILURE() << "edge voxel " << v.transpose() << ": kernel " << kernel << ", reference " << ref;
    }
  }
  EXPECT_EQ(mismatches, 0U);
}

// Every frontier voxel is an occupied edge voxel with an Unknown face, listed in exposed order.
void expectInvariants(const VoxelStore& store, const SurfaceNormals& n, const VoxelSet& edges,
                      const VoxelSet& frontier) {
  test::expectInExposedOrder(n, frontier);
  const auto edge_set = asSet(edges.voxels);
  for (const Index3& v : frontier.voxels) {
    ASSERT_EQ(store.state(v), VoxelState::kOccupied) << v.transpose();
    ASSERT_TRUE(hasUnknownFace(store, v)) << v.transpose();
    ASSERT_TRUE(edge_set.count({v.x(), v.y(), v.z()})) << v.transpose();
  }
}

struct StageOutputs {
  SurfaceNormals normals;
  VoxelSet edges;
  VoxelSet frontier;
};

StageOutputs runAll(const VoxelStore& s, const BoundaryParams& p = {}) {
  StageOutputs r;
  r.normals = computeNormals(s);
  r.edges = detectEdges(s, r.normals);
  r.frontier = filterBoundary(s, r.normals, r.edges, p);
  expectInvariants(s, r.normals, r.edges, r.frontier);
  expectMatchesReference(s, r.normals, r.edges, r.frontier, p);
  return r;
}

// Every exposed voxel posing as an edge: tests the filter alone, with creases and flat faces fed in.
VoxelSet everyVoxel(const SurfaceNormals& n) {
  VoxelSet all;
  all.voxels = n.voxels;
  all.normals = n.normals;
  return all;
}

// The frontier lies on x = kRimX, and covers it: one voxel at least per rim column y in `ys`.
void expectOnlyAndAllOfRim(const VoxelSet& frontier, int y_lo, int y_hi, const char* what) {
  std::set<int> ys;
  for (const Index3& v : frontier.voxels) {
    EXPECT_EQ(v.x(), kRimX) << what << ": frontier off the rim at " << v.transpose();
    ys.insert(v.y());
  }
  for (int y = y_lo; y <= y_hi; ++y) EXPECT_TRUE(ys.count(y)) << what << ": rim column y = " << y << " missing";
}

TEST(BoundaryFilter, ThinFloorFrontierIsTheRim) {
  const VoxelStore s = floorScene(1);
  const StageOutputs r = runAll(s);
  expectOnlyAndAllOfRim(r.frontier, 0, kFloorY, "edges");
  EXPECT_EQ(r.frontier.voxels.size(), static_cast<std::size_t>(kFloorY + 1));
  const VoxelSet all = filterBoundary(s, r.normals, everyVoxel(r.normals));
  expectOnlyAndAllOfRim(all, 0, kFloorY, "every voxel");
  expectMatchesReference(s, r.normals, everyVoxel(r.normals), all);
}

TEST(BoundaryFilter, ThickFloorFrontierIsTheRim) {
  const VoxelStore s = floorScene(3);
  const StageOutputs r = runAll(s);
  expectOnlyAndAllOfRim(r.frontier, 1, kFloorY - 1, "edges");
  // Fed every voxel: the side faces of the slab that touch Unknown are its rim only, and the traces
  // from the rim's corners fold around it within d_thickness.
  // The rim's two end columns (y = 0, kFloorY) are convex creases with the slab's mapped side faces
  // and may go.
  const VoxelSet all = filterBoundary(s, r.normals, everyVoxel(r.normals));
  expectOnlyAndAllOfRim(all, 1, kFloorY - 1, "every voxel");
  expectMatchesReference(s, r.normals, everyVoxel(r.normals), all);
}

TEST(BoundaryFilter, ClosedRoomsHaveNoFrontier) {
  for (int thickness : {1, 3}) {
    const VoxelStore s = test::roomScene(thickness);
    const StageOutputs r = runAll(s);
    EXPECT_TRUE(r.frontier.voxels.empty()) << "thickness " << thickness << ": " << r.frontier.voxels.size()
                                           << " frontier voxels, first at "
                                           << (r.frontier.voxels.empty() ? Index3::Zero() : r.frontier.voxels[0]).transpose();
    // Creases, corners and faces alike: every outer voxel touches Unknown, and every trace from it
    // runs on around the closed surface.
    const VoxelSet all = filterBoundary(s, r.normals, everyVoxel(r.normals));
    EXPECT_TRUE(all.voxels.empty()) << "thickness " << thickness << ": " << all.voxels.size()
                                    << " voxels kept, first at "
                                    << (all.voxels.empty() ? Index3::Zero() : all.voxels[0]).transpose();
    expectMatchesReference(s, r.normals, everyVoxel(r.normals), all);
  }
}

TEST(BoundaryFilter, WallOnFloorFrontierIsWallEndAndFloorRim) {
  const VoxelStore s = test::wallOnFloorScene();
  const StageOutputs r = runAll(s);
  std::set<int> wall_z, floor_y;
  for (const Index3& v : r.frontier.voxels) {
    EXPECT_EQ(v.x(), kRimX) << "frontier off the rim at " << v.transpose();
    if (v.y() == test::kWallY) wall_z.insert(v.z());
    if (v.z() == 0) floor_y.insert(v.y());
  }
  // The T's centre (z = 1) fits a normal along the rim, into the unknown (its cube is cut off at the
  // rim), so its traces run along the frontier itself and it goes: a one-voxel gap, within the
  // contour stage's merge distance.
  EXPECT_TRUE(wall_z.count(0));
  for (int z = 2; z <= test::kWallTop; ++z) EXPECT_TRUE(wall_z.count(z)) << "wall end z = " << z;
  for (int y = 0; y <= kFloorY; ++y) EXPECT_TRUE(floor_y.count(y)) << "floor rim y = " << y;
}

TEST(BoundaryFilter, MatchesSerialReferenceOnRandomScenes) {
  for (std::uint32_t seed : {1U, 2U, 3U, 4U}) {
    const VoxelStore s = test::randomScene(seed);
    const StageOutputs r = runAll(s);
    BoundaryParams p;
    p.d_thickness_m = 0.5;
    p.edge_axis_radius_vox = 1;
    p.max_step_angle_rad = 1.2;
    p.fold_angle_rad = 0.3;
    const VoxelSet f = filterBoundary(s, r.normals, r.edges, p);
    expectInvariants(s, r.normals, r.edges, f);
    expectMatchesReference(s, r.normals, r.edges, f, p);
    const VoxelSet all = filterBoundary(s, r.normals, everyVoxel(r.normals));
    expectMatchesReference(s, r.normals, everyVoxel(r.normals), all);
  }
}

TEST(BoundaryFilter, SameForAnyThreadCount) {
  const VoxelStore s = test::randomScene(11);
  const SurfaceNormals n = computeNormals(s);
  const VoxelSet e = detectEdges(s, n);
  VoxelSet a, b;
  tbb::task_arena(1).execute([&] { a = filterBoundary(s, n, e); });
  tbb::task_arena(2).execute([&] { b = filterBoundary(s, n, e); });
  const VoxelSet serial = filterBoundary(s, n, e, {}, false);
  EXPECT_EQ(a.voxels, b.voxels);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.voxels, serial.voxels);
}

TEST(BoundaryFilter, RejectsBadParametersAndInputs) {
  const VoxelStore s = floorScene(1);
  const SurfaceNormals n = computeNormals(s);
  const VoxelSet e = detectEdges(s, n);
  const auto expectNamed = [&](const BoundaryParams& p, const char* field) {
    try {
      (void)filterBoundary(s, n, e, p);
      ADD_FAILURE() << field << " accepted";
    } catch (const ParameterError& err) {
      EXPECT_NE(std::string(err.what()).find(field), std::string::npos) << err.what();
    }
  };
  for (double bad : {0.0, -0.3, 11.0, std::nan("")}) {
    BoundaryParams p;
    p.d_thickness_m = bad;
    expectNamed(p, "d_thickness_m");
  }
  for (int bad : {0, 3}) {
    BoundaryParams p;
    p.edge_axis_radius_vox = bad;
    expectNamed(p, "edge_axis_radius_vox");
  }
  for (double bad : {0.0, std::numbers::pi / 2, -1.0}) {
    BoundaryParams p;
    p.max_step_angle_rad = bad;
    expectNamed(p, "max_step_angle_rad");
    BoundaryParams q;
    q.fold_angle_rad = bad;
    expectNamed(q, "fold_angle_rad");
  }
  VoxelSet unordered = e;
  std::reverse(unordered.voxels.begin(), unordered.voxels.end());
  EXPECT_ANY_THROW((void)filterBoundary(s, n, unordered));
  VoxelSet ragged = e;
  ragged.normals.pop_back();
  EXPECT_THROW((void)filterBoundary(s, n, ragged), ParameterError);
}

TEST(BoundaryFilter, RealMaps) {
  for (const auto& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap m = loadMap(path);
    const SurfaceNormals n = computeNormals(m.store);
    const VoxelSet e = detectEdges(m.store, n);
    const VoxelSet f = filterBoundary(m.store, n, e);
    EXPECT_FALSE(f.voxels.empty()) << name;
    EXPECT_LT(f.voxels.size(), e.voxels.size()) << name;
    expectInvariants(m.store, n, e, f);
    expectMatchesReference(m.store, n, e, f, {}, std::max<std::size_t>(1, e.voxels.size() / 20000));
    VoxelSet one, two;
    tbb::task_arena(1).execute([&] { one = filterBoundary(m.store, n, e); });
    tbb::task_arena(2).execute([&] { two = filterBoundary(m.store, n, e); });
    EXPECT_EQ(one.voxels, f.voxels) << name;
    EXPECT_EQ(two.voxels, f.voxels) << name;
    // The edge axis from the 3^3 cube too (the kernel sums rows by table for either radius).
    BoundaryParams narrow;
    narrow.edge_axis_radius_vox = 1;
    const VoxelSet g = filterBoundary(m.store, n, e, narrow);
    EXPECT_FALSE(g.voxels.empty()) << name;
    expectMatchesReference(m.store, n, e, g, narrow, std::max<std::size_t>(1, e.voxels.size() / 20000));
  }
}

}  // namespace
}  // namespace surfront
