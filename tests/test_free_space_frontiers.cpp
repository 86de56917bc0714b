#include <algorithm>
#include <random>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

// Serial reference: every voxel of every block, its state and its six face neighbours' states through
// the store's hash lookups, in (slot, local index) order.
std::vector<Index3> referenceFreeSpaceFrontiers(const VoxelStore& store) {
  std::vector<Index3> out;
  for (const VoxelBlock& b : store.blocks()) {
    for (int l = 0; l < kBlockVoxels; ++l) {
      const Index3 v = b.voxelIndex(l);
      if (store.state(v) != VoxelState::kFree) continue;
      for (int f = 0; f < 6; ++f) {
        const auto& o = kNeighborOffsets[f];
        if (store.state(v + Index3(o[0], o[1], o[2])) == VoxelState::kUnknown) {
          out.push_back(v);
          break;
        }
      }
    }
  }
  return out;
}

// Random states in a cube straddling block borders (negative coordinates included), with holes so
// that some blocks are absent and some partially known.
VoxelStore randomScene(std::uint32_t seed) {
  VoxelStore s(0.1);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> c(-20, 19);
  std::uniform_int_distribution<int> st(0, 9);
  s.fillBox(Index3(-12, -12, -12), Index3(11, 11, 11), VoxelState::kFree);
  for (int i = 0; i < 30000; ++i) {
    const int k = st(rng);
    const VoxelState state =
        k < 3 ? VoxelState::kUnknown : (k < 5 ? VoxelState::kOccupied : VoxelState::kFree);
    s.setState(Index3(c(rng), c(rng), c(rng)), state);
  }
  return s;
}

TEST(FreeSpaceFrontiers, FreeBoxInsideUnknownHasExactlyItsFaces) {
  VoxelStore s(0.1);
  const Index3 lo(-5, -3, -7), hi(6, 9, 4);  // 12 x 13 x 12, across 8 blocks
  s.fillBox(lo, hi, VoxelState::kFree);
  const std::vector<Index3> f = detectFreeSpaceFrontiers(s);
  EXPECT_EQ(f.size(), static_cast<std::size_t>(12 * 13 * 12 - 10 * 11 * 10));
  for (const Index3& v : f) {
    const bool on_face = (v.array() == lo.array()).any() || (v.array() == hi.array()).any();
    EXPECT_TRUE(on_face) << v.transpose();
    EXPECT_TRUE((v.array() >= lo.array()).all() && (v.array() <= hi.array()).all());
  }
  EXPECT_EQ(f, referenceFreeSpaceFrontiers(s));
}

TEST(FreeSpaceFrontiers, FullyKnownRoomHasNone) {
  VoxelStore s(0.1);
  s.fillBox(Index3(-9, -6, -3), Index3(10, 7, 12), VoxelState::kOccupied);
  s.fillBox(Index3(-8, -5, -2), Index3(9, 6, 11), VoxelState::kFree);
  EXPECT_TRUE(detectFreeSpaceFrontiers(s).empty());
  EXPECT_TRUE(detectFreeSpaceFrontiers(s, false).empty());
  // One hole in a wall exposes the free voxel behind it, and only that one.
  s.setState(Index3(-9, 0, 5), VoxelState::kUnknown);
  EXPECT_EQ(detectFreeSpaceFrontiers(s), std::vector<Index3>{Index3(-8, 0, 5)});
}

TEST(FreeSpaceFrontiers, OccupiedAndUnknownVoxelsAreNeverFrontiers) {
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  EXPECT_TRUE(detectFreeSpaceFrontiers(s).empty());
  s.setState(Index3(0, 0, 0), VoxelState::kFree);  // a lone free voxel: all six faces Unknown
  EXPECT_EQ(detectFreeSpaceFrontiers(s), std::vector<Index3>{Index3(0, 0, 0)});
}

TEST(FreeSpaceFrontiers, EachFaceAcrossABlockBorderCounts) {
  // A free 8^3 block surrounded by known blocks, with one Unknown voxel just outside each face in turn:
  // the voxel inside that face is the only frontier, whichever neighbour block holds the Unknown one.
  for (int f = 0; f < 6; ++f) {
    VoxelStore s(0.1);
    s.fillBox(Index3(-8, -8, -8), Index3(15, 15, 15), VoxelState::kOccupied);
    s.fillBox(Index3(0, 0, 0), Index3(7, 7, 7), VoxelState::kFree);
    const auto& o = kNeighborOffsets[f];
    const Index3 inside(o[0] < 0 ? 0 : (o[0] > 0 ? 7 : 3), o[1] < 0 ? 0 : (o[1] > 0 ? 7 : 4),
                        o[2] < 0 ? 0 : (o[2] > 0 ? 7 : 5));
    s.setState(inside + Index3(o[0], o[1], o[2]), VoxelState::kUnknown);
    EXPECT_EQ(detectFreeSpaceFrontiers(s), std::vector<Index3>{inside}) << "face " << f;
  }
}

TEST(FreeSpaceFrontiers, RandomScenesMatchSerialReference) {
  for (std::uint32_t seed : {1u, 2u, 3u, 4u}) {
    const VoxelStore s = randomScene(seed);
    const std::vector<Index3> ref = referenceFreeSpaceFrontiers(s);
    ASSERT_FALSE(ref.empty());
    EXPECT_EQ(detectFreeSpaceFrontiers(s, true), ref) << "seed " << seed;
    EXPECT_EQ(detectFreeSpaceFrontiers(s, false), ref) << "seed " << seed;
  }
}

TEST(FreeSpaceFrontiers, OneAndTwoThreadsIdentical) {
  const VoxelStore s = randomScene(7);
  std::vector<Index3> one, two;
  tbb::task_arena(1).execute([&] { one = detectFreeSpaceFrontiers(s); });
  tbb::task_arena(2).execute([&] { two = detectFreeSpaceFrontiers(s); });
  EXPECT_EQ(one, two);
  const std::vector<BlockMask> masks = freeSpaceFrontierMasks(s);
  ASSERT_EQ(masks.size(), s.blockCount());
  std::size_t n = 0;
  for (const BlockMask& m : masks) n += static_cast<std::size_t>(m.count());
  EXPECT_EQ(n, one.size());
}

TEST(FreeSpaceFrontiers, RealMapsMatchSerialReference) {
  for (const std::string& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap map = loadMap(path);
    const VoxelStore& s = map.store;
    std::vector<Index3> one;
    tbb::task_arena(1).execute([&] { one = detectFreeSpaceFrontiers(s); });
    const std::vector<Index3> many = detectFreeSpaceFrontiers(s);
    EXPECT_EQ(one, many) << name;
    EXPECT_EQ(many, referenceFreeSpaceFrontiers(s)) << name;
    EXPECT_LE(many.size(), s.freeCount()) << name;
    if (s.freeCount() > 0) {
      EXPECT_FALSE(many.empty()) << name;
    }
  }
}

}  // namespace
}  // namespace surfront
