// LiveMap (map/live_map.h): after every insertion or caller edit and sync(), the store holds the
// tree's state voxel for voxel and its exposed voxels are those of a store converted from the tree;
// the owned tree is the one OctoMap's insertPointCloud makes; a caller's tree is followed, its
// content before included; errors leave both unchanged.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <surfront/core/error.h>
#include <surfront/map/live_map.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

using octomap::point3d;

// A cloud of returns on the walls of a box room seen from `origin`, some beyond `range`.
octomap::Pointcloud roomCloud(std::mt19937& rng, const point3d& origin, int n) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  octomap::Pointcloud cloud;
  for (int i = 0; i < n; ++i) {
    point3d d(u(rng), u(rng), 0.6f * u(rng));
    if (d.norm() < 1e-3f) continue;
    d.normalize();
    // The walls of the room [-3, 3]^2 x [-1, 2]: where the ray leaves it.
    float t = std::numeric_limits<float>::max();
    for (int a = 0; a < 3; ++a) {
      const float lo = a == 2 ? -1.0f : -3.0f, hi = a == 2 ? 2.0f : 3.0f;
      if (d(a) > 0) t = std::min(t, (hi - origin(a)) / d(a));
      if (d(a) < 0) t = std::min(t, (lo - origin(a)) / d(a));
    }
    cloud.push_back(origin + d * t);
  }
  return cloud;
}

std::string otBytes(const octomap::OcTree& tree) {
  std::stringstream s;
  tree.write(s);
  return s.str();
}

std::vector<Index3> sorted(std::vector<Index3> v) {
  std::sort(v.begin(), v.end(), [](const Index3& a, const Index3& b) { return lexLess(a, b); });
  return v;
}

// The store holds the tree's state at every voxel of either side's blocks, and its exposed voxels
// are those of the tree converted anew.
void expectFollows(const LiveMap& live, const std::string& what) {
  const VoxelStore converted = fromOctree(live.tree());
  const VoxelStore& store = live.store();
  std::size_t differ = 0;
  auto compare = [&](const VoxelStore& a, const VoxelStore& b) {
    for (const VoxelBlock& blk : a.blocks())
      for (int l = 0; l < kBlockVoxels; ++l) differ += blk.state(l) != b.state(blk.voxelIndex(l));
  };
  compare(store, converted);
  compare(converted, store);
  EXPECT_EQ(differ, 0u) << what;
  ASSERT_TRUE(store.exposedUpToDate()) << what;
  EXPECT_EQ(sorted(store.exposedVoxels()), sorted(converted.exposedVoxels())) << what;
}

TEST(LiveMap, InsertionMakesOctomapsTreeAndTheStoreFollows) {
  for (const double res : {0.1, 0.05}) {
    std::mt19937 rng(11);
    LiveMap live(res);
    octomap::OcTree reference(res);
    std::uniform_real_distribution<float> u(-2.0f, 2.0f);
    for (int scan = 0; scan < 12; ++scan) {
      const point3d origin(u(rng), u(rng), 0.3f);
      const octomap::Pointcloud cloud = roomCloud(rng, origin, 3000);
      const double range = scan % 3 == 0 ? -1.0 : 3.0;
      const InsertStats st = live.insertPointCloud(cloud, origin, range);
      reference.insertPointCloud(cloud, origin, range, false, false);
      EXPECT_EQ(st.points, cloud.size());
      EXPECT_GT(st.sync.changed_voxels, 0u);
      EXPECT_EQ(otBytes(live.tree()), otBytes(reference)) << "scan " << scan;
      expectFollows(live, "res " + std::to_string(res) + " scan " + std::to_string(scan));
    }
    // A sync without an edit since reads nothing.
    const SyncStats none = live.sync();
    EXPECT_EQ(none.changed_voxels, 0u);
    EXPECT_EQ(none.changed_blocks, 0u);
  }
}

TEST(LiveMap, FollowsTheCallersTreeAndItsContentBefore) {
  octomap::OcTree tree(0.1);
  std::mt19937 rng(5);
  const octomap::Pointcloud first = roomCloud(rng, point3d(0, 0, 0.5f), 2000);
  tree.insertPointCloud(first, point3d(0, 0, 0.5f));
  LiveMap live(tree);
  EXPECT_EQ(&live.tree(), &tree);
  expectFollows(live, "content before");
  // The caller's own updates: single voxels set free and occupied, some of them back and forth, a
  // region cleared, and a scan, each followed after a sync.
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  for (int round = 0; round < 10; ++round) {
    for (int k = 0; k < 200; ++k) tree.updateNode(point3d(u(rng), u(rng), u(rng) * 0.5f + 0.5f), k % 3 == 0);
    if (round % 4 == 1) {
      for (float x = -1.0f; x < 1.0f; x += 0.1f)
        for (float y = -1.0f; y < 1.0f; y += 0.1f) tree.updateNode(point3d(x, y, 1.95f), false);
    }
    if (round % 4 == 2) {
      // An aligned cube of 8^3 voxels updated to the clamping bound: pruned to one node, so the
      // changed keys inside it find that node, not a leaf.
      const bool occupied = round % 8 == 2;
      // From either bound to the other: 14 misses (3.5 down to -2 by 0.4), 7 hits.
      for (int rep = 0; rep < 16; ++rep)
        for (int z = 0; z < 8; ++z)
          for (int y = 0; y < 8; ++y)
            for (int x = 0; x < 8; ++x) tree.updateNode(point3d(1.6f + 0.1f * x + 0.05f, 0.05f + 0.1f * y, 0.05f + 0.1f * z), occupied);
      const octomap::OcTreeNode* cube = tree.search(point3d(1.65f, 0.05f, 0.05f), 13);
      ASSERT_NE(cube, nullptr);
      EXPECT_FALSE(tree.nodeHasChildren(cube)) << "round " << round << ": the cube is not pruned";
    }
    if (round % 4 == 3) {
      const point3d o(u(rng) * 0.5f, u(rng) * 0.5f, 0.2f);
      tree.insertPointCloud(roomCloud(rng, o, 1500), o, 2.5);
    }
    const SyncStats st = live.sync();
    EXPECT_GT(st.changed_voxels, 0u);
    expectFollows(live, "round " + std::to_string(round));
  }
}

TEST(LiveMap, MovedMapKeepsFollowing) {
  LiveMap a(0.1);
  std::mt19937 rng(2);
  (void)a.insertPointCloud(roomCloud(rng, point3d(0, 0, 0.5f), 1000), point3d(0, 0, 0.5f), -1.0);
  LiveMap b = std::move(a);
  (void)b.insertPointCloud(roomCloud(rng, point3d(1, 0, 0.5f), 1000), point3d(1, 0, 0.5f), -1.0);
  expectFollows(b, "moved");
}

TEST(LiveMap, ErrorsLeaveTreeAndStoreUnchanged) {
  EXPECT_THROW(LiveMap(0.0), ParameterError);
  EXPECT_THROW(LiveMap(std::nan("")), ParameterError);
  LiveMap live(0.1);
  std::mt19937 rng(3);
  (void)live.insertPointCloud(roomCloud(rng, point3d(0, 0, 0.5f), 500), point3d(0, 0, 0.5f), -1.0);
  const std::string before = otBytes(live.tree());
  const std::uint64_t version = live.store().version();
  octomap::Pointcloud bad = roomCloud(rng, point3d(0, 0, 0.5f), 100);
  bad.push_back(point3d(std::nanf(""), 0.0f, 0.0f));
  EXPECT_THROW((void)live.insertPointCloud(bad, point3d(0, 0, 0.5f), -1.0), ParameterError);
  EXPECT_EQ(otBytes(live.tree()), before);
  EXPECT_EQ(live.store().version(), version);
  EXPECT_THROW((void)live.insertPointCloud(bad, point3d(0, std::nanf(""), 0.5f), -1.0), ParameterError);
  EXPECT_EQ(otBytes(live.tree()), before);
}

}  // namespace
}  // namespace surfront
