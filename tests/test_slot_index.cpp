// SlotIndex (positions of a voxel list by block slot and bit rank) and selectVoxels: against serial
// references on stores large enough for several of their parallel ranges, threaded and not.
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/kernels/internal/surface_index.h>
#include <surfront/kernels/slot_index.h>

namespace surfront {
namespace {

// A store of random occupied and free voxels whose exposed list has more than 16,384 voxels (the
// scan range), so block runs straddle range borders.
VoxelStore randomStore(unsigned seed) {
  VoxelStore s(0.1);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> c(-40, 39);
  std::uniform_int_distribution<int> st(0, 2);
  for (int i = 0; i < 120000; ++i) {
    s.setState(Index3(c(rng), c(rng), c(rng)), st(rng) == 0 ? VoxelState::kFree : VoxelState::kOccupied);
  }
  s.refreshExposed();
  return s;
}

// Serial reference for find(): v's position in the list, or -1.
void expectIndexes(const VoxelStore& store, const std::vector<Index3>& listed, const SlotIndex& index) {
  std::vector<std::int64_t> position_of(store.blockCount() * kBlockVoxels, -1);
  for (std::size_t i = 0; i < listed.size(); ++i) {
    const std::int64_t slot = store.findSlot(blockIndexOf(listed[i]));
    ASSERT_GE(slot, 0);
    position_of[static_cast<std::size_t>(slot) * kBlockVoxels + static_cast<std::size_t>(localIndexOf(listed[i]))] =
        static_cast<std::int64_t>(i);
  }
  std::size_t found = 0;
  for (std::size_t slot = 0; slot < store.blockCount(); ++slot) {
    const VoxelBlock* b = &store.blocks()[slot];
    std::uint32_t count = 0;
    for (int l = 0; l < kBlockVoxels; ++l) {
      const std::int64_t expected = position_of[slot * kBlockVoxels + static_cast<std::size_t>(l)];
      ASSERT_EQ(index.find(b, l), expected) << "slot " << slot << " local " << l;
      EXPECT_EQ(index.contains(b, l), expected >= 0);
      count += expected >= 0 ? 1 : 0;
    }
    EXPECT_EQ(index.count(slot), count);
    EXPECT_EQ(index.empty(slot), count == 0);
    EXPECT_EQ(index.begin(slot), found) << "slot " << slot;  // lists here are in slot order
    found += count;
  }
  EXPECT_EQ(found, listed.size());
  EXPECT_EQ(index.size(), listed.size());
  EXPECT_EQ(index.find(nullptr, 0), -1);
}

TEST(SlotIndex, ExposedListMatchesReferenceThreadedAndSerial) {
  const VoxelStore store = randomStore(3);
  const std::vector<Index3>& exposed = store.exposedVoxels();
  ASSERT_GT(exposed.size(), 3u * 16384u);
  const SlotIndex threaded(store, exposed, true), serial(store, exposed, false);
  EXPECT_TRUE(threaded.builtFor(store));
  expectIndexes(store, exposed, threaded);
  expectIndexes(store, exposed, serial);
}

TEST(SlotIndex, SubsetInExposedOrderMatchesReference) {
  const VoxelStore store = randomStore(4);
  std::vector<Index3> subset;
  std::mt19937 rng(5);
  for (const Index3& v : store.exposedVoxels())
    if (rng() % 3 == 0) subset.push_back(v);
  expectIndexes(store, subset, SlotIndex(store, subset));
  expectIndexes(store, {}, SlotIndex(store, {}));
}

TEST(SlotIndex, FromMasksEqualsFromList) {
  const VoxelStore store = randomStore(8);
  // The store's exposed masks give the index of its exposed list.
  const SlotIndex of_masks = SlotIndex::ofMasks(store, store.exposedMasks());
  EXPECT_TRUE(of_masks.builtFor(store));
  expectIndexes(store, store.exposedVoxels(), of_masks);
  const ExposedIndex exposed(store);
  EXPECT_EQ(exposed.size(), store.exposedVoxels().size());
  for (std::size_t i = 0; i < store.exposedVoxels().size(); i += 97)
    EXPECT_EQ(exposed.find(store.exposedVoxels()[i]), static_cast<std::int64_t>(i));
  // Any masks: the list they describe, slot by slot.
  std::mt19937 rng(9);
  std::vector<BlockMask> masks(store.blockCount());
  std::vector<Index3> listed;
  for (std::size_t slot = 0; slot < store.blockCount(); ++slot)
    for (int l = 0; l < kBlockVoxels; ++l)
      if (rng() % 7 == 0) {
        masks[slot].set(l);
        listed.push_back(store.blocks()[slot].voxelIndex(l));
      }
  expectIndexes(store, listed, SlotIndex::ofMasks(store, masks));
  masks.pop_back();
  EXPECT_THROW((void)SlotIndex::ofMasks(store, masks), std::invalid_argument);
  VoxelStore edited = store;
  edited.setState(Index3(0, 0, 0), VoxelState::kUnknown);
  EXPECT_THROW(ExposedIndex{edited}, std::logic_error);
}

// An index edited in some slots, over a store that gained blocks since, equals the index built from
// the edited masks; edits out of order or out of range are refused.
TEST(SlotIndex, EditedEqualsRebuilt) {
  VoxelStore store = randomStore(10);
  std::mt19937 rng(11);
  auto randomMask = [&] {
    BlockMask m;
    for (int l = 0; l < kBlockVoxels; ++l)
      if (rng() % 5 == 0) m.set(l);
    return m;
  };
  // Half the slots empty, and slots 3 to 9; the index built from the list. The first round edits
  // slot 5 first, so an empty slot's position before it is read.
  std::vector<BlockMask> masks(store.blockCount());
  for (std::size_t s = 0; s < masks.size(); ++s)
    if (s < 3 || (s >= 10 && rng() % 2 == 0)) masks[s] = randomMask();
  std::vector<Index3> first_list;
  for (std::size_t s = 0; s < store.blockCount(); ++s)
    masks[s].forEachSet([&](int l) { first_list.push_back(store.blocks()[s].voxelIndex(l)); });
  SlotIndex index(store, first_list);
  for (int round = 0; round < 4; ++round) {
    // New blocks far from the others (round 0 adds none).
    for (int k = 0; k < round * 3; ++k) store.setState(Index3(200 + 9 * k, 100 * round, 0), VoxelState::kOccupied);
    store.refreshExposed();
    masks.resize(store.blockCount());
    std::vector<std::size_t> slots;
    std::vector<BlockMask> changed;
    for (std::size_t s = 0; s < store.blockCount(); ++s)
      if ((round == 0 && s == 5) || rng() % (round == 3 ? 1000 : 40) == 0 ||
          (s >= index.slotCount() && rng() % 2 == 0)) {
        slots.push_back(s);
        changed.push_back(round == 2 && slots.size() == 1 ? BlockMask{} : randomMask());
        masks[s] = changed.back();
      }
    index = SlotIndex::edited(store, std::move(index), slots, changed);
    EXPECT_TRUE(index.builtFor(store));
    std::vector<Index3> listed;
    for (std::size_t s = 0; s < store.blockCount(); ++s)
      masks[s].forEachSet([&](int l) { listed.push_back(store.blocks()[s].voxelIndex(l)); });
    expectIndexes(store, listed, index);
  }
  const std::vector<std::size_t> unordered{3, 1};
  const std::vector<BlockMask> two(2);
  EXPECT_THROW((void)SlotIndex::edited(store, SlotIndex::ofMasks(store, masks), unordered, two), std::invalid_argument);
  const std::vector<std::size_t> outside{store.blockCount()};
  EXPECT_THROW((void)SlotIndex::edited(store, SlotIndex::ofMasks(store, masks), outside, std::span(two).first(1)),
               std::invalid_argument);
  EXPECT_THROW((void)SlotIndex::edited(store, SlotIndex::ofMasks(store, masks), outside, two), std::invalid_argument);
  const VoxelStore smaller = randomStore(8);
  ASSERT_LT(smaller.blockCount(), store.blockCount());
  EXPECT_THROW((void)SlotIndex::edited(smaller, SlotIndex::ofMasks(store, masks), {}, {}), std::invalid_argument);
}

// The exposed list's index, edited after the store's edits in the slots whose exposed voxels changed
// (and the new blocks'), finds every voxel where a fresh one does.
TEST(SlotIndex, EditedExposedIndexEqualsFresh) {
  VoxelStore store = randomStore(12);
  ExposedIndex index(store);
  std::mt19937 rng(13);
  std::uniform_int_distribution<int> c(-40, 39);
  for (int round = 0; round < 3; ++round) {
    const std::vector<BlockMask> before = store.exposedMasks();
    for (int k = 0; k < 200; ++k) store.setState(Index3(c(rng), c(rng), c(rng)), VoxelState::kFree);
    store.setState(Index3(300 + 20 * round, 0, 0), VoxelState::kOccupied);
    store.refreshExposed();
    std::vector<std::size_t> reread;
    for (std::size_t s = 0; s < store.blockCount(); ++s)
      if (s >= before.size() || !(before[s] == store.exposedMasks()[s])) reread.push_back(s);
    ASSERT_GT(reread.size(), 1u);
    index = ExposedIndex::edited(store, std::move(index), reread);
    EXPECT_EQ(index.size(), store.exposedVoxels().size());
    expectIndexes(store, store.exposedVoxels(), index.slots());
  }
}

// The first i >= from with exposed[i - 1] and exposed[i] in one block.
std::size_t pairInOneBlockFrom(const std::vector<Index3>& exposed, std::size_t from) {
  std::size_t i = from;
  while (i < exposed.size() && blockIndexOf(exposed[i - 1]) != blockIndexOf(exposed[i])) ++i;
  return i;
}

TEST(SlotIndex, RejectsListsNotInExposedOrder) {
  const VoxelStore store = randomStore(6);
  const std::vector<Index3>& exposed = store.exposedVoxels();
  ASSERT_GT(exposed.size(), 3u * 16384u);
  // Two voxels of one block swapped: far into the list, and with the second exactly at the start of
  // a scan range (16,384 voxels each), which compares it with the last voxel of the range before.
  for (const std::size_t from : {std::size_t{20001}, std::size_t{2 * 16384}}) {
    const std::size_t i = pairInOneBlockFrom(exposed, from);
    ASSERT_LT(i, exposed.size());
    if (from == 2 * 16384) {
      ASSERT_EQ(i, from) << "the test store no longer has a block across the border";
    }
    std::vector<Index3> swapped = exposed;
    std::swap(swapped[i - 1], swapped[i]);
    EXPECT_THROW(SlotIndex(store, swapped), std::invalid_argument) << i;
    EXPECT_THROW(SlotIndex(store, swapped, false), std::invalid_argument) << i;
  }
  const std::size_t i = pairInOneBlockFrom(exposed, 20001);
  // A duplicate.
  std::vector<Index3> duplicated = exposed;
  duplicated.insert(duplicated.begin() + static_cast<std::ptrdiff_t>(i), exposed[i]);
  EXPECT_THROW(SlotIndex(store, duplicated), std::invalid_argument);
  // One block's voxels in two runs: its first voxel moved to the end of the list.
  std::vector<Index3> split(exposed.begin() + 1, exposed.end());
  split.push_back(exposed.front());
  ASSERT_EQ(blockIndexOf(exposed[0]), blockIndexOf(exposed[1]));
  EXPECT_THROW(SlotIndex(store, split), std::invalid_argument);
  EXPECT_THROW(SlotIndex(store, split, false), std::invalid_argument);
  // A voxel outside every block.
  std::vector<Index3> outside = exposed;
  outside.push_back(Index3(1000, 1000, 1000));
  EXPECT_THROW(SlotIndex(store, outside), std::invalid_argument);
  EXPECT_THROW(SlotIndex(store, outside, false), std::invalid_argument);
}

TEST(SelectVoxels, EqualsSerialLoopThreadedAndSerial) {
  std::mt19937 rng(7);
  // One range, exactly one range, one voxel into a second range, several ranges.
  for (const std::size_t n : {std::size_t{0}, std::size_t{1000}, std::size_t{16384}, std::size_t{16385},
                              std::size_t{70001}}) {
    std::vector<Index3> voxels(n);
    std::vector<Eigen::Vector3f> normals(n);
    std::vector<std::uint8_t> flags(n);
    for (std::size_t i = 0; i < n; ++i) {
      voxels[i] = Index3(static_cast<int>(i), -static_cast<int>(i), 3);
      normals[i] = Eigen::Vector3f(static_cast<float>(i), 0.5f, -1.0f);
      flags[i] = static_cast<std::uint8_t>(rng() % 4 == 0 ? rng() % 255 + 1 : 0);
    }
    VoxelSet expected;
    for (std::size_t i = 0; i < n; ++i) {
      if (flags[i] == 0) continue;
      expected.voxels.push_back(voxels[i]);
      expected.normals.push_back(normals[i]);
    }
    for (const bool threaded : {true, false}) {
      const VoxelSet got = selectVoxels(voxels, normals, flags, threaded);
      EXPECT_EQ(got.voxels, expected.voxels) << n;
      EXPECT_EQ(got.normals, expected.normals) << n;
    }
  }
}

}  // namespace
}  // namespace surfront
