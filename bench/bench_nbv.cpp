// Time per next-best-view decision (paper §IV): detection + ground map + path cost +
// visibility scene + sampling + utility, on real maps from fixed poses, both methods. The total is
// the benchmark's time; each part is a counter (ms per decision), planner_ms all of them but the
// detection. NbvDecision/<sf|ff>/ is decideNextBestView (ground map, path cost and scene built while
// the detection runs); NbvDecision/<sf|ff>_sequential/ is the baseline in the same binary: the
// detection, then planNextBestView. These run the paper's planner (planner.gain=paper,
// planner.mode=greedy, Alg. 1 over [r_min, r_max]). NbvDecision/<sf|ff>_probes_tour/ is
// decideNextBestView with the defaults: the probe gain (sf), the views' worth limits, Alg. 1 in batches
// over every target and the tour.
//
// Frozen inputs, do not modify or the numbers are not comparable: the maps, the seed, and the poses,
// found once by taking, on a 15-cell lattice of the default ground map, the C_free cell with at least
// 0.6 m clearance whose Dijkstra reaches the most cells.
//
// SURFRONT_BENCH_SHORT=1: one iteration per case.
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "bench_common.h"
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>
#include <surfront/planner/planner.h>
#include <surfront/visibility/visibility.h>

namespace surfront {
namespace {

using surfront::bench::mapPath;
using surfront::bench::shortMode;



const VoxelStore* loaded(const std::string& name) { return surfront::bench::loadedStore(name); }

struct Case {
  std::string map;
  RobotPose pose;  // sensor at floor + 0.5 m
};

constexpr std::uint64_t kSeed = 1;

enum class Mode {
  kDecide,      // decideNextBestView: the setup (ground map, paths, scene) runs during the detection
  kSequential,  // the baseline: the detection, then planNextBestView
};

// kept_scene: the visibility scene is built once, outside the timed loop, and handed to the planner
// (its `scene`), as a mission loop that keeps one and update()s it after each map change would; on
// these static maps its per-decision cost is then nil, so that variant shows the decision without the
// scene build, not the cost of a mission step's update.
// The paper's planner, which the decide / sequential / kept-scene cases time.
NbvParams paperParams() {
  NbvParams p;
  p.gain = NbvGain::kPaper;
  p.mode = NbvMode::kGreedy;
  p.sampler.feasible_distance = false;
  return p;
}

void decision(benchmark::State& state, const Case& c, bool surface, Mode mode, bool kept_scene,
              const NbvParams& params) {
  const VoxelStore* s = loaded(c.map);
  if (s == nullptr) {
    state.SkipWithError(("cannot read " + mapPath(c.map)).c_str());
    return;
  }
  std::unique_ptr<Visibility> scene;
  if (kept_scene) scene = std::make_unique<Visibility>(*s);
  NbvTimings sum;
  double detection = 0;
  std::size_t views = 0, targets = 0, quads = 0;
  for (auto _ : state) {
    NbvResult r;
    if (mode == Mode::kDecide) {
      NbvDecision d = decideNextBestView(*s, c.pose, surface ? NbvMethod::kSurface : NbvMethod::kFreeSpace,
                                         params, kSeed, true, {}, {}, scene.get());
      detection += d.detection_ms;
      r = std::move(d.plan);
    } else if (surface) {
      const FrontierResult fr = Pipeline().run(*s);
      detection += fr.total_ms;
      r = planNextBestView(*s, fr, c.pose, params, kSeed, nullptr, true, scene.get());
    } else {
      const FreeSpaceResult fr = runFreeSpacePipeline(*s);
      detection += fr.total_ms;
      r = planNextBestView(*s, fr.patches, c.pose, params, kSeed, nullptr, true, scene.get());
    }
    sum.ground_ms += r.timings.ground_ms;
    sum.path_ms += r.timings.path_ms;
    sum.visibility_ms += r.timings.visibility_ms;
    sum.sampling_ms += r.timings.sampling_ms;
    sum.utility_ms += r.timings.utility_ms;
    sum.tour_ms += r.timings.tour_ms;
    sum.total_ms += r.timings.total_ms;
    views = r.views.size();
    targets = r.targets;
    quads = r.scene_quads;
    benchmark::DoNotOptimize(r);
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["detection_ms"] = detection / n;
  state.counters["ground_ms"] = sum.ground_ms / n;
  state.counters["path_ms"] = sum.path_ms / n;
  state.counters["visibility_ms"] = sum.visibility_ms / n;
  state.counters["sampling_ms"] = sum.sampling_ms / n;
  state.counters["utility_ms"] = sum.utility_ms / n;
  state.counters["tour_ms"] = sum.tour_ms / n;
  // Everything but the detection, summed; with kDecide the ground map, paths and scene ran during
  // the detection, so detection_ms + planner_ms exceeds the decision's time.
  state.counters["planner_ms"] = sum.total_ms / n;
  state.counters["scene_quads"] = static_cast<double>(quads);
  state.counters["views"] = static_cast<double>(views);
  state.counters["targets"] = static_cast<double>(targets);
}

void registerAll() {
  const bool quick = shortMode();
  const Case cases[] = {
      {"geb079.bt", RobotPose{Eigen::Vector3d(12.36, -0.36, 0.5), 0.0}},         // floor 0.0 m
      {"fr_078_tidyup.bt", RobotPose{Eigen::Vector3d(-6.725, -3.875, 0.3), 0.0}},  // floor -0.2 m
  };
  for (const Case& c : cases) {
    const std::string tag = c.map.substr(0, c.map.find('.'));
    for (const bool kept : {false, true}) {
      for (const Mode mode : {Mode::kDecide, Mode::kSequential}) {
        for (const bool surface : {true, false}) {
          const std::string impl = std::string(surface ? "sf" : "ff") +
                                   (mode == Mode::kSequential ? "_sequential" : "") + (kept ? "_kept_scene" : "");
          auto* b = benchmark::RegisterBenchmark(("NbvDecision/" + impl + "/" + tag).c_str(), decision, c, surface,
                                                 mode, kept, paperParams());
          b->UseRealTime()->Unit(benchmark::kMillisecond);
          if (quick) b->Iterations(1);
        }
      }
    }
    for (const bool surface : {true, false}) {
      const std::string impl = std::string(surface ? "sf" : "ff") + "_probes_tour";
      auto* b = benchmark::RegisterBenchmark(("NbvDecision/" + impl + "/" + tag).c_str(), decision, c, surface,
                                             Mode::kDecide, false, NbvParams{});
      b->UseRealTime()->Unit(benchmark::kMillisecond);
      if (quick) b->Iterations(1);
    }
  }
}

}  // namespace
}  // namespace surfront

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  surfront::registerAll();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
