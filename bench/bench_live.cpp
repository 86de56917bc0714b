// The live map's per-scan cost against the full recompute, same binary, same scans.
//   LiveUpdate/baseline_full/<case>:    per scan, LiveMap::sync after the insertion and Pipeline::run
//                                       on the store (what a caller without the tracker does).
//   LiveUpdate/incremental/<case>:      per scan, LiveMap::sync and SurfaceFrontierTracker::update.
//   LiveUpdate/ff_baseline_full/<case>: the same for the free-space baseline: runFreeSpacePipeline.
//   LiveUpdate/ff_incremental/<case>:   LiveMap::sync and FreeSpaceFrontierTracker::update.
//   All replay the same scans into a fresh LiveMap each iteration; only the sync and the frontier
//   step are timed (the insertion, the same in all, is not). Items are scans; counters:
//   update_ms (mean per scan), sync_ms (its LiveMap::sync part), changed_voxels (mean per scan),
//   final_full_ms (the full run on the final map, median of five), representatives (representatives or
//   patches, at the end); for the surface tracker, <stage>_ms: each stage's mean time per scan.
//   <case>: office_mission (tiny_mission in short mode), house_mission (not in short mode; the shared
//           turtlebot3_house world, where the data folder has it): the scans of a mission (sf, seed 1, the mission's defaults:
//           160 x 120 depth images, 3.5 m, 0.1 m map), recorded by the mapper.
//   FarGrowth/incremental/rooms_<n>: n mapped rooms 20 m apart, one small box 20 m from all of them
//           revealed and forgotten in turn; per iteration refreshExposed + the tracker's update (ff_:
//           the free-space tracker's update). The cost should not grow with n (the map), only with
//           the edit. FarGrowth/[ff_]baseline_full/rooms_<n>: the same edits, the full run.
//
// Inputs are frozen (fixed seed, fixed worlds). SURFRONT_BENCH_SHORT=1 replays the tiny world's
// mission and two iterations per case, so CI runs the binary in seconds.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "bench_common.h"
#include <surfront/core/timing.h>
#include <surfront/io/world_loader.h>
#include <surfront/kernels/free_space_tracker.h>
#include <surfront/kernels/frontier_tracker.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/live_map.h>
#include <surfront/map/octree_insert.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/mapper.h>
#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>

namespace {

using namespace surfront;
using surfront::bench::shortMode;

// The world of a mission case: the built-in office (tiny in short mode), or the shared Gazebo house
// (worlds/turtlebot3_house under the data folder), loaded as `surfront explore` loads a world file.
const char* const kHouseWorld = "worlds/turtlebot3_house/worlds/turtlebot3_house.world";

World missionWorld(const std::string& name) {
  return name == "house" ? loadMissionWorld(bench::dataPath(kHouseWorld)) : builtinWorld(name);
}

// The scans of a mission in that world (sf, seed 1, the mission's defaults), recorded by the mapper;
// computed once per world.
const std::vector<RecordedScan>& missionScans(const std::string& name) {
  static std::map<std::string, std::vector<RecordedScan>> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    const World world = missionWorld(name);
    const WorldTracer tracer(world.mesh);
    MissionParams p;
    p.seed = 1;
    p.record_scans = true;
    const GroundTruth truth(world, tracer, p.groundTruth());
    Mapper map;
    (void)runMission(world, tracer, truth, p, {}, &map);
    it = cache.emplace(name, map.recordedScans()).first;
  }
  return it->second;
}

// The two methods' full run and tracker, behind one interface for the benchmarks.
struct Detector {
  bool ff = false;
  SurfaceFrontierTracker sf_tracker;
  FreeSpaceFrontierTracker ff_tracker;
  Pipeline pipeline;
  std::map<std::string, double> stage_ms;  // the surface tracker's stage times, summed

  // The full run on `store`: its output count and time.
  std::size_t full(const VoxelStore& store, double* ms = nullptr) const {
    if (ff) {
      const FreeSpaceResult r = runFreeSpacePipeline(store);
      if (ms) *ms = r.total_ms;
      return r.patches.size();
    }
    const FrontierResult r = pipeline.run(store);
    if (ms) *ms = r.total_ms;
    return r.representatives.size();
  }
  // The tracker's update: the blocks it found changed.
  std::size_t update(const VoxelStore& store) {
    if (ff) return ff_tracker.update(store).changed_blocks;
    const FrontierUpdate up = sf_tracker.update(store);
    for (const StageRecord& r : up.stages) stage_ms[r.name] += r.ms;
    return up.changed_blocks;
  }
  [[nodiscard]] std::size_t targets() const {
    return ff ? ff_tracker.patchCount() : sf_tracker.result().representatives.size();
  }
};

void liveUpdate(benchmark::State& state, const std::string& world, bool ff, bool incremental) {
  const std::vector<RecordedScan>& scans = missionScans(world);
  double update_ms = 0.0, sync_ms = 0.0, changed = 0.0, final_full_ms = 0.0;
  std::size_t reps = 0;
  std::map<std::string, double> stage_sum;
  for (auto _ : state) {
    LiveMap live(0.1);
    Detector d;
    d.ff = ff;
    double ms = 0.0;
    for (const RecordedScan& s : scans) {
      state.PauseTiming();
      // The insertion without its sync: the same in both cases, not timed.
      surfront::insertPointCloud(live.tree(), s.cloud, s.origin, s.range_m);
      state.ResumeTiming();
      const auto t0 = std::chrono::steady_clock::now();
      const SyncStats st = live.sync();
      sync_ms += msSince(t0);
      if (incremental) {
        (void)d.update(live.store());
        reps = d.targets();
      } else {
        reps = d.full(live.store());
      }
      ms += msSince(t0);
      changed += static_cast<double>(st.changed_voxels);
    }
    update_ms += ms;
    for (const auto& [name, t] : d.stage_ms) stage_sum[name] += t;
    state.PauseTiming();
    if (final_full_ms == 0.0) {
      // The median of five runs: one run swings by half on this shared machine.
      std::vector<double> runs(5);
      for (double& t : runs) (void)d.full(live.store(), &t);
      std::nth_element(runs.begin(), runs.begin() + 2, runs.end());
      final_full_ms = runs[2];
    }
    state.ResumeTiming();
  }
  const double n = static_cast<double>(state.iterations() * scans.size());
  state.SetItemsProcessed(static_cast<std::int64_t>(n));
  state.counters["update_ms"] = update_ms / n;
  state.counters["sync_ms"] = sync_ms / n;
  state.counters["changed_voxels"] = changed / n;
  state.counters["final_full_ms"] = final_full_ms;
  state.counters["representatives"] = static_cast<double>(reps);
  for (const auto& [name, t] : stage_sum) state.counters[name + "_ms"] = t / n;
}

// A mapped room at x0: a floor, two walls, a table; the rest of its box free, Unknown around.
void addRoom(VoxelStore* s, int x0) {
  s->fillBox(Index3(x0, 0, 1), Index3(x0 + 59, 49, 24), VoxelState::kFree);
  s->fillBox(Index3(x0, 0, 0), Index3(x0 + 59, 49, 0), VoxelState::kOccupied);
  s->fillBox(Index3(x0, 49, 0), Index3(x0 + 59, 49, 24), VoxelState::kOccupied);
  s->fillBox(Index3(x0, 0, 0), Index3(x0, 49, 24), VoxelState::kOccupied);
  s->fillBox(Index3(x0 + 20, 20, 7), Index3(x0 + 35, 30, 8), VoxelState::kOccupied);
}

void farGrowth(benchmark::State& state, bool ff, bool incremental, int rooms) {
  VoxelStore store(0.1);
  for (int r = 0; r < rooms; ++r) addRoom(&store, 200 * r);
  store.refreshExposed();
  Detector d;
  d.ff = ff;
  (void)d.update(store);
  // 20 m beyond the last room: a patch of floor with free space above, revealed then forgotten.
  const Index3 lo(200 * rooms, 0, 0), hi = lo + Index3(9, 9, 6);
  bool shown = false;
  for (auto _ : state) {
    state.PauseTiming();
    shown = !shown;
    store.fillBox(lo + Index3(0, 0, 1), hi, shown ? VoxelState::kFree : VoxelState::kUnknown);
    store.fillBox(lo, Index3(hi.x(), hi.y(), lo.z()), shown ? VoxelState::kOccupied : VoxelState::kUnknown);
    state.ResumeTiming();
    store.refreshExposed();
    benchmark::DoNotOptimize(incremental ? d.update(store) : d.full(store));
  }
  state.counters["exposed_voxels"] = static_cast<double>(store.exposedVoxels().size());
  state.counters["blocks"] = static_cast<double>(store.blockCount());
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  const bool quick = shortMode();
  // The house only in full runs, and only where the shared data is.
  std::vector<std::string> worlds{quick ? "tiny" : "office"};
  if (!quick && std::filesystem::exists(bench::dataPath(kHouseWorld))) worlds.emplace_back("house");
  for (const std::string& world : worlds) {
    for (const bool ff : {false, true}) {
      for (const bool inc : {false, true}) {
        const std::string name = std::string(ff ? "ff_" : "") + (inc ? "incremental" : "baseline_full");
        auto* b = benchmark::RegisterBenchmark(("LiveUpdate/" + name + "/" + world + "_mission").c_str(), liveUpdate,
                                               world, ff, inc);
        b->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(quick ? 1 : 3);
      }
    }
  }
  for (const bool ff : {false, true}) {
    for (const bool inc : {false, true}) {
      for (const int rooms : {1, 4, 16}) {
        const std::string name = std::string(ff ? "ff_" : "") + (inc ? "incremental" : "baseline_full");
        auto* b = benchmark::RegisterBenchmark(("FarGrowth/" + name + "/rooms_" + std::to_string(rooms)).c_str(),
                                               farGrowth, ff, inc, rooms);
        b->UseRealTime()->Unit(benchmark::kMillisecond);
        if (quick) b->Iterations(4);
      }
    }
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
