// The free-space frontier baseline (docs/design.md §4) on each real map. Items are the map's free
// voxels, the input the free-space method has to scan (the paper's point: that input grows with free
// space).
//   FreeSpaceDetect/baseline_per_voxel/<map>: the plain loop, VoxelStore::state on every voxel and its
//                                             six faces (the tests' serial reference).
//   FreeSpaceDetect/surfront_serial/<map>:    detectFreeSpaceFrontiers, one thread.
//   FreeSpaceDetect/surfront/<map>:           detectFreeSpaceFrontiers, TBB.
//   FreeSpaceCluster/surfront/<map>:          clusterFrontiers (0.25 m) on the detected frontier, TBB.
//   FreeSpaceTotal/surfront/<map>:            detection + clustering, what the SF-vs-FF comparison times.
//   RayGain/surfront/<map>:                   rayCastGains for poses at free voxels; items are rays.
// SURFRONT_BENCH_SHORT=1: one iteration per case and 16 instead of 256 ray-gain poses, so CI runs it in
// seconds (most of what is left is loading the four maps).
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "bench_common.h"
#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/ray_gain.h>

namespace {

using surfront::bench::mapPath;
using surfront::bench::shortMode;

using namespace surfront;



const VoxelStore* loaded(const std::string& name) { return surfront::bench::loadedStore(name); }

const VoxelStore* storeOrSkip(benchmark::State& state, const std::string& name) {
  const VoxelStore* s = loaded(name);
  if (s == nullptr) state.SkipWithError(("cannot read " + mapPath(name)).c_str());
  return s;
}

void setCounters(benchmark::State& state, const VoxelStore& s, std::size_t frontier, std::size_t patches) {
  state.SetItemsProcessed(static_cast<std::int64_t>(s.freeCount()) * state.iterations());
  state.counters["free_voxels"] = static_cast<double>(s.freeCount());
  state.counters["frontier_voxels"] = static_cast<double>(frontier);
  if (patches > 0) state.counters["patches"] = static_cast<double>(patches);
}

std::size_t perVoxelBaseline(const VoxelStore& store) {
  std::size_t n = 0;
  for (const VoxelBlock& b : store.blocks()) {
    for (int l = 0; l < kBlockVoxels; ++l) {
      const Index3 v = b.voxelIndex(l);
      if (store.state(v) != VoxelState::kFree) continue;
      for (int f = 0; f < 6; ++f) {
        const auto& o = kNeighborOffsets[f];
        if (store.state(v + Index3(o[0], o[1], o[2])) == VoxelState::kUnknown) {
          ++n;
          break;
        }
      }
    }
  }
  return n;
}

void detectBaseline(benchmark::State& state, const std::string& name) {
  const VoxelStore* s = storeOrSkip(state, name);
  if (s == nullptr) return;
  std::size_t n = 0;
  for (auto _ : state) {
    n = perVoxelBaseline(*s);
    benchmark::DoNotOptimize(n);
  }
  setCounters(state, *s, n, 0);
}

void detect(benchmark::State& state, const std::string& name, bool threaded) {
  const VoxelStore* s = storeOrSkip(state, name);
  if (s == nullptr) return;
  std::size_t n = 0;
  for (auto _ : state) {
    const std::vector<Index3> f = detectFreeSpaceFrontiers(*s, threaded);
    n = f.size();
    benchmark::DoNotOptimize(f.data());
  }
  setCounters(state, *s, n, 0);
}

void cluster(benchmark::State& state, const std::string& name) {
  const VoxelStore* s = storeOrSkip(state, name);
  if (s == nullptr) return;
  const std::vector<Index3> f = detectFreeSpaceFrontiers(*s);
  std::size_t patches = 0;
  for (auto _ : state) {
    const std::vector<FrontierPatch> p = clusterFrontiers(*s, f);
    patches = p.size();
    benchmark::DoNotOptimize(p.data());
  }
  setCounters(state, *s, f.size(), patches);
}

void total(benchmark::State& state, const std::string& name) {
  const VoxelStore* s = storeOrSkip(state, name);
  if (s == nullptr) return;
  std::size_t n = 0, patches = 0;
  for (auto _ : state) {
    const std::vector<Index3> f = detectFreeSpaceFrontiers(*s);
    const std::vector<FrontierPatch> p = clusterFrontiers(*s, f);
    n = f.size();
    patches = p.size();
    benchmark::DoNotOptimize(p.data());
  }
  setCounters(state, *s, n, patches);
}

// Poses at the first free voxel of evenly strided blocks, yaws spread over the circle: frozen for a map.
std::vector<SensorPose> gainPoses(const VoxelStore& s, std::size_t n) {
  std::vector<SensorPose> poses;
  const std::size_t stride = std::max<std::size_t>(1, s.blockCount() / n);
  for (std::size_t slot = 0; slot < s.blockCount() && poses.size() < n; slot += stride) {
    const VoxelBlock& b = s.block(slot);
    for (int l = 0; l < kBlockVoxels; ++l) {
      if (b.state(l) != VoxelState::kFree) continue;
      poses.push_back({s.centre(b.voxelIndex(l)), 0.9 * static_cast<double>(poses.size())});
      break;
    }
  }
  return poses;
}

void rayGain(benchmark::State& state, const std::string& name) {
  const VoxelStore* s = storeOrSkip(state, name);
  if (s == nullptr) return;
  const std::vector<SensorPose> poses = gainPoses(*s, shortMode() ? 16 : 256);
  const std::size_t rays = gainRayDirections(0.0, {}).size();
  std::uint64_t sum = 0;
  for (auto _ : state) {
    const std::vector<std::uint64_t> g = rayCastGains(*s, poses);
    sum = 0;
    for (std::uint64_t x : g) sum += x;
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(poses.size() * rays) * state.iterations());
  state.counters["poses"] = static_cast<double>(poses.size());
  state.counters["mean_gain"] = poses.empty() ? 0.0 : static_cast<double>(sum) / poses.size();
}

void registerAll() {
  const bool quick = shortMode();
  for (const std::string m : {"geb079.bt", "fr_078_tidyup.bt", "freiburg1_360.bt", "fr_campus.bt"}) {
    const std::string tag = m.substr(0, m.find('.'));
    std::vector<benchmark::internal::Benchmark*> all = {
        benchmark::RegisterBenchmark(("FreeSpaceDetect/baseline_per_voxel/" + tag).c_str(), detectBaseline,
                                     m),
        benchmark::RegisterBenchmark(("FreeSpaceDetect/surfront_serial/" + tag).c_str(), detect, m, false),
        benchmark::RegisterBenchmark(("FreeSpaceDetect/surfront/" + tag).c_str(), detect, m, true),
        benchmark::RegisterBenchmark(("FreeSpaceCluster/surfront/" + tag).c_str(), cluster, m),
        benchmark::RegisterBenchmark(("FreeSpaceTotal/surfront/" + tag).c_str(), total, m),
        benchmark::RegisterBenchmark(("RayGain/surfront/" + tag).c_str(), rayGain, m),
    };
    for (auto* b : all) {
      b->UseRealTime()->Unit(benchmark::kMillisecond);
      if (quick) b->Iterations(1);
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
