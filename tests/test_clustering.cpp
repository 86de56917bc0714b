#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>
#include <tsl/robin_map.h>

#include <surfront/core/error.h>
#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/kernels/internal/cluster_tiles.h>
#include <surfront/kernels/frontier_types.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

int floorDiv(int a, int b) { return static_cast<int>(std::floor(static_cast<double>(a) / b)); }

double radiusVoxels2(const ClusterParams& p, double res) {
  const double r = p.radius_m / res;
  return std::floor(r * r * (1.0 + 1e-9));
}

// Serial reference of the documented greedy: visit the voxels in (tile colour, tile first appearance,
// input) order; an unclaimed voxel seeds a patch that claims every unclaimed voxel within the radius,
// found by a scan of the whole list rather than the spatial hash. Returns the patches' voxels.
std::vector<std::vector<Index3>> referenceClusters(const VoxelStore& store, const std::vector<Index3>& f,
                                                   const ClusterParams& params) {
  const double r2 = radiusVoxels2(params, store.resolution());
  const int reach = static_cast<int>(std::floor(std::sqrt(r2)));
  // Tiles are whole 8^3 blocks, at least two radii wide.
  const int side = 8 * std::max(1, (2 * reach + 7) / 8);
  tsl::robin_map<std::uint64_t, std::size_t> first_seen;
  std::vector<std::array<std::size_t, 3>> order;  // colour, tile rank, input index
  for (std::size_t i = 0; i < f.size(); ++i) {
    const Index3 t(floorDiv(f[i].x(), side), floorDiv(f[i].y(), side), floorDiv(f[i].z(), side));
    const std::size_t rank = first_seen.try_emplace(packVoxelIndex(t), first_seen.size()).first->second;
    const std::size_t colour = (t.x() & 1) | ((t.y() & 1) << 1) | ((t.z() & 1) << 2);
    order.push_back({colour, rank, i});
  }
  std::sort(order.begin(), order.end());
  std::vector<bool> taken(f.size(), false);
  std::vector<std::vector<Index3>> out;
  for (const auto& o : order) {
    const std::size_t s = o[2];
    if (taken[s]) continue;
    std::vector<Index3>& patch = out.emplace_back();
    patch.push_back(f[s]);
    taken[s] = true;
    for (std::size_t q = 0; q < f.size(); ++q) {
      if (taken[q] || static_cast<double>((f[q] - f[s]).squaredNorm()) > r2) continue;
      taken[q] = true;
      patch.push_back(f[q]);
    }
  }
  return out;
}

// The properties every clustering must have: each voxel in exactly one patch, within the radius of its
// patch's seed, counts and ids consistent, unit normals that point toward an Unknown face of the patch.
void expectPatchInvariants(const VoxelStore& store, const std::vector<Index3>& frontier,
                           const std::vector<FrontierPatch>& patches, const ClusterParams& params) {
  const VoxelIndexMap index(frontier);
  std::vector<int> hits(frontier.size(), 0);
  const double tol = params.radius_m * (1.0 + 1e-9);
  for (std::size_t i = 0; i < patches.size(); ++i) {
    const FrontierPatch& p = patches[i];
    ASSERT_EQ(p.id, i);
    ASSERT_EQ(p.nvx, p.voxels.size());
    ASSERT_GE(p.nvx, 1u);
    const Eigen::Vector3d seed = store.centre(p.voxels[0]);
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    bool toward_unknown = false;
    for (const Index3& v : p.voxels) {
      const std::int64_t k = index.find(v);
      ASSERT_GE(k, 0) << "patch " << i << " holds a voxel not in the input";
      ++hits[static_cast<std::size_t>(k)];
      EXPECT_LE((store.centre(v) - seed).norm(), tol) << "patch " << i;
      centroid += store.centre(v);
      for (int f = 0; f < 6; ++f) {
        const auto& o = kNeighborOffsets[f];
        if (store.state(v + Index3(o[0], o[1], o[2])) == VoxelState::kUnknown &&
            p.n.dot(Eigen::Vector3d(o[0], o[1], o[2])) > 0.0)
          toward_unknown = true;
      }
    }
    EXPECT_TRUE(p.p.isApprox(centroid / p.nvx, 1e-9)) << "patch " << i;
    EXPECT_NEAR(p.n.norm(), 1.0, 1e-12) << "patch " << i;
    EXPECT_TRUE(toward_unknown) << "patch " << i;
  }
  for (std::size_t k = 0; k < frontier.size(); ++k) ASSERT_EQ(hits[k], 1) << frontier[k].transpose();
}

void expectSamePatches(const std::vector<FrontierPatch>& a, const std::vector<FrontierPatch>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].id, b[i].id);
    EXPECT_EQ(a[i].voxels, b[i].voxels) << "patch " << i;
    EXPECT_EQ(a[i].p, b[i].p);
    EXPECT_EQ(a[i].n, b[i].n);
    EXPECT_EQ(a[i].nvx, b[i].nvx);
  }
}

VoxelStore freeBox(double res = 0.1) {
  VoxelStore s(res);
  s.fillBox(Index3(-9, -4, -6), Index3(10, 13, 7), VoxelState::kFree);
  return s;
}

TEST(Clustering, FreeBoxPatchesCoverEachFaceVoxelOnceWithinRadius) {
  const VoxelStore s = freeBox();
  const std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  const ClusterParams params;
  const std::vector<FrontierPatch> patches = clusterFrontiers(s, f, params);
  ASSERT_FALSE(patches.empty());
  expectPatchInvariants(s, f, patches, params);
  // Normals point out of the box.
  const Eigen::Vector3d centre = (s.centre(Index3(-9, -4, -6)) + s.centre(Index3(10, 13, 7))) / 2;
  for (const FrontierPatch& p : patches) EXPECT_GT(p.n.dot(p.p - centre), 0.0) << p.id;
}

TEST(Clustering, MatchesSerialGreedyReference) {
  // 0.6 m and 1.3 m make tiles of 2 and 4 blocks, with claims reaching 1 and 2 blocks beyond them.
  for (double radius : {0.25, 0.1, 0.04, 0.6, 1.3}) {
    const VoxelStore s = freeBox();
    std::vector<Index3> f = detectFreeSpaceFrontiers(s);
    // Out of store order too: the greedy order is defined by the input.
    if (radius == 0.6) std::shuffle(f.begin(), f.end(), std::mt19937(3));
    ClusterParams params;
    params.radius_m = radius;
    const std::vector<FrontierPatch> patches = clusterFrontiers(s, f, params);
    const auto ref = referenceClusters(s, f, params);
    ASSERT_EQ(patches.size(), ref.size()) << "radius " << radius;
    for (std::size_t i = 0; i < ref.size(); ++i) {
      // The reference claims in input order too; the seed leads both lists.
      EXPECT_EQ(patches[i].voxels, ref[i]) << "radius " << radius << " patch " << i;
    }
    expectPatchInvariants(s, f, patches, params);
    if (radius < 0.05) {
      EXPECT_EQ(patches.size(), f.size());
    }
  }
}

TEST(Clustering, ExactMultipleOfResolutionIncludesTheBoundary) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(2, 0, 0), VoxelState::kFree);  // a row of 3 free voxels
  ClusterParams params;
  params.radius_m = 0.2;  // exactly two voxels: the row is one patch seeded at its first voxel
  const auto patches = clusterFrontiers(s, detectFreeSpaceFrontiers(s), params);
  ASSERT_EQ(patches.size(), 1u);
  EXPECT_EQ(patches[0].voxels, (std::vector<Index3>{Index3(0, 0, 0), Index3(1, 0, 0), Index3(2, 0, 0)}));
}

TEST(Clustering, ThinSheetGetsAUnitNormal) {
  // A one-voxel-thick free sheet in Unknown: the +z and -z directions cancel on every voxel.
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(15, 15, 0), VoxelState::kFree);
  const std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  const auto patches = clusterFrontiers(s, f);
  expectPatchInvariants(s, f, patches, ClusterParams{});
}

TEST(Clustering, RejectsBadRadius) {
  const VoxelStore s = freeBox();
  const std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  for (double r : std::initializer_list<double>{0.0, -0.25, std::nan(""), INFINITY, 1000.0}) {
    ClusterParams p;
    p.radius_m = r;
    try {
      (void)clusterFrontiers(s, f, p);
      ADD_FAILURE() << "radius " << r << " accepted";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find("radius_m"), std::string::npos) << e.what();
    }
  }
}

TEST(Clustering, RejectsDuplicateVoxels) {
  const VoxelStore s = freeBox();
  std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  f.push_back(f[17]);
  EXPECT_THROW((void)clusterFrontiers(s, f), ParameterError);
}

TEST(Clustering, EmptyInputGivesNoPatches) {
  const VoxelStore s(0.1);
  EXPECT_TRUE(clusterFrontiers(s, {}).empty());
}

TEST(Clustering, OneAndTwoThreadsIdentical) {
  VoxelStore s(0.05);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> c(-30, 29);
  s.fillBox(Index3(-20, -20, -20), Index3(19, 19, 19), VoxelState::kFree);
  for (int i = 0; i < 20000; ++i) s.setState(Index3(c(rng), c(rng), c(rng)), VoxelState::kUnknown);
  const std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  std::vector<FrontierPatch> one, two;
  tbb::task_arena(1).execute([&] { one = clusterFrontiers(s, f); });
  tbb::task_arena(2).execute([&] { two = clusterFrontiers(s, f); });
  expectSamePatches(one, two);
  expectSamePatches(one, clusterFrontiers(s, f, {}, false));
  expectPatchInvariants(s, f, one, ClusterParams{});
}

TEST(Clustering, FrontierHashFromBlockMasksEqualsTheVoxelListOne) {
  // Random voxels in blocks on both sides of the origin, over several tiles, with an empty mask among
  // them; the voxel list is the masks' voxels, block by block in local order.
  std::mt19937 rng(7);
  std::vector<Index3> blocks;
  std::vector<BlockMask> masks;
  for (int bz = -2; bz <= 1; ++bz)
    for (int by = -1; by <= 2; ++by)
      for (int bx = -3; bx <= 2; ++bx) {
        blocks.emplace_back(bx, by, bz);
        BlockMask m;
        const int n = (bx + by + bz) % 5 == 0 ? 0 : static_cast<int>(rng() % 40);
        for (int k = 0; k < n; ++k) m.set(static_cast<int>(rng() % kBlockVoxels));
        masks.push_back(m);
      }
  std::shuffle(blocks.begin(), blocks.end(), rng);  // any order of blocks
  std::vector<Index3> voxels;
  std::vector<const BlockMask*> refs;
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    masks[k].forEachSet([&](int l) { voxels.push_back(blocks[k] * kBlockSide + localCoords(l)); });
    refs.push_back(&masks[k]);
  }
  for (const int tile_blocks : {1, 2, 3}) {
    detail::FrontierHash a(voxels, tile_blocks), b(blocks, refs, tile_blocks);
    for (std::size_t k = 0; k < blocks.size(); ++k) {
      ASSERT_EQ(a.find(blocks[k]), b.find(blocks[k])) << k;
      if (a.find(blocks[k]) < 0) continue;
      const auto slot = static_cast<std::size_t>(a.find(blocks[k]));
      const detail::FrontierBlock &x = a.block(slot), &y = b.block(slot);
      EXPECT_EQ(x.index, y.index);
      EXPECT_TRUE(x.member == y.member && x.unclaimed == y.unclaimed);
      EXPECT_EQ(x.first, y.first);
      EXPECT_EQ(x.word_rank, y.word_rank);
      x.member.forEachSet([&](int l) { EXPECT_EQ(a.idAt(x, l), b.idAt(y, l)); });
    }
    ASSERT_EQ(a.tileCount(), b.tileCount());
    for (std::size_t t = 0; t < a.tileCount(); ++t) {
      EXPECT_EQ(a.tile(t), b.tile(t));
      EXPECT_EQ(std::vector<std::uint32_t>(a.tileBegin(t), a.tileEnd(t)),
                std::vector<std::uint32_t>(b.tileBegin(t), b.tileEnd(t)));
    }
  }
}

TEST(Clustering, RealMapsSatisfyInvariants) {
  for (const std::string& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap map = loadMap(path);
    const std::vector<Index3> f = detectFreeSpaceFrontiers(map.store);
    std::vector<FrontierPatch> one, many;
    tbb::task_arena(1).execute([&] { one = clusterFrontiers(map.store, f); });
    many = clusterFrontiers(map.store, f);
    SCOPED_TRACE(name);
    expectSamePatches(one, many);
    expectPatchInvariants(map.store, f, many, ClusterParams{});
  }
}

}  // namespace
}  // namespace surfront
