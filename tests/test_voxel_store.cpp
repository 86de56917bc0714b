#include <algorithm>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/core/relayout.h>
#include <surfront/map/voxel_store.h>
#include "test_utils.h"

namespace surfront {
namespace {

VoxelStore randomScene(std::uint32_t seed, int n = 20000, int extent = 40) {
  VoxelStore s(0.1);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> c(-extent, extent);
  std::uniform_int_distribution<int> st(0, 2);
  for (int i = 0; i < n; ++i) s.setState(Index3(c(rng), c(rng), c(rng)), static_cast<VoxelState>(st(rng)));
  s.refreshExposed();
  return s;
}

TEST(VoxelStore, IndexHelpersMatchArithmeticShift) {
  for (int v : {-17, -9, -8, -1, 0, 1, 7, 8, 15, 16}) {
    const Index3 i(v, v, v);
    EXPECT_EQ(blockIndexOf(i).x(), static_cast<int>(std::floor(v / 8.0)));
    EXPECT_EQ(localIndexOf(i) & 7, ((v % 8) + 8) % 8);
  }
  EXPECT_EQ(localIndex(1, 2, 3), 1 + 8 * 2 + 64 * 3);
  EXPECT_EQ(localCoords(localIndex(5, 6, 7)), Index3(5, 6, 7));
}

TEST(VoxelStore, PackedBlockIndicesAreDistinct) {
  std::set<std::uint64_t> seen;
  for (int z = -3; z <= 3; ++z)
    for (int y = -3; y <= 3; ++y)
      for (int x = -3; x <= 3; ++x) EXPECT_TRUE(seen.insert(packBlockIndex(Index3(x, y, z))).second);
  EXPECT_NE(packBlockIndex(Index3(-4096, 0, 0)), packBlockIndex(Index3(4095, 0, 0)));
}

TEST(VoxelStore, RejectsBadResolution) {
  EXPECT_THROW(VoxelStore(0.0), ParameterError);
  EXPECT_THROW(VoxelStore(-0.1), ParameterError);
  EXPECT_THROW(VoxelStore(std::nan("")), ParameterError);
}

TEST(VoxelStore, SetAndFillGiveKnownCounts) {
  VoxelStore s(0.05);
  EXPECT_EQ(s.state(Index3(0, 0, 0)), VoxelState::kUnknown);
  s.fillBox(Index3(-5, -5, -5), Index3(4, 4, 4), VoxelState::kFree);     // 1000 voxels
  s.fillBox(Index3(-5, -5, -5), Index3(4, 4, -5), VoxelState::kOccupied);  // a 10 x 10 floor
  EXPECT_EQ(s.knownCount(), 1000u);
  EXPECT_EQ(s.occupiedCount(), 100u);
  EXPECT_EQ(s.freeCount(), 900u);
  EXPECT_EQ(s.blockCount(), 8u);  // [-5, 4] spans blocks -1 and 0 on each axis
  s.setState(Index3(0, 0, 0), VoxelState::kUnknown);
  EXPECT_EQ(s.knownCount(), 999u);
  EXPECT_EQ(s.state(Index3(0, 0, 0)), VoxelState::kUnknown);
  EXPECT_EQ(s.state(Index3(-5, 3, -5)), VoxelState::kOccupied);
  Index3 lo, hi;
  ASSERT_TRUE(s.knownBounds(&lo, &hi));
  EXPECT_EQ(lo, Index3(-5, -5, -5));
  EXPECT_EQ(hi, Index3(4, 4, 4));
  EXPECT_EQ(s.indexOf(Eigen::Vector3d(-0.001, 0.0, 0.049)), Index3(-1, 0, 0));
  EXPECT_NEAR(s.centre(Index3(-1, 0, 2)).x(), -0.025, 1e-12);
}

TEST(VoxelStore, AccessorAndNeighborhoodAgreeWithDirectLookup) {
  const VoxelStore s = randomScene(7);
  VoxelAccessor acc(s);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> c(-45, 45);
  for (int i = 0; i < 20000; ++i) {
    const Index3 v(c(rng), c(rng), c(rng));
    EXPECT_EQ(acc.state(v), s.state(v));
  }
  // Every voxel's 26 neighbours through the 27-block table equal the hash lookups.
  for (std::size_t slot = 0; slot < s.blockCount(); slot += 3) {
    const BlockNeighborhood nb = s.neighborhood(slot);
    const VoxelBlock& b = s.block(slot);
    for (int l = 0; l < kBlockVoxels; l += 7) {
      int count = 0;
      nb.forEachNeighbor(l, Connectivity::k26, [&](const std::array<int, 3>& o, VoxelState st) {
        EXPECT_EQ(st, s.state(b.voxelIndex(l) + Index3(o[0], o[1], o[2])));
        ++count;
      });
      EXPECT_EQ(count, 26);
      const Index3 c = localCoords(l);
      const std::uint32_t m = nb.occupancy27(c.x(), c.y(), c.z());
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const bool occ = (m >> ((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1))) & 1U;
            EXPECT_EQ(occ, s.state(b.voxelIndex(l) + Index3(dx, dy, dz)) == VoxelState::kOccupied);
          }
    }
  }
}

TEST(VoxelStore, ConnectivityPrefixesAreFacesThenEdgesThenCorners) {
  for (int i = 0; i < 26; ++i) {
    const auto& o = kNeighborOffsets[i];
    const int nonzero = (o[0] != 0) + (o[1] != 0) + (o[2] != 0);
    EXPECT_EQ(nonzero, i < 6 ? 1 : (i < 18 ? 2 : 3)) << i;
  }
}

TEST(VoxelStore, VersionsTrackChangedBlocks) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(31, 7, 7), VoxelState::kFree);  // blocks x = 0..3
  const std::uint64_t v = s.version();
  EXPECT_TRUE(s.changedSince(v).empty());
  s.setState(Index3(17, 1, 1), VoxelState::kOccupied);
  const auto changed = s.changedSince(v);
  ASSERT_EQ(changed.size(), 1u);
  EXPECT_EQ(s.block(changed[0]).index, Index3(2, 0, 0));
  EXPECT_EQ(s.changedSince(0).size(), 4u);
}

TEST(VoxelStore, ExposedVoxelsEqualSerialReference) {
  const VoxelStore s = randomScene(11, 60000, 30);
  EXPECT_EQ(s.exposedVoxels(), test::referenceExposed(s));
  VoxelStore solid(0.1);
  solid.fillBox(Index3(0, 0, 0), Index3(9, 9, 9), VoxelState::kOccupied);
  solid.refreshExposed();
  EXPECT_EQ(solid.exposedVoxels().size(), 1000u - 512u);  // all but the 8^3 interior
  solid.setState(Index3(0, 0, 0), VoxelState::kFree);
  EXPECT_THROW((void)solid.exposedVoxels(), std::logic_error);
  // Mostly occupied, with scattered Free and Unknown holes and one block emptied: a voxel is
  // exposed through one face or none, so every face across every block side counts.
  for (const std::uint32_t seed : {1u, 2u}) {
    VoxelStore dense(0.1);
    dense.fillBox(Index3(-20, -20, -20), Index3(19, 19, 19), VoxelState::kOccupied);
    dense.fillBox(Index3(0, 8, -8), Index3(7, 15, -1), VoxelState::kUnknown);  // a block emptied
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> c(-21, 20), st(0, 1);
    for (int i = 0; i < 3000; ++i)
      dense.setState(Index3(c(rng), c(rng), c(rng)), st(rng) == 0 ? VoxelState::kFree : VoxelState::kUnknown);
    dense.refreshExposed();
    EXPECT_EQ(dense.exposedVoxels(), test::referenceExposed(dense)) << "seed " << seed;
  }
}

TEST(VoxelStore, ExposedIdenticalForOneAndTwoThreads) {
  VoxelStore a = randomScene(5, 80000, 50);
  VoxelStore b = a;
  tbb::task_arena(1).execute([&] { a.refreshExposed(); });
  tbb::task_arena(2).execute([&] { b.refreshExposed(); });
  EXPECT_EQ(a.exposedVoxels(), b.exposedVoxels());
}

// A refresh after edits redoes only the edited blocks and their neighbours: its list and neighbour
// table equal those of a first refresh of the same blocks (a store that adopts them, same slots), over
// rounds of edits that add blocks, remove occupancy and fill boxes, for 1 and 2 threads.
TEST(VoxelStore, IncrementalRefreshEqualsFullRefresh) {
  for (int threads : {1, 2}) {
    tbb::task_arena(threads).execute([&] {
      VoxelStore s = randomScene(21, 20000, 30);
      std::mt19937 rng(7);
      std::uniform_int_distribution<int> c(-45, 45), st(0, 2), len(0, 6);
      for (int round = 0; round < 12; ++round) {
        // Every third round a few edits only: long runs of blocks keep their voxels and move.
        for (int i = 0; i < (round % 3 == 2 ? 3 : 300 * (round % 4 + 1)); ++i)
          s.setState(Index3(c(rng), c(rng), c(rng)), static_cast<VoxelState>(st(rng)));
        if (round == 7) {  // blocks adopted into a store that has some
          VoxelBlock b;
          b.index = Index3(-30, 20, 1);
          b.known.set(3);
          b.occupied.set(3);
          s.adoptBlocks({b});
        }
        const Index3 lo(c(rng), c(rng), c(rng));
        s.fillBox(lo, lo + Index3(len(rng), len(rng), len(rng)), static_cast<VoxelState>(st(rng)));
        if (round == 5) s.setState(Index3(4000, -3000, 200), VoxelState::kOccupied);  // a lone far block
        s.refreshExposed();
        VoxelStore full(s.resolution());
        full.adoptBlocks(s.blocks());
        full.refreshExposed();
        ASSERT_EQ(s.exposedVoxels(), full.exposedVoxels()) << "round " << round;
        ASSERT_EQ(s.exposedVoxels(), test::referenceExposed(s)) << "round " << round;
        ASSERT_TRUE(s.neighborTableReady());
        for (std::size_t slot = 0; slot < s.blockCount(); ++slot) {
          ASSERT_TRUE(s.exposedMask(slot) == full.exposedMask(slot)) << "slot " << slot;
          for (int i = 0; i < 27; ++i) ASSERT_EQ(s.neighborSlot(slot, i), full.neighborSlot(slot, i));
        }
      }
    });
  }
}

// moveKeptRanges, over the ranges keptSlotRanges finds between the rewritten slots, against a copy
// into a fresh array: random layouts whose kept runs shift both ways, arrays growing and shrinking,
// layouts gaining slots, two arrays of different types moved together.
TEST(MoveKeptRanges, EqualsCopyIntoAFreshLayout) {
  std::mt19937 rng(3);
  for (int round = 0; round < 300; ++round) {
    const std::size_t slots = rng() % 40, added = rng() % 3;
    std::vector<std::size_t> old_count(slots), new_count(slots + added), old_begin(slots + 1, 0),
        new_begin(slots + added + 1, 0);
    std::vector<std::uint8_t> keep(slots + added, 0);
    std::vector<std::size_t> rewritten;
    for (std::size_t s = 0; s < slots + added; ++s) {
      keep[s] = s < slots && rng() % 3 != 0;
      if (!keep[s]) rewritten.push_back(s);
      if (s < slots) {
        old_count[s] = rng() % 6;
        old_begin[s + 1] = old_begin[s] + old_count[s];
      }
      new_count[s] = keep[s] ? old_count[s] : rng() % 6;
      new_begin[s + 1] = new_begin[s] + new_count[s];
    }
    // The ranges hold every kept slot below `slots` and no rewritten one.
    const auto ranges = keptSlotRanges(slots, rewritten);
    std::vector<KeptRange> moves;
    std::size_t covered = 0;
    for (const auto& [first, last] : ranges) {
      ASSERT_LT(first, last);
      for (std::size_t s = first; s < last; ++s) ASSERT_TRUE(keep[s]) << "round " << round << " slot " << s;
      covered += last - first;
      moves.push_back({old_begin[first], new_begin[first], old_begin[last] - old_begin[first]});
    }
    ASSERT_EQ(covered + static_cast<std::size_t>(std::count_if(rewritten.begin(), rewritten.end(),
                                                               [&](std::size_t r) { return r < slots; })),
              slots);
    std::vector<Index3> a(old_begin[slots]);
    std::vector<int> b(old_begin[slots]);
    for (std::size_t i = 0; i < a.size(); ++i) {
      a[i] = Index3(static_cast<int>(i), round, 7);
      b[i] = static_cast<int>(i) * 3;
    }
    const std::vector<Index3> a0 = a;
    const std::vector<int> b0 = b;
    moveKeptRanges(moves, new_begin[slots + added], a, b);
    ASSERT_EQ(a.size(), new_begin[slots + added]);
    ASSERT_EQ(b.size(), new_begin[slots + added]);
    for (std::size_t s = 0; s < slots; ++s) {
      if (!keep[s]) continue;
      for (std::size_t k = 0; k < new_count[s]; ++k) {
        ASSERT_EQ(a[new_begin[s] + k], a0[old_begin[s] + k]) << "round " << round << " slot " << s;
        ASSERT_EQ(b[new_begin[s] + k], b0[old_begin[s] + k]) << "round " << round << " slot " << s;
      }
    }
  }
}

TEST(VoxelStore, ForEachBlockVisitsEveryBlockOnce) {
  const VoxelStore s = randomScene(9);
  std::vector<int> visits(s.blockCount(), 0);
  s.forEachBlock([&](const VoxelBlock&, std::size_t slot) { ++visits[slot]; }, true, 1);
  EXPECT_TRUE(std::all_of(visits.begin(), visits.end(), [](int v) { return v == 1; }));
}

TEST(VoxelStore, SameStatesIgnoresOrder) {
  VoxelStore a(0.1), b(0.1);
  a.setState(Index3(0, 0, 0), VoxelState::kFree);
  a.setState(Index3(100, 0, 0), VoxelState::kOccupied);
  b.setState(Index3(100, 0, 0), VoxelState::kOccupied);
  b.setState(Index3(0, 0, 0), VoxelState::kFree);
  EXPECT_TRUE(a.sameStates(b));
  b.setState(Index3(1, 0, 0), VoxelState::kFree);
  EXPECT_FALSE(a.sameStates(b));
}

// setStates is setState voxel by voxel: the same states, blocks in the same slots, the same blocks
// changed and the same exposed voxels, on voxels in runs of one block and scattered, with Unknown
// written to absent blocks (which creates none) and voxels written twice (the last state wins).
TEST(VoxelStore, SetStatesEqualsSetStateOneByOne) {
  for (const std::uint32_t seed : {1u, 2u, 3u}) {
    VoxelStore one = randomScene(seed, 3000, 30), batch = randomScene(seed, 3000, 30);
    std::mt19937 rng(seed + 10);
    std::uniform_int_distribution<int> c(-45, 45), st(0, 2), run(1, 12);
    std::vector<Index3> voxels;
    std::vector<VoxelState> states;
    while (voxels.size() < 4000) {
      // A run of neighbours (mostly one block), then a jump.
      const Index3 start(c(rng), c(rng), c(rng));
      for (int k = run(rng); k > 0; --k) {
        voxels.push_back(start + Index3(k % 3, (k / 3) % 2, 0));
        states.push_back(static_cast<VoxelState>(st(rng)));
      }
    }
    const std::uint64_t v_one = one.version(), v_batch = batch.version();
    for (std::size_t i = 0; i < voxels.size(); ++i) one.setState(voxels[i], states[i]);
    batch.setStates(voxels, states);
    EXPECT_TRUE(one.sameStates(batch));
    ASSERT_EQ(one.blockCount(), batch.blockCount());
    for (std::size_t s = 0; s < one.blockCount(); ++s) EXPECT_EQ(one.block(s).index, batch.block(s).index);
    EXPECT_EQ(one.changedSince(v_one), batch.changedSince(v_batch));
    one.refreshExposed();
    batch.refreshExposed();
    EXPECT_EQ(one.exposedVoxels(), batch.exposedVoxels());
  }
  // Nothing written: no new version, the exposed list stays current.
  VoxelStore s = randomScene(4, 200, 5);
  const std::uint64_t v = s.version();
  const std::vector<Index3> far{Index3(500, 500, 500)};
  const std::vector<VoxelState> unknown{VoxelState::kUnknown};
  s.setStates(far, unknown);
  EXPECT_EQ(s.version(), v);
  EXPECT_TRUE(s.exposedUpToDate());
  const std::vector<VoxelState> two(2, VoxelState::kFree);
  EXPECT_THROW(s.setStates(far, two), ParameterError);
}

}  // namespace
}  // namespace surfront
