#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTreeStamped.h>
#include <tbb/task_arena.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>
#include <surfront/sim/box_world.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::TempDir;

octomap::OcTreeKey keyOf(const Index3& v) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(v.x() + kOctomapKeyOffset),
                            static_cast<octomap::key_type>(v.y() + kOctomapKeyOffset),
                            static_cast<octomap::key_type>(v.z() + kOctomapKeyOffset));
}

VoxelState octomapState(const octomap::OcTree& tree, const Index3& v) {
  const octomap::OcTreeNode* n = tree.search(keyOf(v));
  if (n == nullptr) return VoxelState::kUnknown;
  return tree.isNodeOccupied(n) ? VoxelState::kOccupied : VoxelState::kFree;
}

// A tree with pruned leaves of several sizes around the origin: a free 64^3 cube (prunes to one depth-10
// leaf), an occupied 16^3 cube inside it, a free slab across negative keys, and scattered voxels.
template <class TREE>
void fillProcedural(TREE& tree) {
  auto set = [&](int x, int y, int z, bool occ) {
    tree.setNodeValue(keyOf(Index3(x, y, z)), occ ? tree.getClampingThresMaxLog() : tree.getClampingThresMinLog(), true);
  };
  for (int z = 0; z < 64; ++z)
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) set(x, y, z, x >= 16 && x < 32 && y >= 16 && y < 32 && z >= 16 && z < 32);
  for (int z = -3; z < 0; ++z)
    for (int y = -40; y < 10; ++y)
      for (int x = -40; x < 10; ++x) set(x, y, z, false);
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> c(-200, 200);
  for (int i = 0; i < 3000; ++i) set(c(rng), c(rng), c(rng), i % 3 == 0);
  tree.updateInnerOccupancy();
  tree.prune();
}

TEST(OctomapIo, ProceduralTreeExpandsToReferenceCounts) {
  octomap::OcTree tree(0.1);
  fillProcedural(tree);
  const VoxelStore s = fromOctree(tree);
  const test::LeafCounts ref = test::referenceCounts(tree);
  EXPECT_EQ(s.occupiedCount(), ref.occupied);
  EXPECT_EQ(s.freeCount(), ref.free);
  EXPECT_TRUE(s.sameStates(test::referenceStoreFromLeaves(tree)));
}

TEST(OctomapIo, ConversionIdenticalForOneAndTwoThreads) {
  octomap::OcTree tree(0.1);
  fillProcedural(tree);
  std::optional<VoxelStore> a, b;
  tbb::task_arena(1).execute([&] { a.emplace(fromOctree(tree)); });
  tbb::task_arena(2).execute([&] { b.emplace(fromOctree(tree)); });
  ASSERT_EQ(a->blockCount(), b->blockCount());
  for (std::size_t i = 0; i < a->blockCount(); ++i) {
    EXPECT_EQ(a->block(i).index, b->block(i).index);
    EXPECT_EQ(a->block(i).known, b->block(i).known);
    EXPECT_EQ(a->block(i).occupied, b->block(i).occupied);
  }
  EXPECT_EQ(a->exposedVoxels(), b->exposedVoxels());
}

TEST(OctomapIo, BtRoundTripKeepsEveryVoxel) {
  octomap::OcTree tree(0.1);
  fillProcedural(tree);
  const VoxelStore s = fromOctree(tree);
  TempDir d;
  writeBt(s, d.file("round.bt"));
  // OctoMap itself reads what we wrote.
  octomap::OcTree back(0.1);
  ASSERT_TRUE(back.readBinary(d.file("round.bt")));
  EXPECT_TRUE(fromOctree(back).sameStates(s));
  const auto via_octree = toOctree(s);
  EXPECT_TRUE(fromOctree(*via_octree).sameStates(s));
  EXPECT_TRUE(loadMap(d.file("round.bt")).store.sameStates(s));
}

TEST(OctomapIo, EmptyStoreWritesAnEmptyMap) {
  VoxelStore empty(0.2);
  TempDir d;
  writeBt(empty, d.file("empty.bt"));
  const LoadedMap m = loadMap(d.file("empty.bt"));
  EXPECT_EQ(m.store.blockCount(), 0u);
  EXPECT_DOUBLE_EQ(m.store.resolution(), 0.2);
}

TEST(OctomapIo, ReadsOtFilesOfEachTreeType) {
  TempDir d;
  octomap::OcTree plain(0.1);
  fillProcedural(plain);
  const VoxelStore expected = fromOctree(plain);
  {
    ASSERT_TRUE(plain.write(d.file("plain.ot")));
    const LoadedMap m = loadMap(d.file("plain.ot"));
    EXPECT_EQ(m.tree_type, "OcTree");
    EXPECT_TRUE(m.store.sameStates(expected));
  }
  {
    octomap::ColorOcTree color(0.1);
    fillProcedural(color);
    color.setNodeColor(keyOf(Index3(20, 20, 20)), 10, 200, 30);
    ASSERT_TRUE(color.write(d.file("color.ot")));
    const LoadedMap m = loadMap(d.file("color.ot"));
    EXPECT_EQ(m.tree_type, "ColorOcTree");
    EXPECT_TRUE(m.store.sameStates(expected));
    // A .bt written by a ColorOcTree names ColorOcTree in its header; it reads as occupancy.
    ASSERT_TRUE(color.writeBinary(d.file("color.bt")));
    const LoadedMap mb = loadMap(d.file("color.bt"));
    EXPECT_EQ(mb.tree_type, "ColorOcTree");
    EXPECT_TRUE(mb.store.sameStates(expected));
  }
  {
    octomap::OcTreeStamped stamped(0.1);
    fillProcedural(stamped);
    ASSERT_TRUE(stamped.write(d.file("stamped.ot")));
    const LoadedMap m = loadMap(d.file("stamped.ot"));
    EXPECT_EQ(m.tree_type, "OcTreeStamped");
    EXPECT_TRUE(m.store.sameStates(expected));
  }
}

TEST(OctomapIo, DemoMapHasSurfacesFreeAndUnknown) {
  const auto tree = makeDemoOctree(0.1);
  const VoxelStore s = fromOctree(*tree);
  EXPECT_GT(s.occupiedCount(), 500u);
  EXPECT_GT(s.freeCount(), 5000u);
  EXPECT_FALSE(s.exposedVoxels().empty());
  EXPECT_EQ(s.state(s.indexOf(Eigen::Vector3d(7.5, 5.5, 2.0))), VoxelState::kUnknown);
}

// --- real maps -----------------------------------------------------------------------------------

class RealMap : public ::testing::TestWithParam<std::string> {};

TEST_P(RealMap, MatchesOctomapLeavesAndSearch) {
  SURFRONT_SKIP_UNSELECTED_MAP(GetParam());
  SURFRONT_DATA_OR_SKIP(path, "maps/" + GetParam());
  const auto abstract = readOctree(path);
  const auto* tree = dynamic_cast<const octomap::OcTree*>(abstract.get());
  ASSERT_NE(tree, nullptr);
  const VoxelStore s = fromOctree(*tree);
  const test::LeafCounts ref = test::referenceCounts(*tree);
  EXPECT_EQ(s.occupiedCount(), ref.occupied);
  EXPECT_EQ(s.freeCount(), ref.free);
  EXPECT_EQ(s.exposedVoxels().size(), test::referenceExposed(s).size());

  // 200,000 random keys: half inside the known bounds, half near occupied voxels.
  Index3 lo, hi;
  ASSERT_TRUE(s.knownBounds(&lo, &hi));
  std::mt19937 rng(42);
  std::uniform_int_distribution<int> dx(lo.x() - 2, hi.x() + 2), dy(lo.y() - 2, hi.y() + 2),
      dz(lo.z() - 2, hi.z() + 2), jitter(-2, 2);
  const auto& exposed = s.exposedVoxels();
  std::uniform_int_distribution<std::size_t> pick(0, exposed.size() - 1);
  VoxelAccessor acc(s);
  int mismatches = 0;
  for (int i = 0; i < 200000; ++i) {
    const Index3 v = (i % 2 == 0) ? Index3(dx(rng), dy(rng), dz(rng))
                                  : Index3(exposed[pick(rng)] + Index3(jitter(rng), jitter(rng), jitter(rng)));
    if (acc.state(v) != octomapState(*tree, v)) ++mismatches;
  }
  EXPECT_EQ(mismatches, 0);
}

TEST_P(RealMap, BtRoundTripAndThreadsAgree) {
  SURFRONT_SKIP_UNSELECTED_MAP(GetParam());
  SURFRONT_DATA_OR_SKIP(path, "maps/" + GetParam());
  const auto tree = readOctree(path);
  std::optional<VoxelStore> one, two;
  tbb::task_arena(1).execute([&] { one.emplace(fromOctree(*tree)); });
  tbb::task_arena(2).execute([&] { two.emplace(fromOctree(*tree)); });
  ASSERT_EQ(one->blockCount(), two->blockCount());
  bool identical = true;
  for (std::size_t i = 0; i < one->blockCount() && identical; ++i) {
    identical = one->block(i).index == two->block(i).index && one->block(i).known == two->block(i).known &&
                one->block(i).occupied == two->block(i).occupied;
  }
  EXPECT_TRUE(identical);
  TempDir d;
  writeBt(*one, d.file("copy.bt"));
  EXPECT_TRUE(loadMap(d.file("copy.bt")).store.sameStates(*one));
}

TEST_P(RealMap, SerialReferenceStoreIsIdentical) {
  SURFRONT_SKIP_UNSELECTED_MAP(GetParam());
  SURFRONT_DATA_OR_SKIP(path, "maps/" + GetParam());
  const auto abstract = readOctree(path);
  const auto& tree = dynamic_cast<const octomap::OcTree&>(*abstract);
  EXPECT_TRUE(fromOctree(tree).sameStates(test::referenceStoreFromLeaves(tree)));
}

INSTANTIATE_TEST_SUITE_P(Maps, RealMap, ::testing::ValuesIn(test::realMapNames()),
                         [](const auto& info) {
                           std::string n = info.param;
                           return n.substr(0, n.find('.'));
                         });

// --- bad input -------------------------------------------------------------------------------------

std::string validBt() {
  octomap::OcTree tree(0.1);
  fillProcedural(tree);
  return encodeBt(fromOctree(tree));
}

// Expects loadMap(path) to throw IoError whose message names the path and contains `what`.
void expectIoError(const std::string& path, const std::string& what) {
  try {
    (void)loadMap(path);
    FAIL() << "no error for " << path;
  } catch (const IoError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  }
}

TEST(OctomapIoErrors, MissingEmptyDirectoryAndForeignFiles) {
  TempDir d;
  expectIoError(d.file("nope.bt"), "no such file");
  test::writeBytes(d.file("empty.bt"), "");
  expectIoError(d.file("empty.bt"), "empty");
  expectIoError(d.path(), "directory");
  test::writeBytes(d.file("text.bt"), "hello world\nthis is not a map\n");
  expectIoError(d.file("text.bt"), "not an OctoMap file");
  test::writeBytes(d.file("png.bt"), std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16));
  expectIoError(d.file("png.bt"), "not an OctoMap file");
}

TEST(OctomapIoErrors, BadHeaders) {
  TempDir d;
  const std::string head = "# Octomap OcTree binary file\n";
  const std::string data = validBt().substr(validBt().find("data\n") + 5);
  auto with = [&](const std::string& name, const std::string& header) {
    test::writeBytes(d.file(name), head + header + "data\n" + data);
    return d.file(name);
  };
  expectIoError(with("res0.bt", "id OcTree\nsize 10\nres 0\n"), "'res'");
  expectIoError(with("resneg.bt", "id OcTree\nsize 10\nres -0.1\n"), "'res'");
  expectIoError(with("resnan.bt", "id OcTree\nsize 10\nres nan\n"), "'res'");
  expectIoError(with("resinf.bt", "id OcTree\nsize 10\nres inf\n"), "'res'");
  expectIoError(with("resword.bt", "id OcTree\nsize 10\nres fine\n"), "'res'");
  expectIoError(with("nores.bt", "id OcTree\nsize 10\n"), "no 'res'");
  expectIoError(with("noid.bt", "size 10\nres 0.1\n"), "no 'id'");
  expectIoError(with("badsize.bt", "id OcTree\nsize -5\nres 0.1\n"), "'size'");
  expectIoError(with("huge.bt", "id OcTree\nsize 4000000000\nres 0.1\n"), "cannot hold");
  expectIoError(with("type.bt", "id CountingOcTree\nsize 10\nres 0.1\n"), "unsupported tree type");
  test::writeBytes(d.file("nodata.bt"), head + "id OcTree\nsize 3\nres 0.1\n");
  expectIoError(d.file("nodata.bt"), "no 'data' line");
}

TEST(OctomapIoErrors, TruncatedAndCorruptData) {
  TempDir d;
  const std::string bt = validBt();
  for (double frac : {0.99, 0.5, 0.1}) {
    const std::size_t data_at = bt.find("data\n") + 5;
    const std::size_t cut = data_at + static_cast<std::size_t>((bt.size() - data_at) * frac);
    test::writeBytes(d.file("cut.bt"), bt.substr(0, cut));
    expectIoError(d.file("cut.bt"), "truncated");
  }
  // A header whose size is smaller than the data's node count.
  test::writeBytes(d.file("short.bt"), "# Octomap OcTree binary file\nid OcTree\nsize 3\nres 0.1\ndata\n" +
                                           bt.substr(bt.find("data\n") + 5));
  expectIoError(d.file("short.bt"), "holds more");
  // 16 nested inner nodes: the 16th level cannot have children.
  std::string deep;
  for (int i = 0; i < 17; ++i) deep += std::string("\x03\x00", 2);
  test::writeBytes(d.file("deep.bt"), "# Octomap OcTree binary file\nid OcTree\nsize 18\nres 0.1\ndata\n" + deep);
  expectIoError(d.file("deep.bt"), "depth 16");
  // A truncated .ot.
  octomap::OcTree tree(0.1);
  fillProcedural(tree);
  ASSERT_TRUE(tree.write(d.file("full.ot")));
  const std::string ot = readFile(d.file("full.ot"));
  test::writeBytes(d.file("cut.ot"), ot.substr(0, ot.size() / 2));
  expectIoError(d.file("cut.ot"), "truncated");
}

TEST(OctomapIoErrors, HostileHeaderNeverAllocatesWhatTheFileCannotBack) {
  TempDir d;
  // Two bytes: a root whose eight children are free leaves -- the whole 65536^3 key space.
  test::writeBytes(d.file("all_free.bt"),
                   std::string("# Octomap OcTree binary file\nid OcTree\nsize 9\nres 0.1\ndata\n") +
                       std::string("\x55\x55", 2));
  try {
    (void)loadMap(d.file("all_free.bt"));
    FAIL() << "a map of 2^39 blocks was accepted";
  } catch (const LimitError& e) {
    EXPECT_NE(std::string(e.what()).find("estimated"), std::string::npos) << e.what();
  }
  LoadOptions tiny;
  tiny.max_memory_bytes = 1024;
  test::writeBytes(d.file("ok.bt"), validBt());
  EXPECT_THROW((void)loadMap(d.file("ok.bt"), tiny), LimitError);
  EXPECT_NO_THROW((void)loadMap(d.file("ok.bt")));
}

TEST(AtomicFile, ReplacesAndLeavesNoTemporaries) {
  TempDir d;
  writeFileAtomic(d.file("a.txt"), "first");
  writeFileAtomic(d.file("a.txt"), "second");
  EXPECT_EQ(readFile(d.file("a.txt")), "second");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(d.path())) ++entries;
  EXPECT_EQ(entries, 1);
  EXPECT_THROW(writeFileAtomic(d.file("missing_dir/a.txt"), "x"), IoError);
  EXPECT_THROW(writeFileAtomic(d.path(), "x"), IoError);
}

}  // namespace
}  // namespace surfront
