// The incremental free-space baseline (kernels/free_space_tracker.h): after every batch of edits its
// result equals runFreeSpacePipeline on the same store, field for field, for 1 and 2 threads and for
// radii that make tiles of one, two and four blocks; patches that did not change keep their ids.
#include <algorithm>
#include <iterator>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/kernels/free_space_tracker.h>
#include <surfront/map/octomap_io.h>
#include "surface_frontier_scenes.h"
#include "test_utils.h"

namespace surfront {
namespace {

using test::expectIdBookkeeping;
using test::GrowingRoom;

void expectSameResult(const FreeSpaceResult& inc, const FreeSpaceResult& full) {
  ASSERT_EQ(inc.frontier, full.frontier);
  ASSERT_EQ(inc.patches.size(), full.patches.size());
  for (std::size_t i = 0; i < full.patches.size(); ++i) {
    const FrontierPatch &a = inc.patches[i], &b = full.patches[i];
    ASSERT_EQ(a.id, b.id);
    ASSERT_EQ(a.voxels, b.voxels) << "patch " << i;
    ASSERT_EQ(a.p, b.p) << "patch " << i;
    ASSERT_EQ(a.n, b.n) << "patch " << i;
    ASSERT_EQ(a.nvx, b.nvx);
  }
  ASSERT_EQ(inc.stages.size(), full.stages.size());
  for (std::size_t k = 0; k < full.stages.size(); ++k) {
    ASSERT_EQ(inc.stages[k].name, full.stages[k].name);
    ASSERT_EQ(inc.stages[k].count, full.stages[k].count) << full.stages[k].name;
  }
  ASSERT_EQ(freeSpaceDifference(inc, full), "");
}

FreeSpaceParams withRadius(double r) {
  FreeSpaceParams p;
  p.cluster.radius_m = r;
  return p;
}

TEST(FreeSpaceTracker, FirstUpdateIsTheFullBaseline) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  FreeSpaceFrontierTracker tracker;
  const FreeSpaceUpdate up = tracker.update(s);
  EXPECT_TRUE(up.full);
  expectSameResult(tracker.result(), runFreeSpacePipeline(s));
  ASSERT_FALSE(tracker.result().patches.empty());
  EXPECT_EQ(up.added.size(), tracker.result().patches.size());
  EXPECT_TRUE(up.removed.empty());
}

TEST(FreeSpaceTracker, NoEditNoChange) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  FreeSpaceFrontierTracker tracker;
  (void)tracker.update(s);
  const std::vector<std::uint64_t> ids = tracker.patchIds();
  const FreeSpaceUpdate up = tracker.update(s);
  EXPECT_FALSE(up.full);
  EXPECT_EQ(up.changed_blocks, 0u);
  EXPECT_EQ(up.reclustered_tiles, 0u);
  EXPECT_TRUE(up.added.empty());
  EXPECT_TRUE(up.removed.empty());
  EXPECT_EQ(tracker.patchIds(), ids);
  expectSameResult(tracker.result(), runFreeSpacePipeline(s));
}

// Two free rooms 6 m apart: growing one replaces patches there and leaves the other's, ids and all.
TEST(FreeSpaceTracker, GrowingOneRoomKeepsTheFarRoomsPatches) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(20, 20, 10), VoxelState::kFree);
  s.fillBox(Index3(80, 0, 0), Index3(100, 20, 10), VoxelState::kFree);
  FreeSpaceFrontierTracker tracker;
  (void)tracker.update(s);
  auto far_ids = [&] {
    std::set<std::uint64_t> ids;
    for (std::size_t i = 0; i < tracker.result().patches.size(); ++i)
      if (tracker.result().patches[i].p.x() > 6.0) ids.insert(tracker.patchIds()[i]);
    return ids;
  };
  const std::set<std::uint64_t> far_before = far_ids();
  ASSERT_FALSE(far_before.empty());
  const std::vector<std::uint64_t> before = tracker.patchIds();
  s.fillBox(Index3(21, 0, 0), Index3(30, 20, 10), VoxelState::kFree);
  const FreeSpaceUpdate up = tracker.update(s);
  EXPECT_FALSE(up.full);
  expectSameResult(tracker.result(), runFreeSpacePipeline(s));
  expectIdBookkeeping(before, up, tracker.patchIds());
  EXPECT_EQ(far_ids(), far_before);
  EXPECT_FALSE(up.added.empty());
  EXPECT_FALSE(up.removed.empty());
  EXPECT_LT(up.redetected_blocks, s.blockCount());
}

// Rounds of revealed boxes of a room, compared after every round, for 1 and 2 threads (and the two
// against each other), at radii whose tiles are 1, 2 and 4 blocks wide with claims reaching 1, 1 and
// 2 blocks beyond them.
TEST(FreeSpaceTracker, EqualsFullBaselineOverRandomReveals) {
  for (const double radius : {0.25, 0.6, 1.3}) {
    SCOPED_TRACE("radius " + std::to_string(radius));
    std::vector<std::vector<std::uint64_t>> ids_by_threads;
    for (int threads : {1, 2}) {
      tbb::task_arena(threads).execute([&] {
        GrowingRoom room;
        VoxelStore map(0.1);
        room.reveal(&map, 20);
        FreeSpaceFrontierTracker tracker(withRadius(radius));
        (void)tracker.update(map);
        std::vector<std::uint64_t> all_ids;
        for (int round = 0; round < 30; ++round) {
          const int reveals = round % 5 == 0 ? 6 : 1;
          for (int k = 0; k < reveals; ++k) room.reveal(&map, round % 3 == 0 ? 25 : 6);
          const std::vector<std::uint64_t> before = tracker.patchIds();
          const FreeSpaceUpdate up = tracker.update(map);
          ASSERT_FALSE(up.full);
          SCOPED_TRACE("round " + std::to_string(round));
          expectSameResult(tracker.result(), runFreeSpacePipeline(map, withRadius(radius)));
          expectIdBookkeeping(before, up, tracker.patchIds());
          all_ids.insert(all_ids.end(), tracker.patchIds().begin(), tracker.patchIds().end());
        }
        ids_by_threads.push_back(all_ids);
      });
    }
    EXPECT_EQ(ids_by_threads[0], ids_by_threads[1]);
  }
}

// Edits that remove what was mapped (voxels turning Unknown or Occupied), not only reveal.
TEST(FreeSpaceTracker, EqualsFullBaselineWhenFreeSpaceVanishes) {
  GrowingRoom room;
  VoxelStore map = room.truth;
  map.fillBox(Index3(40, 0, 0), Index3(79, 59, 25), VoxelState::kUnknown);
  FreeSpaceFrontierTracker tracker;
  (void)tracker.update(map);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> x(0, 79), y(0, 59), z(0, 20), st(0, 2);
  for (int round = 0; round < 25; ++round) {
    const Index3 lo(x(rng), y(rng), z(rng));
    map.fillBox(lo, lo + Index3(4, 4, 4), static_cast<VoxelState>(st(rng)));
    const std::vector<std::uint64_t> before = tracker.patchIds();
    const FreeSpaceUpdate up = tracker.update(map);
    SCOPED_TRACE("round " + std::to_string(round));
    expectSameResult(tracker.result(), runFreeSpacePipeline(map));
    expectIdBookkeeping(before, up, tracker.patchIds());
  }
}

// An edit that changes no block's frontier but a patch's normal: an Unknown voxel across a block face
// from a frontier voxel becomes Occupied, and the frontier voxel stays one (Unknown above it). The
// tile of the patch, in the next block, is redone all the same.
TEST(FreeSpaceTracker, EqualsFullBaselineWhenOnlyAPatchNormalChanges) {
  for (const double radius : {0.25, 0.5}) {
    VoxelStore map(0.1);
    map.fillBox(Index3(-8, -8, -8), Index3(15, 15, 11), VoxelState::kUnknown);
    map.fillBox(Index3(0, 0, 0), Index3(7, 7, 3), VoxelState::kFree);
    FreeSpaceFrontierTracker tracker(withRadius(radius));
    (void)tracker.update(map);
    map.setState(Index3(8, 3, 3), VoxelState::kOccupied);
    const FreeSpaceResult full = runFreeSpacePipeline(map, withRadius(radius));
    const FreeSpaceUpdate up = tracker.update(map);
    SCOPED_TRACE("radius " + std::to_string(radius));
    expectSameResult(tracker.result(), full);
    EXPECT_FALSE(up.full);
    // The frontier is the same as before the edit: only the patch's normal could tell.
    EXPECT_TRUE(up.added.size() == 1 && up.removed.size() == 1);
  }
}

// A frontier voxel that turns Occupied, known before and after, at the farthest distance a seed of the
// next tile claims it from: that tile's patch loses it, though no voxel within its reach changed
// knownness. (A row of free voxels in Unknown space, x = 1 .. 9 across the block face at x = 8; at
// radius 0.25 m the seeds at x = 1, 4, 7 claim three voxels each, the last one x = 9.)
TEST(FreeSpaceTracker, EqualsFullBaselineWhenAFrontierVoxelAtTheReachTurnsOccupied) {
  VoxelStore map(0.1);
  map.fillBox(Index3(-8, -8, -8), Index3(23, 15, 15), VoxelState::kUnknown);
  map.fillBox(Index3(1, 0, 0), Index3(9, 0, 0), VoxelState::kFree);
  FreeSpaceFrontierTracker tracker(withRadius(0.25));
  (void)tracker.update(map);
  ASSERT_EQ(tracker.result().patches.size(), 3u);
  ASSERT_EQ(tracker.result().patches.back().voxels.back(), Index3(9, 0, 0));
  map.setState(Index3(9, 0, 0), VoxelState::kOccupied);
  const FreeSpaceUpdate up = tracker.update(map);
  EXPECT_FALSE(up.full);
  expectSameResult(tracker.result(), runFreeSpacePipeline(map, withRadius(0.25)));
}

// A real map, carved and refilled box by box: equal to the full baseline, and the blocks detected
// again are a small part of the map.
TEST(FreeSpaceTracker, EqualsFullBaselineOnARealMapUnderEdits) {
  const std::string path = test::dataPath("maps/fr_078_tidyup.bt");
  if (path.empty()) GTEST_SKIP() << "real data missing";
  VoxelStore map = loadMap(path).store;
  Index3 lo, hi;
  ASSERT_TRUE(map.knownBounds(&lo, &hi));
  FreeSpaceFrontierTracker tracker;
  (void)tracker.update(map);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> x(lo.x(), hi.x()), y(lo.y(), hi.y()), z(lo.z(), hi.z()), st(0, 2);
  for (int round = 0; round < 8; ++round) {
    const Index3 a(x(rng), y(rng), z(rng));
    map.fillBox(a, a + Index3(6, 6, 6), static_cast<VoxelState>(st(rng)));
    const std::vector<std::uint64_t> before = tracker.patchIds();
    const FreeSpaceUpdate up = tracker.update(map);
    SCOPED_TRACE("round " + std::to_string(round));
    EXPECT_LT(up.redetected_blocks, map.blockCount() / 20);
    expectSameResult(tracker.result(), runFreeSpacePipeline(map));
    expectIdBookkeeping(before, up, tracker.patchIds());
  }
}

TEST(FreeSpaceTracker, AnotherStoreRunsTheFullBaseline) {
  VoxelStore a = test::halfMappedFloor(20, 30);
  VoxelStore b = test::halfMappedFloor(25, 30);
  FreeSpaceFrontierTracker tracker;
  (void)tracker.update(a);
  const std::vector<std::uint64_t> ids_a = tracker.patchIds();
  const FreeSpaceUpdate up = tracker.update(b);
  EXPECT_TRUE(up.full);
  expectSameResult(tracker.result(), runFreeSpacePipeline(b));
  expectIdBookkeeping(ids_a, up, tracker.patchIds());
}

TEST(FreeSpaceTracker, BadRadiusThrowsNamingIt) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  FreeSpaceFrontierTracker tracker(withRadius(-1.0));
  try {
    (void)tracker.update(s);
    FAIL() << "no throw";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("radius_m"), std::string::npos) << e.what();
  }
}

TEST(FreeSpaceTracker, FreeSpaceDifferenceNamesWhatDiffers) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  const FreeSpaceResult a = runFreeSpacePipeline(s);
  FreeSpaceResult b = a;
  EXPECT_EQ(freeSpaceDifference(a, b), "");
  b.patches[1].n.x() += 1e-9;
  EXPECT_EQ(freeSpaceDifference(a, b), "patch 1 differs");
  b = a;
  b.frontier.pop_back();
  EXPECT_NE(freeSpaceDifference(a, b).find("frontier"), std::string::npos);
}

}  // namespace
}  // namespace surfront
