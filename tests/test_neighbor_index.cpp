#include <algorithm>
#include <map>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/kernels/internal/neighbor_index.h>

namespace surfront {
namespace {

// Random distinct voxels in a box that straddles block borders and the origin (negative indices).
std::vector<Index3> randomVoxels(std::size_t count, int half_side, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> coord(-half_side, half_side - 1);
  std::map<std::array<int, 3>, bool> seen;
  std::vector<Index3> out;
  while (out.size() < count) {
    const Index3 v(coord(rng), coord(rng), coord(rng));
    if (seen.emplace(std::array<int, 3>{v.x(), v.y(), v.z()}, true).second) out.push_back(v);
  }
  return out;
}

// Serial reference: every offset of kNeighborOffsets, in order, looked up in a std::map.
std::vector<std::pair<int, std::size_t>> referenceNeighbors(const std::vector<Index3>& voxels,
                                                            const std::map<std::array<int, 3>, std::size_t>& where,
                                                            std::size_t i) {
  std::vector<std::pair<int, std::size_t>> out;
  for (int k = 0; k < 26; ++k) {
    const auto& o = kNeighborOffsets[k];
    const Index3 q = voxels[i] + Index3(o[0], o[1], o[2]);
    const auto it = where.find({q.x(), q.y(), q.z()});
    if (it != where.end()) out.emplace_back(k, it->second);
  }
  return out;
}

void expectMatchesReference(const std::vector<Index3>& voxels) {
  std::map<std::array<int, 3>, std::size_t> where;
  for (std::size_t i = 0; i < voxels.size(); ++i) where[{voxels[i].x(), voxels[i].y(), voxels[i].z()}] = i;
  const NeighborIndex threaded(voxels, true), serial(voxels, false);
  ASSERT_EQ(threaded.size(), voxels.size());
  std::size_t total = 0;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const auto expected = referenceNeighbors(voxels, where, i);
    std::vector<std::pair<int, std::size_t>> got_t, got_s;
    threaded.forEachNeighbor(i, [&](int k, std::size_t j) { got_t.emplace_back(k, j); });
    serial.forEachNeighbor(i, [&](int k, std::size_t j) { got_s.emplace_back(k, j); });
    ASSERT_EQ(got_t, expected) << "voxel " << i << " at " << voxels[i].transpose();
    ASSERT_EQ(got_s, expected);
    EXPECT_EQ(threaded.find(voxels[i]), static_cast<std::int64_t>(i));
    total += expected.size();
  }
  EXPECT_GT(total, 0u);
}

TEST(NeighborIndex, DenseSetMatchesReference) { expectMatchesReference(randomVoxels(3000, 10, 1)); }

TEST(NeighborIndex, SparseSetMatchesReference) { expectMatchesReference(randomVoxels(2000, 40, 2)); }

TEST(NeighborIndex, FullCubeAcrossBlockCornerHasAllNeighbours) {
  // A 4^3 cube centred on a corner shared by eight blocks: its inner voxels have all 26 neighbours.
  std::vector<Index3> voxels;
  for (int z = -2; z < 2; ++z)
    for (int y = -2; y < 2; ++y)
      for (int x = -2; x < 2; ++x) voxels.emplace_back(x + 8, y - 8, z);
  expectMatchesReference(voxels);
  const NeighborIndex index(voxels);
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Index3 r = voxels[i] - Index3(8, -8, 0);
    if ((r.array() == -2).any() || (r.array() == 1).any()) continue;
    int count = 0;
    index.forEachNeighbor(i, [&](int, std::size_t) { ++count; });
    EXPECT_EQ(count, 26);
  }
}

TEST(NeighborIndex, AbsentVoxelsAreNotFound) {
  const std::vector<Index3> voxels = {Index3(0, 0, 0), Index3(7, 7, 7), Index3(8, 8, 8)};
  const NeighborIndex index(voxels);
  EXPECT_EQ(index.find(Index3(1, 0, 0)), -1);
  EXPECT_EQ(index.find(Index3(100, -100, 5)), -1);
  std::vector<std::size_t> near_corner;
  index.forEachNeighbor(1, [&](int, std::size_t j) { near_corner.push_back(j); });
  EXPECT_EQ(near_corner, std::vector<std::size_t>{2});  // (8, 8, 8) is diagonal to (7, 7, 7)
}

TEST(NeighborIndex, DuplicatesAreRejected) {
  const std::vector<Index3> voxels = {Index3(1, 2, 3), Index3(4, 5, 6), Index3(1, 2, 3)};
  EXPECT_THROW(NeighborIndex{voxels}, std::invalid_argument);
}

TEST(NeighborIndex, BuiltInAnotherOrderAnswersForTheCallersOrder) {
  // The index of a shuffled list, built from the list in its original order with each voxel's
  // position in the shuffled one: the same answers as the index built from the shuffled list.
  const std::vector<Index3> original = randomVoxels(2500, 20, 3);
  std::vector<std::uint32_t> at(original.size());
  for (std::uint32_t i = 0; i < at.size(); ++i) at[i] = i;
  std::shuffle(at.begin(), at.end(), std::mt19937(4));
  std::vector<Index3> shuffled(original.size());
  for (std::size_t i = 0; i < original.size(); ++i) shuffled[at[i]] = original[i];
  expectMatchesReference(shuffled);
  const NeighborIndex direct(shuffled), built(original, at), serial(original, at, false);
  ASSERT_EQ(built.size(), shuffled.size());
  for (std::size_t i = 0; i < shuffled.size(); ++i) {
    std::vector<std::pair<int, std::size_t>> want, got, got_serial;
    direct.forEachNeighbor(i, [&](int k, std::size_t j) { want.emplace_back(k, j); });
    built.forEachNeighbor(i, [&](int k, std::size_t j) { got.emplace_back(k, j); });
    serial.forEachNeighbor(i, [&](int k, std::size_t j) { got_serial.emplace_back(k, j); });
    ASSERT_EQ(got, want) << i;
    ASSERT_EQ(got_serial, want) << i;
    EXPECT_EQ(built.neighborMask(i), direct.neighborMask(i));
    EXPECT_EQ(built.find(shuffled[i]), static_cast<std::int64_t>(i));
  }
}

TEST(NeighborIndex, BadPositionsAreRejected) {
  const std::vector<Index3> voxels = {Index3(1, 2, 3), Index3(4, 5, 6), Index3(9, 2, 3)};
  const std::vector<std::uint32_t> repeated = {0, 2, 0}, beyond = {0, 1, 3}, short_list = {0, 1};
  EXPECT_THROW(NeighborIndex(voxels, repeated), std::invalid_argument);
  EXPECT_THROW(NeighborIndex(voxels, beyond), std::invalid_argument);
  EXPECT_THROW(NeighborIndex(voxels, short_list), std::invalid_argument);
  // Same local index in two blocks, one position given twice.
  const std::vector<Index3> same_local = {Index3(1, 2, 3), Index3(9, 2, 3)};
  const std::vector<std::uint32_t> twice = {1, 1};
  EXPECT_THROW(NeighborIndex(same_local, twice), std::invalid_argument);
}

TEST(NeighborIndex, EmptyList) {
  const NeighborIndex index(std::vector<Index3>{});
  EXPECT_EQ(index.size(), 0u);
  EXPECT_EQ(index.find(Index3::Zero()), -1);
}

}  // namespace
}  // namespace surfront
