// The surface frontier pipeline (docs/design.md §3) stage by stage on each real map, and the detection
// comparison against the free-space baseline (docs/design.md §4). Items are the map's exposed voxels,
// the input every surface stage scales with, so the figures read as time per exposed voxel.
//   Stage/<stage>/<map>:      one stage alone (normals, edges, boundary, thinning, contours,
//                             segmentation, representatives) on the frozen output of the stages before.
//   Stage/pipeline/<map>:     the whole Pipeline::run.
//   Detect/baseline_ff/<map>: free-space detection + clustering (0.25 m patches).
//   Detect/sf/<map>:          the whole surface frontier pipeline; the summary prints sf / baseline_ff.
// SURFRONT_BENCH_SHORT=1: geb079 only and a few iterations, so CI runs it in seconds.
#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "bench_common.h"
#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>

namespace {

using surfront::bench::mapPath;
using surfront::bench::shortMode;

using namespace surfront;



// A map and one full pipeline run on it, whose stage outputs are the frozen inputs of the stage cases.
struct Loaded {
  std::unique_ptr<VoxelStore> store;
  PipelineParams params;
  FrontierResult result;
};

// Loaded once per map and kept; nullptr when the map cannot be read.
const Loaded* loaded(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Loaded>> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    std::unique_ptr<Loaded> l;
    try {
      l = std::make_unique<Loaded>();
      l->store = std::make_unique<VoxelStore>(std::move(loadMap(mapPath(name)).store));
      l->result = Pipeline(l->params).run(*l->store);
    } catch (const std::exception&) {
      l.reset();
    }
    it = cache.emplace(name, std::move(l)).first;
  }
  return it->second.get();
}

const Loaded* loadedOrSkip(benchmark::State& state, const std::string& name) {
  const Loaded* l = loaded(name);
  if (l == nullptr) state.SkipWithError(("cannot read " + mapPath(name)).c_str());
  return l;
}

void setCounters(benchmark::State& state, const Loaded& l, std::size_t count) {
  const std::size_t exposed = l.result.normals.voxels.size();
  state.SetItemsProcessed(static_cast<std::int64_t>(exposed) * state.iterations());
  state.counters["exposed_voxels"] = static_cast<double>(exposed);
  state.counters["output"] = static_cast<double>(count);
}

enum class Stage { kNormals, kEdges, kBoundary, kThinning, kContours, kSegmentation, kRepresentatives, kAll };

// Runs one stage on the frozen inputs of `l` and returns its output count.
std::size_t runStage(const Loaded& l, Stage stage) {
  const VoxelStore& s = *l.store;
  const PipelineParams& p = l.params;
  const FrontierResult& r = l.result;
  switch (stage) {
    case Stage::kNormals: {
      const SurfaceNormals n = computeNormals(s, p.normals);
      benchmark::DoNotOptimize(n.normals.data());
      return n.voxels.size();
    }
    case Stage::kEdges: {
      const VoxelSet e = detectEdges(s, r.normals, p.edges);
      benchmark::DoNotOptimize(e.voxels.data());
      return e.voxels.size();
    }
    case Stage::kBoundary: {
      const VoxelSet f = filterBoundary(s, r.normals, r.edges, p.boundary);
      benchmark::DoNotOptimize(f.voxels.data());
      return f.voxels.size();
    }
    case Stage::kThinning: {
      const VoxelSet t = thinFrontier(r.frontier, p.thinning);
      benchmark::DoNotOptimize(t.voxels.data());
      return t.voxels.size();
    }
    case Stage::kContours: {
      const std::vector<Contour> c = extractContours(r.thinned, s.resolution(), p.contours);
      benchmark::DoNotOptimize(c.data());
      return c.size();
    }
    case Stage::kSegmentation: {
      const std::vector<Segment> g = segmentContours(r.contours, s.resolution(), p.segmentation);
      benchmark::DoNotOptimize(g.data());
      return g.size();
    }
    case Stage::kRepresentatives: {
      const std::vector<Representative> q = makeRepresentatives(s, r.contours, r.segments, p.representatives);
      benchmark::DoNotOptimize(q.data());
      return q.size();
    }
    case Stage::kAll: {
      const FrontierResult all = Pipeline(p).run(s);
      benchmark::DoNotOptimize(all.representatives.data());
      return all.representatives.size();
    }
  }
  return 0;
}

void stageCase(benchmark::State& state, const std::string& name, Stage stage) {
  const Loaded* l = loadedOrSkip(state, name);
  if (l == nullptr) return;
  std::size_t count = 0;
  for (auto _ : state) count = runStage(*l, stage);
  setCounters(state, *l, count);
}

void detectFreeSpace(benchmark::State& state, const std::string& name) {
  const Loaded* l = loadedOrSkip(state, name);
  if (l == nullptr) return;
  std::size_t patches = 0;
  for (auto _ : state) {
    const std::vector<Index3> f = detectFreeSpaceFrontiers(*l->store);
    const std::vector<FrontierPatch> p = clusterFrontiers(*l->store, f);
    patches = p.size();
    benchmark::DoNotOptimize(p.data());
  }
  setCounters(state, *l, patches);
}

void registerAll() {
  const bool quick = shortMode();
  std::vector<std::string> maps = {"geb079.bt", "fr_078_tidyup.bt", "freiburg1_360.bt", "fr_campus.bt"};
  if (quick) maps.resize(1);
  const std::vector<std::pair<const char*, Stage>> stages = {
      {"normals", Stage::kNormals},           {"edges", Stage::kEdges},
      {"boundary", Stage::kBoundary},         {"thinning", Stage::kThinning},
      {"contours", Stage::kContours},         {"segmentation", Stage::kSegmentation},
      {"representatives", Stage::kRepresentatives}, {"pipeline", Stage::kAll},
  };
  for (const std::string& m : maps) {
    const std::string tag = m.substr(0, m.find('.'));
    std::vector<benchmark::internal::Benchmark*> all;
    for (const auto& [stage_name, stage] : stages) {
      all.push_back(benchmark::RegisterBenchmark(("Stage/" + std::string(stage_name) + "/" + tag).c_str(),
                                                 stageCase, m, stage));
    }
    all.push_back(benchmark::RegisterBenchmark(("Detect/baseline_ff/" + tag).c_str(), detectFreeSpace, m));
    all.push_back(benchmark::RegisterBenchmark(("Detect/sf/" + tag).c_str(), stageCase, m, Stage::kAll));
    for (auto* b : all) {
      b->UseRealTime()->Unit(benchmark::kMillisecond);
      if (quick) b->Iterations(3);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  registerAll();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
