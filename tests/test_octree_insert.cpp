// surfront::insertPointCloud against OcTree::insertPointCloud: the same trees byte for byte (.ot
// and .bt) and the same changed keys, on random clouds, the simulator's scans, the key range's
// edges and voxel borders; computeScanUpdates against OctoMap's computeUpdate key sets; the order
// in which the updates are applied does not matter.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/map/octree_insert.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/world.h>
#include "test_utils.h"

namespace surfront {
namespace {

using octomap::OcTree;
using octomap::point3d;
using octomap::Pointcloud;
using test::QuietStderr;

std::uint64_t packKey(const octomap::OcTreeKey& k) {
  return static_cast<std::uint64_t>(k[0]) | (static_cast<std::uint64_t>(k[1]) << 16) |
         (static_cast<std::uint64_t>(k[2]) << 32);
}

std::string otBytes(const OcTree& tree) {
  std::stringstream s;
  tree.write(s);
  return s.str();
}

// writeBinary prunes and thresholds the tree it writes: it writes a copy.
std::string btBytes(const OcTree& tree) {
  OcTree copy(tree);
  std::stringstream s;
  const QuietStderr quiet;  // OctoMap reports its pruning on stderr
  copy.writeBinary(s);
  return s.str();
}

using ChangedKeys = std::vector<std::pair<std::uint64_t, bool>>;

ChangedKeys changedKeys(const OcTree& tree) {
  ChangedKeys out;
  for (auto it = tree.changedKeysBegin(); it != tree.changedKeysEnd(); ++it) {
    out.emplace_back(packKey(it->first), it->second);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The changed keys in the order the tree's set iterates them.
ChangedKeys changedKeysInOrder(const OcTree& tree) {
  ChangedKeys out;
  for (auto it = tree.changedKeysBegin(); it != tree.changedKeysEnd(); ++it) out.emplace_back(packKey(it->first), it->second);
  return out;
}

// Both trees the same: the .ot and .bt bytes, the node count and the changed keys.
void expectSameTrees(const OcTree& expected, const OcTree& actual, const std::string& what) {
  ASSERT_EQ(expected.size(), actual.size()) << what;
  ASSERT_TRUE(otBytes(expected) == otBytes(actual)) << what << ": .ot bytes differ";
  ASSERT_TRUE(btBytes(expected) == btBytes(actual)) << what << ": .bt bytes differ";
  ASSERT_EQ(changedKeys(expected), changedKeys(actual)) << what << ": changed keys differ";
}

// Updates as (packed key, occupied), sorted.
using UpdateList = std::vector<std::pair<std::uint64_t, bool>>;

UpdateList octomapUpdates(double resolution, const Pointcloud& cloud, const point3d& origin,
                          double max_range) {
  octomap::KeySet free_cells, occupied_cells;
  OcTree scratch(resolution);
  {
    const QuietStderr quiet;  // OctoMap warns about every ray that leaves the key range
    scratch.computeUpdate(cloud, origin, free_cells, occupied_cells, max_range);
  }
  UpdateList out;
  for (const auto& k : free_cells) out.emplace_back(packKey(k), false);
  for (const auto& k : occupied_cells) out.emplace_back(packKey(k), true);
  std::sort(out.begin(), out.end());
  return out;
}

UpdateList sorted(const std::vector<KeyUpdate>& updates) {
  UpdateList out;
  for (const KeyUpdate& u : updates) out.emplace_back(packKey(u.key), u.occupied);
  std::sort(out.begin(), out.end());
  return out;
}

// Whether the updates come in strictly increasing Morton order (each key once).
bool inMortonOrder(const std::vector<KeyUpdate>& updates) {
  const auto morton = [](const octomap::OcTreeKey& k) {
    std::uint64_t m = 0;
    for (int b = 15; b >= 0; --b) {
      m = (m << 3) | (((k[2] >> b) & 1U) << 2) | (((k[1] >> b) & 1U) << 1) | ((k[0] >> b) & 1U);
    }
    return m;
  };
  for (std::size_t i = 1; i < updates.size(); ++i) {
    if (!(morton(updates[i - 1].key) < morton(updates[i].key))) return false;
  }
  return true;
}

// computeScanUpdates gives OctoMap's key sets in every dedup mode, threaded or not, with the rays
// walked in AVX-512 lanes (where the CPU has them) or one by one.
void expectOctomapUpdates(double resolution, const Pointcloud& cloud, const point3d& origin,
                          double max_range, const std::string& what) {
  const UpdateList expected = octomapUpdates(resolution, cloud, origin, max_range);
  for (const KeyDedup mode : {KeyDedup::kAutomatic, KeyDedup::kDense, KeyDedup::kSparse}) {
    for (const bool threaded : {true, false}) {
      for (const bool lanes : {true, false}) {
        const std::vector<KeyUpdate> u =
            computeScanUpdates(resolution, cloud, origin, max_range, threaded, mode, lanes);
        ASSERT_TRUE(inMortonOrder(u)) << what;
        ASSERT_EQ(sorted(u), expected) << what << ", dedup " << static_cast<int>(mode)
                                       << (threaded ? ", threaded" : ", serial") << (lanes ? ", lanes" : "");
      }
    }
  }
}

// Inserts the cloud into copies of `tree` with OctoMap and with surfront, compares them, and leaves
// surfront's result in `tree`.
void insertBoth(OcTree& octomap_tree, OcTree& surfront_tree, const Pointcloud& cloud,
                const point3d& origin, double max_range, const std::string& what) {
  {
    const QuietStderr quiet;
    octomap_tree.insertPointCloud(cloud, origin, max_range, false, false);
  }
  insertPointCloud(surfront_tree, cloud, origin, max_range);
  expectSameTrees(octomap_tree, surfront_tree, what);
}

// For every origin and range: computeScanUpdates gives OctoMap's key sets, and both insertions into
// a fresh tree with change detection give the same tree.
void expectSameOnFreshTrees(double res, const Pointcloud& cloud, const std::vector<point3d>& origins,
                            const std::vector<double>& ranges) {
  for (const point3d& origin : origins) {
    for (const double range : ranges) {
      const std::string what = "res " + std::to_string(res) + ", origin (" +
                               std::to_string(origin.x()) + ", " + std::to_string(origin.y()) +
                               ", ...), range " + std::to_string(range);
      expectOctomapUpdates(res, cloud, origin, range, what);
      OcTree a(res), b(res);
      a.enableChangeDetection(true);
      b.enableChangeDetection(true);
      insertBoth(a, b, cloud, origin, range, what);
    }
  }
}

Pointcloud randomBox(std::mt19937_64& rng, std::size_t n, const point3d& lo, const point3d& hi) {
  std::uniform_real_distribution<float> ux(lo.x(), hi.x()), uy(lo.y(), hi.y()), uz(lo.z(), hi.z());
  Pointcloud c;
  c.reserve(n);
  for (std::size_t i = 0; i < n; ++i) c.push_back(point3d(ux(rng), uy(rng), uz(rng)));
  return c;
}

// The mapper's cloud of a depth scan (sim/mapper.cpp): returns a hair past the surface, rays
// without a return as points 1 m past the range, so that they are cut at max_range.
Pointcloud scanCloud(const DepthScan& scan, double range_m) {
  Pointcloud cloud;
  for (std::size_t i = 0; i < scan.range.size(); ++i) {
    const Eigen::Vector3d d = scan.directions[i].cast<double>();
    const double r =
        std::isfinite(scan.range[i]) ? static_cast<double>(scan.range[i]) + 1e-4 : range_m + 1.0;
    const Eigen::Vector3d p = scan.origin + d * r;
    cloud.push_back(
        point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())));
  }
  return cloud;
}

point3d toPoint(const Eigen::Vector3d& p) {
  return point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
}

TEST(OctreeInsert, RandomCloudsMatchComputeUpdate) {
  std::mt19937_64 rng(11);
  for (const double res : {0.1, 0.05}) {
    for (const double range : {-1.0, 2.0}) {
      const Pointcloud cloud = randomBox(rng, 4000, point3d(-3, -3, -1), point3d(3, 3, 2));
      expectOctomapUpdates(res, cloud, point3d(0.13f, -0.27f, 0.4f), range,
                           "res " + std::to_string(res) + ", range " + std::to_string(range));
    }
  }
}

TEST(OctreeInsert, RandomCloudsSameTrees) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (const double res : {0.1, 0.05}) {
    OcTree a(res), b(res);
    a.enableChangeDetection(true);
    b.enableChangeDetection(true);
    for (int scan = 0; scan < 6; ++scan) {
      const point3d origin(u(rng), u(rng), 0.5f * u(rng));
      const Pointcloud cloud = randomBox(rng, 2000, point3d(-3, -3, -1), point3d(3, 3, 2));
      const double range = scan % 3 == 0 ? -1.0 : 2.5;
      insertBoth(a, b, cloud, origin, range,
                 "res " + std::to_string(res) + ", scan " + std::to_string(scan));
      if (scan % 4 == 3) {
        a.resetChangeDetection();
        b.resetChangeDetection();
      }
    }
    EXPECT_GT(a.size(), 1000u);
  }
}

// A path through the office world: the corridor and two doors, the sensor turning as it goes.
std::vector<std::pair<Eigen::Vector3d, double>> officePath(int n) {
  std::vector<std::pair<Eigen::Vector3d, double>> poses;
  for (int i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / std::max(1, n - 1);
    poses.emplace_back(Eigen::Vector3d(1.0 + 14.0 * t, 4.0 + 0.4 * std::sin(7.0 * t), 0.6),
                       2.0 * std::numbers::pi * 1.7 * t);
  }
  return poses;
}

TEST(OctreeInsert, SimulatorScansSameTrees) {
  const World world = builtinWorld("office");
  const WorldTracer tracer(world.mesh);
  const DepthSensorSpec spec;
  const auto poses = officePath(8);
  for (const double res : {0.1, 0.05}) {
    OcTree a(res), b(res);
    a.enableChangeDetection(true);
    b.enableChangeDetection(true);
    std::size_t cut = 0;
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const DepthScan scan = renderDepth(tracer, spec, poses[i].first, poses[i].second, 0.0);
      ASSERT_GT(scan.returns(), 0u);
      cut += scan.range.size() - scan.returns();
      const Pointcloud cloud = scanCloud(scan, spec.range_m);
      const std::string what = "res " + std::to_string(res) + ", scan " + std::to_string(i);
      if (i < 2) expectOctomapUpdates(res, cloud, toPoint(scan.origin), spec.range_m, what);
      // Alternately with the range and without (every point then a hit).
      insertBoth(a, b, cloud, toPoint(scan.origin), i % 2 == 0 ? spec.range_m : -1.0, what);
      if (i % 3 == 2) {
        a.resetChangeDetection();
        b.resetChangeDetection();
      }
    }
    EXPECT_GT(cut, 1000u);  // rays without a return, cut at the range
  }
}

// Points and origins on voxel borders, rays along the axes and the diagonals (the DDA's ties), a
// point in the origin's cell, ranges of 0 and infinity.
TEST(OctreeInsert, VoxelBordersAndTies) {
  for (const double res : {0.1, 0.05}) {
    Pointcloud cloud;
    for (int i = -20; i <= 20; ++i) {
      const float f = static_cast<float>(i * res);
      cloud.push_back(point3d(f, 0.0f, 0.0f));
      cloud.push_back(point3d(f, f, 0.0f));
      cloud.push_back(point3d(f, f, f));
      cloud.push_back(point3d(f, -f, 2.0f * f));
    }
    for (int i = -3; i <= 3; ++i) {
      for (int j = -3; j <= 3; ++j) {
        for (int k = -3; k <= 3; ++k) {
          cloud.push_back(point3d(static_cast<float>(i * res), static_cast<float>(j * res),
                                  static_cast<float>(k * res * 2)));
        }
      }
    }
    cloud.push_back(point3d(0.0f, 0.0f, 0.0f));
    cloud.push_back(point3d(0.01f, 0.01f, 0.01f));
    expectSameOnFreshTrees(res, cloud,
                           {point3d(0, 0, 0), point3d(static_cast<float>(res), 0, 0),
                            point3d(0.05f, 0.05f, 0.05f), point3d(-0.31f, 0.27f, 0.1f)},
                           {-1.0, 0.7, 0.0, std::numeric_limits<double>::infinity()});
  }
}

// Rays that leave the key range (at 0.1 m it ends at 3276.8 m), end in its last cells or cross all
// of it; an origin outside it; a point whose squared norm overflows float.
TEST(OctreeInsert, KeyRangeEdges) {
  for (const double res : {0.1, 0.05}) {
    const float edge = static_cast<float>(32768 * res);
    Pointcloud cloud;
    for (const float f : {0.0f, static_cast<float>(res)}) {
      cloud.push_back(point3d(4000.0f, f, 1.0f));  // outside the key range
      cloud.push_back(point3d(-4000.0f, 3.0f, f));
      cloud.push_back(point3d(f, 1e9f, 0.0f));
      cloud.push_back(point3d(edge - 0.01f, f, 0.0f));  // inside, in the last cells
      cloud.push_back(point3d(-edge, f, 0.0f));
      cloud.push_back(point3d(-edge - 0.001f, f, 0.0f));  // just outside
      cloud.push_back(point3d(edge, f, 0.0f));
      cloud.push_back(point3d(0.3f, -0.2f, f));
    }
    cloud.push_back(point3d(0.0f, 0.1f, 3000.0f));
    cloud.push_back(point3d(1e30f, -1e30f, 1e30f));
    expectSameOnFreshTrees(
        res, cloud, {point3d(0, 0, 0), point3d(edge - 0.5f, 1, 1), point3d(edge + 10.0f, 0, 0)},
        {-1.0, 10.0, 5000.0});
  }
}

// An origin outside the key range: no free cells, but the points inside it are still hits.
TEST(OctreeInsert, OriginOutsideKeyRange) {
  Pointcloud cloud;
  cloud.push_back(point3d(1.0f, 2.0f, 3.0f));
  cloud.push_back(point3d(-1.0f, 0.5f, 0.25f));
  const std::vector<KeyUpdate> u = computeScanUpdates(0.1, cloud, point3d(5000, 0, 0), -1.0);
  ASSERT_EQ(u.size(), 2u);
  EXPECT_TRUE(u[0].occupied && u[1].occupied);
  expectOctomapUpdates(0.1, cloud, point3d(5000, 0, 0), -1.0, "origin outside");
}

// The final tree does not depend on the order of the updates: OctoMap's hash-set order, shuffled,
// reversed, occupied before free, and computeScanUpdates' Morton order all give the same bytes and
// changed keys. On a tree with pruned free space, clamped voxels, and voxels beyond the clamping
// bounds (the bounds narrowed after they were mapped: updateNode's early return).
TEST(OctreeInsert, UpdateOrderDoesNotMatter) {
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  auto base = std::make_unique<OcTree>(0.1);
  base->enableChangeDetection(true);
  for (int i = 0; i < 6; ++i) {
    // Repeated scans of one wall saturate it; the free space in front of it prunes.
    Pointcloud wall;
    for (int j = 0; j < 4000; ++j) wall.push_back(point3d(1.5f, u(rng), u(rng)));
    base->insertPointCloud(wall, point3d(0, 0, 0), -1.0, false, false);
  }
  base->setClampingThresMax(0.9);  // the saturated wall now lies above the bound
  std::size_t pruned = 0, above = 0;
  for (auto it = base->begin_leafs(); it != base->end_leafs(); ++it) {
    pruned += it.getDepth() < base->getTreeDepth() ? 1 : 0;
    above += it->getLogOdds() > base->getClampingThresMaxLog() ? 1 : 0;
  }
  ASSERT_GT(pruned, 100u);
  ASSERT_GT(above, 100u);
  for (int scan = 0; scan < 4; ++scan) {
    const Pointcloud cloud = randomBox(rng, 3000, point3d(-2, -2, -1), point3d(2.5f, 2, 1));
    const point3d origin(0.3f * u(rng), 0.3f * u(rng), 0.2f * u(rng));
    octomap::KeySet free_cells, occupied_cells;
    base->computeUpdate(cloud, origin, free_cells, occupied_cells, scan % 2 == 0 ? -1.0 : 1.5);
    std::vector<std::pair<octomap::OcTreeKey, bool>> native;
    for (const auto& k : free_cells) native.emplace_back(k, false);
    for (const auto& k : occupied_cells) native.emplace_back(k, true);
    const auto applied = [&](const std::vector<std::pair<octomap::OcTreeKey, bool>>& order) {
      auto t = std::make_unique<OcTree>(*base);
      for (const auto& [k, occupied] : order) t->updateNode(k, occupied, false);
      return t;
    };
    std::unique_ptr<OcTree> expected = applied(native);
    auto shuffled = native;
    std::shuffle(shuffled.begin(), shuffled.end(), rng);
    expectSameTrees(*expected, *applied(shuffled), "shuffled");
    std::reverse(shuffled.begin(), shuffled.end());
    expectSameTrees(*expected, *applied(shuffled), "reversed");
    auto occupied_first = native;
    std::stable_partition(occupied_first.begin(), occupied_first.end(),
                          [](const auto& e) { return e.second; });
    expectSameTrees(*expected, *applied(occupied_first), "occupied first");
    const std::vector<KeyUpdate> morton = computeScanUpdates(0.1, cloud, origin, scan % 2 == 0 ? -1.0 : 1.5);
    OcTree ours(*base);
    applyScanUpdates(ours, morton);
    expectSameTrees(*expected, ours, "Morton order");
    // The one-walk application: pruned leaves expanded or left alone, early returns at the clamps.
    OcTree walked(*base);
    walked.enableChangeDetection(true);
    auto reference = std::make_unique<OcTree>(*base);
    reference->enableChangeDetection(true);
    applyScanUpdates(*reference, morton);
    applyMortonUpdates(walked, morton, false);
    expectSameTrees(*reference, walked, "one walk");
    // The walk split into subtrees in parallel (there are enough updates for it): the same tree, and
    // the change set made in the same order, so that even its iteration order is the serial walk's.
    ASSERT_GE(morton.size(), 8192u);
    OcTree split(*base);
    split.enableChangeDetection(true);
    tbb::task_arena(2).execute([&] { applyMortonUpdates(split, morton, true); });
    expectSameTrees(walked, split, "parallel walk");
    ASSERT_TRUE(changedKeysInOrder(walked) == changedKeysInOrder(split)) << "the change sets' order differs";
    base = std::move(expected);
  }
}

// One thread and two give the same updates and trees.
TEST(OctreeInsert, ThreadCountDoesNotMatter) {
  const World world = builtinWorld("office");
  const WorldTracer tracer(world.mesh);
  const DepthScan scan =
      renderDepth(tracer, DepthSensorSpec{}, Eigen::Vector3d(2.0, 4.0, 0.6), -1.2);
  const Pointcloud cloud = scanCloud(scan, 3.5);
  std::vector<KeyUpdate> one, two;
  OcTree t1(0.05), t2(0.05);
  tbb::task_arena(1).execute([&] {
    one = computeScanUpdates(0.05, cloud, toPoint(scan.origin), 3.5);
    insertPointCloud(t1, cloud, toPoint(scan.origin), 3.5);
  });
  tbb::task_arena(2).execute([&] {
    two = computeScanUpdates(0.05, cloud, toPoint(scan.origin), 3.5);
    insertPointCloud(t2, cloud, toPoint(scan.origin), 3.5);
  });
  ASSERT_EQ(one.size(), two.size());
  for (std::size_t i = 0; i < one.size(); ++i) {
    ASSERT_TRUE(one[i].key == two[i].key && one[i].occupied == two[i].occupied) << "update " << i;
  }
  expectSameTrees(t1, t2, "1 vs 2 threads");
}

// NaN and infinite coordinates are a ParameterError naming the point; the tree is left unchanged.
TEST(OctreeInsert, NonFiniteIsAnError) {
  OcTree tree(0.1);
  std::mt19937_64 rng(3);
  const Pointcloud cloud = randomBox(rng, 3000, point3d(-1, -1, -1), point3d(1, 1, 1));
  insertPointCloud(tree, cloud, point3d(0, 0, 0), -1.0);
  const std::string before = otBytes(tree);
  for (const float bad :
       {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    Pointcloud c = cloud;
    c[2500] = point3d(0.5f, bad, 0.5f);
    try {
      insertPointCloud(tree, c, point3d(0, 0, 0), -1.0);
      FAIL() << "no error for a non-finite point";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find("point 2500 "), std::string::npos) << e.what();
    }
    EXPECT_THROW(insertPointCloud(tree, cloud, point3d(bad, 0, 0), -1.0), ParameterError);
  }
  EXPECT_THROW(insertPointCloud(tree, cloud, point3d(0, 0, 0), std::nan("")), ParameterError);
  EXPECT_THROW((void)computeScanUpdates(0.0, cloud, point3d(0, 0, 0), -1.0), ParameterError);
  EXPECT_EQ(otBytes(tree), before);
}

// A tree with a bounding-box limit goes through OctoMap's call; an empty cloud changes nothing.
TEST(OctreeInsert, BoundingBoxAndEmptyCloud) {
  std::mt19937_64 rng(8);
  const Pointcloud cloud = randomBox(rng, 2000, point3d(-2, -2, -1), point3d(2, 2, 1));
  OcTree a(0.1), b(0.1);
  point3d lo(-1, -1, -0.5f), hi(1, 1, 0.5f);
  for (OcTree* t : {&a, &b}) {
    t->setBBXMin(lo);
    t->setBBXMax(hi);
    t->useBBXLimit(true);
  }
  insertBoth(a, b, cloud, point3d(0, 0, 0), 1.5, "bounding box");
  insertBoth(a, b, Pointcloud(), point3d(0, 0, 0), 1.5, "empty cloud");
  EXPECT_TRUE(computeScanUpdates(0.1, Pointcloud(), point3d(0, 0, 0), -1.0).empty());
}

}  // namespace
}  // namespace surfront
