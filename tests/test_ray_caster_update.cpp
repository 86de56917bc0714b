// ExactRayCaster::update: a caster brought up to date after edits of its store answers every query as
// a caster made new on the edited store, in both lane modes, both ignore modes, with and without a
// range, for any thread count; on hand-made stores edited in rounds and on a real map.

#include <cstdint>
#include <random>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/octomap_types.h>
#include <tbb/task_arena.h>

#include <surfront/map/octomap_io.h>
#include <surfront/map/voxel_store.h>
#include <surfront/visibility/exact_ray_caster.h>
#include "test_utils.h"

namespace surfront {
namespace {

using octomap::point3d;

// The lane modes this CPU runs: the scalar loop, and the AVX-512 lanes where it has them.
std::vector<RayLanes> laneModes() {
  std::vector<RayLanes> modes = {RayLanes::kScalar};
  if (rayLanesAvailable(RayLanes::kAvx512)) modes.push_back(RayLanes::kAvx512);
  return modes;
}

// Random rays over a store: origins in free voxels (most), anywhere in the box of the known voxels
// and a margin around it, or on cell corners; Gaussian or lattice directions; short ranges (the
// lanes' rays), long ones, and no range (the scalar loop's).
std::vector<RayQuery> makeQueries(const VoxelStore& store, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<std::size_t> free_slots;
  for (std::size_t s = 0; s < store.blockCount(); ++s) {
    const VoxelBlock& b = store.block(s);
    if (b.known.count() > b.occupied.count()) free_slots.push_back(s);
  }
  Index3 lo = Index3::Zero();
  Index3 hi = Index3::Zero();
  (void)store.knownBounds(&lo, &hi);
  lo -= Index3::Constant(8);
  hi += Index3::Constant(8);
  const double res = store.resolution();
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  std::uniform_int_distribution<int> comp(-1, 1);
  std::vector<RayQuery> q(n);
  for (RayQuery& r : q) {
    Index3 v = Index3::Zero();
    const double kind = u01(rng);
    if (kind < 0.7 && !free_slots.empty()) {
      std::uniform_int_distribution<std::size_t> pick(0, free_slots.size() - 1);
      std::uniform_int_distribution<int> local(0, kBlockVoxels - 1);
      for (;;) {
        const VoxelBlock& b = store.block(free_slots[pick(rng)]);
        const int l = local(rng);
        if (b.state(l) == VoxelState::kFree) {
          v = b.voxelIndex(l);
          break;
        }
      }
    } else {
      for (int a = 0; a < 3; ++a) v[a] = std::uniform_int_distribution<int>(lo[a], hi[a])(rng);
    }
    const bool lattice = u01(rng) < 0.15;
    for (int a = 0; a < 3; ++a) {
      r.origin[a] = static_cast<float>((v[a] + (lattice ? 0.0 : u01(rng))) * res);
      r.direction[a] = lattice ? static_cast<float>(comp(rng)) : gauss(rng);
    }
    if (r.direction.isZero()) r.direction = Eigen::Vector3f(1.0f, 0.0f, 1.0f);
    const double len = u01(rng);
    r.max_range = len < 0.6 ? 0.1 + 3.4 * u01(rng) : (len < 0.92 ? 3.5 + 30.0 * u01(rng) : -1.0);
  }
  return q;
}

// `updated` answers as a caster made new on `store` with the same lanes: castRays in both ignore
// modes, and castRay on each ray (with an `end` that a cast leaving it alone keeps), the same
// answers and end points; the same table and lanes decisions.
void expectSameAsFresh(const VoxelStore& store, const ExactRayCaster& updated, RayLanes lanes,
                       std::span<const RayQuery> q, const std::string& what) {
  const ExactRayCaster fresh(store, lanes);
  EXPECT_EQ(updated.denseBlockTable(), fresh.denseBlockTable()) << what;
  EXPECT_EQ(updated.usesLanes(), fresh.usesLanes()) << what;
  for (const bool ignore : {false, true}) {
    const std::vector<RayAnswer> a = updated.castRays(q, ignore);
    const std::vector<RayAnswer> b = fresh.castRays(q, ignore);
    ASSERT_EQ(a.size(), q.size());
    std::size_t batch_differ = 0;
    std::size_t single_differ = 0;
    for (std::size_t i = 0; i < q.size(); ++i) {
      if (a[i].hit != b[i].hit || a[i].end != b[i].end) {
        if (batch_differ++ < 5) {
          ADD_FAILURE() << what << ", ignore " << ignore << ": castRays differs on ray " << i;
        }
      }
      point3d e1(7, 7, 7);
      point3d e2(7, 7, 7);
      const bool h1 = updated.castRay(toPoint3d(q[i].origin), toPoint3d(q[i].direction), e1, ignore,
                                      q[i].max_range);
      const bool h2 = fresh.castRay(toPoint3d(q[i].origin), toPoint3d(q[i].direction), e2, ignore,
                                    q[i].max_range);
      if (h1 != h2 || !(e1 == e2)) {
        if (single_differ++ < 5) {
          ADD_FAILURE() << what << ", ignore " << ignore << ": castRay differs on ray " << i;
        }
      }
    }
    EXPECT_EQ(batch_differ, 0u) << what << ", ignore " << ignore;
    EXPECT_EQ(single_differ, 0u) << what << ", ignore " << ignore;
  }
}

// The casters of each lane mode, each made once and brought up to date after every round.
struct UpdatedCasters {
  std::vector<RayLanes> modes = laneModes();
  std::vector<ExactRayCaster> casters;

  explicit UpdatedCasters(const VoxelStore& store) {
    for (const RayLanes m : modes) casters.emplace_back(store, m);
  }

  // After an edit of `store`: casting throws until update(), which reads the changed blocks; then
  // each caster answers as a new one.
  void updateAndCompare(const VoxelStore& store, std::uint64_t before, std::size_t rays,
                        std::uint64_t seed, const std::string& what) {
    const std::size_t changed = store.changedSince(before).size();
    const std::vector<RayQuery> q = makeQueries(store, rays, seed);
    for (std::size_t k = 0; k < casters.size(); ++k) {
      ExactRayCaster& c = casters[k];
      const std::string tag = what + (modes[k] == RayLanes::kScalar ? " (scalar)" : " (avx512)");
      if (store.version() != before) {
        point3d end;
        EXPECT_THROW((void)c.castRay(point3d(0.05f, 0.05f, 0.05f), point3d(1, 0, 0), end), std::logic_error)
            << tag;
        EXPECT_THROW((void)c.castRays(q, true), std::logic_error) << tag;
      }
      EXPECT_EQ(c.update(), changed) << tag;
      EXPECT_EQ(c.update(), 0u) << tag << ": a second update has nothing to read";
      expectSameAsFresh(store, c, modes[k], q, tag);
    }
  }
};

// The hand-made scene of test_ray_cast.cpp: a free box [-20, 20)^3 voxels at 0.1 m, a wall at
// x = 10, an occupied cube, an unknown hole.
void fillScene(VoxelStore* store) {
  store->fillBox(Index3::Constant(-20), Index3::Constant(19), VoxelState::kFree);
  store->fillBox(Index3(10, -20, -20), Index3(10, 19, 19), VoxelState::kOccupied);
  store->fillBox(Index3::Constant(-6), Index3::Constant(-4), VoxelState::kOccupied);
  store->setState(Index3(0, 5, 0), VoxelState::kUnknown);
}

// A store edited in rounds: voxels of existing blocks, boxes over old and new blocks, blocks far away
// that the table must grow to hold, a block so far that the box is too sparse for a table (the hash
// map), edits there, adopted blocks.
TEST(ExactRayCasterUpdate, EditRoundsAnswerAsANewCaster) {
  VoxelStore store(0.1);
  fillScene(&store);
  UpdatedCasters casters(store);
  ASSERT_TRUE(casters.casters[0].denseBlockTable());
  std::uint64_t before = store.version();
  std::uint64_t seed = 100;
  auto round = [&](const std::string& what) {
    casters.updateAndCompare(store, before, 3000, ++seed, what);
    before = store.version();
  };
  round("unchanged");

  // setState in existing blocks: occupied cells in free space, holes in the wall, Unknown cells.
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<int> cell(-20, 19);
  for (int i = 0; i < 300; ++i) {
    const Index3 v(cell(rng), cell(rng), cell(rng));
    store.setState(v, static_cast<VoxelState>(i % 3));
  }
  for (int y = -20; y < 20; y += 3) store.setState(Index3(10, y, 2), VoxelState::kFree);
  round("setState in existing blocks");

  // fillBox over old blocks (a free room in the cube's place, an Unknown slab) and new ones beside
  // the box (a free annex with a wall, outside the old table on +y and -z).
  store.fillBox(Index3::Constant(-7), Index3::Constant(-3), VoxelState::kFree);
  store.fillBox(Index3(-20, -3, -20), Index3(9, -2, 19), VoxelState::kUnknown);
  store.fillBox(Index3(-20, 20, -36), Index3(19, 45, 19), VoxelState::kFree);
  store.fillBox(Index3(-20, 44, -36), Index3(19, 44, 19), VoxelState::kOccupied);
  round("fillBox over old and new blocks");
  EXPECT_TRUE(casters.casters[0].denseBlockTable());

  // Blocks far away (40 blocks on -x, 30 on +z) that the table grows to hold; still dense.
  store.fillBox(Index3(-330, -10, -10), Index3(-300, 9, 9), VoxelState::kFree);
  store.fillBox(Index3(-330, -10, -10), Index3(-330, 9, 9), VoxelState::kOccupied);
  store.fillBox(Index3(0, 0, 240), Index3(15, 15, 250), VoxelState::kFree);
  store.setState(Index3(5, 5, 250), VoxelState::kOccupied);
  round("far blocks, table grown");
  EXPECT_TRUE(casters.casters[0].denseBlockTable());

  // Growing outwards one block at a time: the table's room holds most of the new blocks.
  for (int k = 0; k < 12; ++k) {
    store.fillBox(Index3(24 + 8 * k, 0, 0), Index3(31 + 8 * k, 7, 7), VoxelState::kFree);
    store.setState(Index3(31 + 8 * k, 3, 3), VoxelState::kOccupied);
    for (std::size_t c = 0; c < casters.casters.size(); ++c) (void)casters.casters[c].update();
    before = store.version();
  }
  round("grown one block at a time");

  // A block 3750 blocks away: the box is too sparse for a table, the hash map is asked.
  store.setState(Index3(30000, 0, 0), VoxelState::kOccupied);
  round("a block far away: hash map");
  EXPECT_FALSE(casters.casters[0].denseBlockTable());
  EXPECT_FALSE(casters.casters[0].usesLanes());

  // Edits while the hash map is asked: old blocks, new blocks within the box and beyond it.
  store.fillBox(Index3(-5, -5, -5), Index3(5, 5, 5), VoxelState::kOccupied);
  store.fillBox(Index3(29990, -4, -4), Index3(30010, 4, 4), VoxelState::kFree);
  store.setState(Index3(30005, 0, 0), VoxelState::kOccupied);
  store.fillBox(Index3(1000, 0, 0), Index3(1007, 7, 7), VoxelState::kFree);
  store.setState(Index3(0, -200, 0), VoxelState::kFree);
  round("edits with the hash map");
  EXPECT_FALSE(casters.casters[0].denseBlockTable());

  // Blocks adopted into a non-empty store: old blocks overwritten, new ones appended.
  std::vector<VoxelBlock> adopt(3);
  adopt[0].index = Index3(0, 0, 0);
  adopt[0].known.fill();
  adopt[1].index = Index3(-2, 1, 1);
  adopt[1].known.fill();
  adopt[1].occupied.fill();
  adopt[2].index = Index3(-45, 0, 0);
  adopt[2].known.fill();
  adopt[2].occupied.set(7);
  store.adoptBlocks(std::move(adopt));
  round("adopted blocks");
}

// Two blocks far apart: the hash map; then a slab of blocks between them, enough for a table of
// their box again (as a new caster decides), then a block beyond it.
TEST(ExactRayCasterUpdate, SparseStoreBecomesDense) {
  VoxelStore store(0.1);
  store.fillBox(Index3(0, 0, 0), Index3(7, 7, 7), VoxelState::kFree);
  store.setState(Index3(7, 3, 3), VoxelState::kOccupied);
  store.fillBox(Index3(2400, 2400, 0), Index3(2407, 2407, 7), VoxelState::kFree);
  UpdatedCasters casters(store);
  EXPECT_FALSE(casters.casters[0].denseBlockTable());
  std::uint64_t before = store.version();
  // 301 x 301 block indices for 2 + 301 x 11 blocks: within 8 per block plus 64k.
  store.fillBox(Index3(0, 8, 0), Index3(2407, 95, 7), VoxelState::kFree);
  store.fillBox(Index3(0, 90, 0), Index3(2407, 90, 7), VoxelState::kOccupied);
  casters.updateAndCompare(store, before, 3000, 3, "a slab: the table again");
  EXPECT_TRUE(casters.casters[0].denseBlockTable());
  before = store.version();
  store.fillBox(Index3(2408, 0, 0), Index3(2423, 7, 7), VoxelState::kFree);
  casters.updateAndCompare(store, before, 3000, 4, "a block beyond the table");
  EXPECT_TRUE(casters.casters[0].denseBlockTable());
}

// An empty store filled after the caster was made, and a store assigned over from another (its
// version goes back): update() indexes it as a new caster would.
TEST(ExactRayCasterUpdate, EmptyStoreAndStoreAssignedOver) {
  VoxelStore store(0.1);
  UpdatedCasters casters(store);
  EXPECT_FALSE(casters.casters[0].denseBlockTable());
  std::uint64_t before = store.version();
  fillScene(&store);
  casters.updateAndCompare(store, before, 2000, 1, "empty store filled");
  EXPECT_TRUE(casters.casters[0].denseBlockTable());

  VoxelStore other(0.1);
  other.fillBox(Index3(-10, -10, -10), Index3(30, 12, 5), VoxelState::kFree);
  other.setState(Index3(3, 3, 3), VoxelState::kOccupied);
  ASSERT_LT(other.version(), store.version());
  store = other;
  for (std::size_t k = 0; k < casters.casters.size(); ++k) {
    EXPECT_EQ(casters.casters[k].update(), store.blockCount());
    expectSameAsFresh(store, casters.casters[k], casters.modes[k], makeQueries(store, 2000, 2),
                      "store assigned over");
  }
}

// castRays after update: the same answers on 1 and 2 threads, and as a new caster's.
TEST(ExactRayCasterUpdate, ThreadCountsAgreeAfterUpdate) {
  VoxelStore store(0.1);
  fillScene(&store);
  std::vector<ExactRayCaster> casters;
  for (const RayLanes m : laneModes()) casters.emplace_back(store, m);
  store.fillBox(Index3(-20, 20, -20), Index3(19, 60, 19), VoxelState::kFree);
  store.fillBox(Index3(-20, 58, -20), Index3(19, 60, 19), VoxelState::kOccupied);
  store.fillBox(Index3(-2, -2, -2), Index3(2, 2, 2), VoxelState::kOccupied);
  const std::vector<RayQuery> q = makeQueries(store, 6000, 9);
  for (ExactRayCaster& c : casters) {
    (void)c.update();
    const ExactRayCaster fresh(store, c.usesLanes() ? RayLanes::kAvx512 : RayLanes::kScalar);
    for (const bool ignore : {false, true}) {
      std::vector<RayAnswer> one;
      std::vector<RayAnswer> two;
      tbb::task_arena(1).execute([&] { one = c.castRays(q, ignore); });
      tbb::task_arena(2).execute([&] { two = c.castRays(q, ignore); });
      const std::vector<RayAnswer> want = fresh.castRays(q, ignore);
      std::size_t differ = 0;
      for (std::size_t i = 0; i < q.size(); ++i) {
        differ += one[i].hit != two[i].hit || one[i].end != two[i].end;
        differ += one[i].hit != want[i].hit || one[i].end != want[i].end;
      }
      EXPECT_EQ(differ, 0u) << "lanes " << c.usesLanes() << " ignore " << ignore;
    }
  }
}

// A real map edited as a mission's scans edit it: voxels toggled, a room cleared, an Unknown region,
// new surfaces beyond the map's edge, then a voxel far away.
TEST(ExactRayCasterUpdate, RealMapEdits) {
  SURFRONT_DATA_OR_SKIP(path, "maps/fr_078_tidyup.bt");
  LoadedMap map = loadMap(path);
  VoxelStore& store = map.store;
  UpdatedCasters casters(store);
  Index3 lo;
  Index3 hi;
  ASSERT_TRUE(store.knownBounds(&lo, &hi));
  const Index3 mid = (lo + hi) / 2;
  std::uint64_t before = store.version();
  std::uint64_t seed = 200;
  auto round = [&](const std::string& what) {
    casters.updateAndCompare(store, before, 3000, ++seed, "fr_078_tidyup: " + what);
    before = store.version();
  };

  std::mt19937_64 rng(8);
  std::uniform_int_distribution<std::size_t> pick(0, store.blockCount() - 1);
  std::uniform_int_distribution<int> local(0, kBlockVoxels - 1);
  for (int i = 0; i < 500; ++i) {
    const VoxelBlock& b = store.block(pick(rng));
    const int l = local(rng);
    const VoxelState s = b.state(l);
    const Index3 v = b.voxelIndex(l);  // before the edit: the block may move
    store.setState(v, s == VoxelState::kOccupied ? VoxelState::kFree : VoxelState::kOccupied);
  }
  round("voxels toggled");

  store.fillBox(mid - Index3::Constant(10), mid + Index3::Constant(10), VoxelState::kFree);
  store.fillBox(mid + Index3(12, -6, -6), mid + Index3(20, 6, 6), VoxelState::kUnknown);
  round("a room cleared, a region Unknown");

  store.fillBox(Index3(hi.x() + 1, lo.y(), lo.z()), Index3(hi.x() + 60, hi.y(), lo.z() + 20), VoxelState::kFree);
  store.fillBox(Index3(hi.x() + 60, lo.y(), lo.z()), Index3(hi.x() + 60, hi.y(), lo.z() + 20),
                VoxelState::kOccupied);
  store.fillBox(Index3(lo.x(), lo.y() - 40, lo.z()), Index3(hi.x(), lo.y() - 1, lo.z() + 3), VoxelState::kOccupied);
  round("surfaces beyond the edge");

  store.setState(Index3(hi.x() + 20000, hi.y(), hi.z()), VoxelState::kOccupied);
  round("a voxel far away");
}

// Casting after an edit without update() throws; update() makes the caster current again.
TEST(ExactRayCasterUpdate, EditWithoutUpdateThrows) {
  VoxelStore store(0.1);
  fillScene(&store);
  ExactRayCaster c(store);
  const point3d o(0.05f, 0.05f, 0.05f);
  const point3d d(-1, 0, 0);
  point3d end;
  EXPECT_FALSE(c.castRay(o, d, end, true, 0.5));
  store.setState(Index3(-3, 0, 0), VoxelState::kOccupied);
  EXPECT_THROW((void)c.castRay(o, d, end, true, 0.5), std::logic_error);
  EXPECT_THROW((void)c.castRays(std::vector<RayQuery>(1), true), std::logic_error);
  EXPECT_EQ(c.update(), 1u);
  EXPECT_TRUE(c.castRay(o, d, end, true, 0.5));
  EXPECT_EQ(end, point3d(-0.25f, 0.05f, 0.05f));
}

}  // namespace
}  // namespace surfront
