// The incremental surface frontier pipeline (kernels/frontier_tracker.h): after every batch of edits
// its result equals a full Pipeline::run on the same store, field for field, for 1 and 2 threads; the
// representatives that did not change keep their stable ids.
#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/kernels/frontier_tracker.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/kernels/representatives.h>
#include <surfront/map/octomap_io.h>
#include "surface_frontier_scenes.h"
#include "test_utils.h"

namespace surfront {
namespace {

void expectSameSet(const VoxelSet& a, const VoxelSet& b, const char* what) {
  ASSERT_EQ(a.voxels, b.voxels) << what;
  ASSERT_EQ(a.normals, b.normals) << what;
}

// Every stage's output, in order, bit for bit (times aside).
void expectSameResult(const FrontierResult& inc, const FrontierResult& full) {
  ASSERT_EQ(inc.normals.voxels, full.normals.voxels);
  ASSERT_EQ(inc.normals.normals, full.normals.normals);
  ASSERT_EQ(inc.normals.valid, full.normals.valid);
  expectSameSet(inc.edges, full.edges, "edges");
  expectSameSet(inc.frontier, full.frontier, "frontier");
  expectSameSet(inc.thinned, full.thinned, "thinned");
  ASSERT_EQ(inc.contours.size(), full.contours.size());
  for (std::size_t c = 0; c < full.contours.size(); ++c) {
    ASSERT_EQ(inc.contours[c].voxels, full.contours[c].voxels) << "contour " << c;
    ASSERT_EQ(inc.contours[c].normals, full.contours[c].normals) << "contour " << c;
    ASSERT_EQ(inc.contours[c].closed, full.contours[c].closed);
    ASSERT_EQ(inc.contours[c].length_m, full.contours[c].length_m);
  }
  ASSERT_EQ(inc.segments.size(), full.segments.size());
  for (std::size_t s = 0; s < full.segments.size(); ++s) {
    ASSERT_EQ(inc.segments[s].contour, full.segments[s].contour);
    ASSERT_EQ(inc.segments[s].begin, full.segments[s].begin);
    ASSERT_EQ(inc.segments[s].end, full.segments[s].end);
    ASSERT_EQ(inc.segments[s].length_m, full.segments[s].length_m);
  }
  ASSERT_EQ(inc.representatives.size(), full.representatives.size());
  for (std::size_t i = 0; i < full.representatives.size(); ++i) {
    const Representative &a = inc.representatives[i], &b = full.representatives[i];
    ASSERT_EQ(a.id, b.id);
    ASSERT_EQ(a.segment, b.segment);
    ASSERT_EQ(a.p, b.p) << "representative " << i;
    ASSERT_EQ(a.length, b.length);
    ASSERT_EQ(a.parent_length, b.parent_length);
    ASSERT_EQ(a.corner_1, b.corner_1);
    ASSERT_EQ(a.corner_2, b.corner_2);
    ASSERT_EQ(a.parent_corner_1, b.parent_corner_1);
    ASSERT_EQ(a.parent_corner_2, b.parent_corner_2);
    ASSERT_EQ(a.f_grad, b.f_grad);
    ASSERT_EQ(a.n, b.n);
    ASSERT_EQ(a.s, b.s) << "representative " << i;
    ASSERT_EQ(a.is_floor, b.is_floor);
  }
  ASSERT_EQ(inc.stages.size(), full.stages.size());
  for (std::size_t k = 0; k < full.stages.size(); ++k) {
    ASSERT_EQ(inc.stages[k].name, full.stages[k].name);
    ASSERT_EQ(inc.stages[k].count, full.stages[k].count) << full.stages[k].name;
  }
}

using test::expectIdBookkeeping;
using test::GrowingRoom;

TEST(FrontierTracker, FirstUpdateIsTheFullPipeline) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  s.refreshExposed();
  SurfaceFrontierTracker tracker;
  const FrontierUpdate up = tracker.update(s);
  EXPECT_TRUE(up.full);
  expectSameResult(tracker.result(), Pipeline().run(s));
  ASSERT_FALSE(tracker.result().representatives.empty());
  EXPECT_EQ(up.added.size(), tracker.result().representatives.size());
  EXPECT_TRUE(up.removed.empty());
}

TEST(FrontierTracker, NoEditNoChange) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  s.refreshExposed();
  SurfaceFrontierTracker tracker;
  (void)tracker.update(s);
  const std::vector<std::uint64_t> ids = tracker.representativeIds();
  const FrontierUpdate up = tracker.update(s);
  EXPECT_FALSE(up.full);
  EXPECT_EQ(up.changed_blocks, 0u);
  EXPECT_TRUE(up.added.empty());
  EXPECT_TRUE(up.removed.empty());
  EXPECT_EQ(tracker.representativeIds(), ids);
  expectSameResult(tracker.result(), Pipeline().run(s));
}

// The floor's rim moves when more floor is mapped: the rim's representatives are replaced; a far,
// separate floor patch keeps its representatives and their ids.
TEST(FrontierTracker, GrowingFloorReplacesTheRimAndKeepsTheFarPatch) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  s.fillBox(Index3(100, 0, 1), Index3(120, 30, 6), VoxelState::kFree);
  s.fillBox(Index3(100, 0, 0), Index3(120, 30, 0), VoxelState::kOccupied);
  s.refreshExposed();
  SurfaceFrontierTracker tracker;
  (void)tracker.update(s);
  auto far_ids = [&] {
    std::set<std::uint64_t> ids;
    for (std::size_t i = 0; i < tracker.result().representatives.size(); ++i)
      if (tracker.result().representatives[i].p.x() > 9.0) ids.insert(tracker.representativeIds()[i]);
    return ids;
  };
  const std::set<std::uint64_t> far_before = far_ids();
  ASSERT_FALSE(far_before.empty());
  const std::vector<std::uint64_t> before = tracker.representativeIds();
  s.fillBox(Index3(21, 0, 1), Index3(40, 30, 6), VoxelState::kFree);
  s.fillBox(Index3(21, 0, 0), Index3(40, 30, 0), VoxelState::kOccupied);
  s.refreshExposed();
  const FrontierUpdate up = tracker.update(s);
  EXPECT_FALSE(up.full);
  expectSameResult(tracker.result(), Pipeline().run(s));
  expectIdBookkeeping(before, up, tracker.representativeIds());
  EXPECT_EQ(far_ids(), far_before);
  EXPECT_FALSE(up.added.empty());
  EXPECT_FALSE(up.removed.empty());
  // The rim across the floor (away from its sides at y = 0 and 3 m) moved from x = 20 (2.05 m) to
  // x = 40 (4.05 m).
  auto rim_at = [&](double x) {
    int n = 0;
    for (const Representative& r : tracker.result().representatives)
      n += std::abs(r.p.x() - x) < 0.15 && r.p.y() > 0.4 && r.p.y() < 2.7;
    return n;
  };
  EXPECT_EQ(rim_at(2.05), 0);
  EXPECT_GT(rim_at(4.05), 0);
}

// Rounds of revealed boxes of a room, small and large, compared after every round, for 1 and 2
// threads, and the two thread counts against each other.
TEST(FrontierTracker, EqualsFullPipelineOverRandomReveals) {
  std::vector<std::vector<std::uint64_t>> ids_by_threads;
  for (int threads : {1, 2}) {
    tbb::task_arena(threads).execute([&] {
      GrowingRoom room;
      VoxelStore map(0.1);
      room.reveal(&map, 20);
      map.refreshExposed();
      SurfaceFrontierTracker tracker;
      (void)tracker.update(map);
      std::vector<std::uint64_t> all_ids;
      for (int round = 0; round < 40; ++round) {
        const int reveals = round % 5 == 0 ? 6 : 1;
        for (int k = 0; k < reveals; ++k) room.reveal(&map, round % 3 == 0 ? 25 : 6);
        map.refreshExposed();
        const std::vector<std::uint64_t> before = tracker.representativeIds();
        const FrontierUpdate up = tracker.update(map);
        ASSERT_FALSE(up.full);
        SCOPED_TRACE("round " + std::to_string(round));
        expectSameResult(tracker.result(), Pipeline().run(map));
        expectIdBookkeeping(before, up, tracker.representativeIds());
        all_ids.insert(all_ids.end(), tracker.representativeIds().begin(), tracker.representativeIds().end());
      }
      ids_by_threads.push_back(all_ids);
    });
  }
  EXPECT_EQ(ids_by_threads[0], ids_by_threads[1]);
}

// Edits that remove what was mapped (occupied voxels turning Free or Unknown), not only reveal.
TEST(FrontierTracker, EqualsFullPipelineWhenSurfacesVanish) {
  GrowingRoom room;
  VoxelStore map = room.truth;
  map.fillBox(Index3(40, 0, 0), Index3(79, 59, 25), VoxelState::kUnknown);
  map.refreshExposed();
  SurfaceFrontierTracker tracker;
  (void)tracker.update(map);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> x(0, 79), y(0, 59), z(0, 20), st(0, 2);
  for (int round = 0; round < 25; ++round) {
    const Index3 lo(x(rng), y(rng), z(rng));
    map.fillBox(lo, lo + Index3(4, 4, 4), static_cast<VoxelState>(st(rng)));
    map.refreshExposed();
    const std::vector<std::uint64_t> before = tracker.representativeIds();
    const FrontierUpdate up = tracker.update(map);
    SCOPED_TRACE("round " + std::to_string(round));
    expectSameResult(tracker.result(), Pipeline().run(map));
    expectIdBookkeeping(before, up, tracker.representativeIds());
  }
}

// Parameters whose halos span more than one block: a 0.05 m map with a 0.6 m boundary trace.
// Halos of more than one block (a 1 m trace at 0.05 m is 20 voxels; a 0.5 m probe 10), with small
// reveals far more often than large ones, so that edits land between one and three blocks from the
// voxels whose traces or probes reach them.
TEST(FrontierTracker, WideHalosEqualFullPipeline) {
  PipelineParams p;
  p.boundary.d_thickness_m = 1.0;
  p.normals.radius_vox = 2;
  p.representatives.probe_distance_m = 0.5;
  GrowingRoom room;
  VoxelStore map(0.05);
  SurfaceFrontierTracker tracker(p);
  for (int round = 0; round < 40; ++round) {
    // The room at 0.05 m: each truth voxel is 2^3 voxels here.
    VoxelStore part(0.1);
    room.reveal(&part, round < 3 ? 30 : 4);
    for (const VoxelBlock& b : part.blocks())
      b.known.forEachSet([&](int l) {
        const Index3 v = b.voxelIndex(l) * 2;
        map.fillBox(v, v + Index3(1, 1, 1), b.state(l));
      });
    map.refreshExposed();
    (void)tracker.update(map);
    SCOPED_TRACE("round " + std::to_string(round));
    expectSameResult(tracker.result(), Pipeline(p).run(map));
  }
}

// A wall standing on a floor, mapped up to the top of the floor's block row and one more (z = 15 at
// 0.05 m): the traces from the crease up the wall run out at 15 voxels, short of d_thickness (20
// voxels), so the crease is a boundary. Mapping the wall above, from the next block row up, makes
// those traces complete: the crease voxels, two block rows below the edit, stop being frontier.
TEST(FrontierTracker, TraceReachesTwoBlocksFromTheEdit) {
  PipelineParams p;
  p.boundary.d_thickness_m = 1.0;
  VoxelStore map(0.05);
  map.fillBox(Index3(0, 0, 1), Index3(39, 40, 40), VoxelState::kFree);
  map.fillBox(Index3(0, 0, 0), Index3(40, 40, 0), VoxelState::kOccupied);
  map.fillBox(Index3(40, 0, 0), Index3(40, 40, 15), VoxelState::kOccupied);
  map.refreshExposed();
  SurfaceFrontierTracker tracker(p);
  (void)tracker.update(map);
  auto crease_frontier = [&] {
    int n = 0;
    for (const Index3& v : tracker.result().frontier.voxels) n += v.z() < kBlockSide && v.x() >= 38;
    return n;
  };
  const int before = crease_frontier();
  map.fillBox(Index3(40, 0, 16), Index3(40, 40, 30), VoxelState::kOccupied);
  map.refreshExposed();
  const FrontierUpdate up = tracker.update(map);
  EXPECT_FALSE(up.full);
  expectSameResult(tracker.result(), Pipeline(p).run(map));
  EXPECT_NE(crease_frontier(), before);
}

// A real map, carved and refilled box by box.
TEST(FrontierTracker, EqualsFullPipelineOnARealMapUnderEdits) {
  const std::string path = test::dataPath("maps/fr_078_tidyup.bt");
  if (path.empty()) GTEST_SKIP() << "real data missing";
  const LoadedMap loaded = loadMap(path);
  VoxelStore map = loaded.store;
  Index3 lo, hi;
  ASSERT_TRUE(map.knownBounds(&lo, &hi));
  SurfaceFrontierTracker tracker;
  (void)tracker.update(map);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> x(lo.x(), hi.x()), y(lo.y(), hi.y()), z(lo.z(), hi.z()), st(0, 2);
  for (int round = 0; round < 8; ++round) {
    const Index3 a(x(rng), y(rng), z(rng));
    map.fillBox(a, a + Index3(6, 6, 6), static_cast<VoxelState>(st(rng)));
    map.refreshExposed();
    const std::vector<std::uint64_t> before = tracker.representativeIds();
    const FrontierUpdate up = tracker.update(map);
    SCOPED_TRACE("round " + std::to_string(round));
    EXPECT_LT(up.recomputed_blocks, map.blockCount() / 4);
    expectSameResult(tracker.result(), Pipeline().run(map));
    expectIdBookkeeping(before, up, tracker.representativeIds());
  }
}

// Single voxels changed near the frontier, where the stencils' voxel halos are tight: each update
// recomputes only the voxels within its stage's reach of the change, and must still equal the full run.
TEST(FrontierTracker, SingleVoxelEditsNearTheFrontierEqualFullPipeline) {
  const std::string path = test::dataPath("maps/fr_078_tidyup.bt");
  if (path.empty()) GTEST_SKIP() << "real data missing";
  VoxelStore map = loadMap(path).store;
  SurfaceFrontierTracker tracker;
  (void)tracker.update(map);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> off(-7, 7), st(0, 2);
  for (int round = 0; round < 40; ++round) {
    const std::vector<Index3>& frontier = tracker.result().frontier.voxels;
    ASSERT_FALSE(frontier.empty());
    const Index3 f = frontier[std::uniform_int_distribution<std::size_t>(0, frontier.size() - 1)(rng)];
    // Two voxels at once sometimes, a few voxels apart, so that boxes of one block span several.
    const int n = round % 3 == 0 ? 2 : 1;
    for (int k = 0; k < n; ++k) map.setState(f + Index3(off(rng), off(rng), off(rng)), static_cast<VoxelState>(st(rng)));
    map.refreshExposed();
    const std::vector<std::uint64_t> before = tracker.representativeIds();
    const FrontierUpdate up = tracker.update(map, round % 2 == 0);
    SCOPED_TRACE("round " + std::to_string(round));
    expectSameResult(tracker.result(), Pipeline().run(map));
    expectIdBookkeeping(before, up, tracker.representativeIds());
  }
}

// A representative depends on the store through its probes alone (up to probe_distance on both
// sides, in the surface and one voxel out). One Unknown voxel among a representative's probes turned
// Free, where that leaves every contour as it was but turns a representative's side: only the
// tracker's probe rule redoes it. Edits found on a real map, each checked against the full run.
TEST(FrontierTracker, ProbeEditsThatOnlyTurnARepresentativeEqualFullPipeline) {
  const std::string path = test::dataPath("maps/fr_078_tidyup.bt");
  if (path.empty()) GTEST_SKIP() << "real data missing";
  VoxelStore map = loadMap(path).store;
  const Pipeline pipeline;
  SurfaceFrontierTracker tracker;
  (void)tracker.update(map);
  const RepresentativeParams& rp = pipeline.params().representatives;
  const int steps = std::max(1, static_cast<int>(std::lround(rp.probe_distance_m / map.resolution())));
  int found = 0, tried = 0;
  for (std::size_t i = 0; found < 3 && tried < 400 && i < tracker.result().representatives.size(); ++i) {
    const FrontierResult& base = tracker.result();
    const Representative r = base.representatives[i];
    for (int d = 1; d <= steps && found < 3; ++d)
      for (int h = 0; h <= 1 && found < 3; ++h) {
        const Index3 v = map.indexOf(r.p + (d * r.s + h * r.n) * map.resolution());
        if (map.state(v) != VoxelState::kUnknown) continue;
        ++tried;
        VoxelStore trial = map;
        trial.setState(v, VoxelState::kFree);
        trial.refreshExposed();
        const std::vector<Representative> turned = makeRepresentatives(trial, base.contours, base.segments, rp);
        bool differs = false;
        for (std::size_t k = 0; k < turned.size(); ++k) differs = differs || turned[k].s != base.representatives[k].s;
        if (!differs) continue;
        const FrontierResult full = pipeline.run(trial);
        bool same_contours = full.contours.size() == base.contours.size();
        for (std::size_t c = 0; same_contours && c < full.contours.size(); ++c)
          same_contours = full.contours[c].voxels == base.contours[c].voxels &&
                          full.contours[c].normals == base.contours[c].normals;
        if (!same_contours) continue;
        map.setState(v, VoxelState::kFree);
        map.refreshExposed();
        const std::vector<std::uint64_t> before = tracker.representativeIds();
        const FrontierUpdate up = tracker.update(map);
        SCOPED_TRACE("edit " + std::to_string(found));
        EXPECT_FALSE(up.full);
        expectSameResult(tracker.result(), full);
        expectIdBookkeeping(before, up, tracker.representativeIds());
        EXPECT_FALSE(up.added.empty());
        ++found;
      }
  }
  EXPECT_GE(found, 1) << "no probe edit that leaves the contours but turns a representative (" << tried
                      << " tried)";
}

TEST(FrontierTracker, AnotherStoreRunsTheFullPipeline) {
  VoxelStore a = test::halfMappedFloor(20, 30);
  VoxelStore b = test::halfMappedFloor(25, 30);
  a.refreshExposed();
  b.refreshExposed();
  SurfaceFrontierTracker tracker;
  (void)tracker.update(a);
  const std::vector<std::uint64_t> ids_a = tracker.representativeIds();
  const FrontierUpdate up = tracker.update(b);
  EXPECT_TRUE(up.full);
  expectSameResult(tracker.result(), Pipeline().run(b));
  expectIdBookkeeping(ids_a, up, tracker.representativeIds());
}

// frontierDifference (what `surfront live --compare-full` reports): empty for equal results, else the
// first stage that differs.
TEST(FrontierTracker, FrontierDifferenceNamesTheFirstStageThatDiffers) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  s.refreshExposed();
  const FrontierResult full = Pipeline().run(s);
  ASSERT_FALSE(full.representatives.empty());
  EXPECT_EQ(frontierDifference(full, full), "");
  FrontierResult other = full;
  other.stages[0].ms += 1.0;  // times aside
  EXPECT_EQ(frontierDifference(full, other), "");
  other = full;
  other.representatives[0].s = -other.representatives[0].s;
  EXPECT_EQ(frontierDifference(full, other), "representative 0 differs");
  other = full;
  other.frontier.voxels.pop_back();
  other.frontier.normals.pop_back();
  EXPECT_NE(frontierDifference(full, other).find("frontier: "), std::string::npos);
  other = full;
  other.thinned.normals[0] = -other.thinned.normals[0];
  EXPECT_EQ(frontierDifference(full, other), "thinned: other normals");
  other = full;
  other.contours.pop_back();
  EXPECT_NE(frontierDifference(full, other).find("contours: "), std::string::npos);
}

TEST(FrontierTracker, StaleExposedListThrows) {
  VoxelStore s = test::halfMappedFloor(20, 30);
  s.refreshExposed();
  SurfaceFrontierTracker tracker;
  (void)tracker.update(s);
  s.setState(Index3(30, 3, 0), VoxelState::kOccupied);
  EXPECT_THROW((void)tracker.update(s), std::logic_error);
}

}  // namespace
}  // namespace surfront
