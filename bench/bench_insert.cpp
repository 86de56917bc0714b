// Scan insertion against OctoMap's OcTree::insertPointCloud on the same clouds, same binary.
//   Insert/baseline_octomap/<case>: tree.insertPointCloud(cloud, origin, range, false, false).
//   Insert/surfront/<case>:         surfront::insertPointCloud's two steps, each timed in a
//                                   counter: computeScanUpdates (keys_ms, parallel) and
//                                   applyMortonUpdates (apply_ms, one walk of the tree, its
//                                   subtrees in parallel).
// Every iteration inserts into a fresh tree (its destruction is not timed); items are points. Both
// implementations report a hash of the last tree's .ot bytes (ot_hash), which must agree.
// <case>:
//   office_path_<res>_t<n>: 20 scans of the simulator's depth sensor (160 x 120, 3.5 m) along a
//                           path through the built-in office world, one after another into one tree,
//                           range 3.5 m (rays without a return become points 1 m past it, cut
//                           there, as the mapper makes them): 384,000 points.
//   sphere_<res>_t<n>:      one 360-degree scan from the middle of the office's south-middle room,
//                           720 azimuths x 280 elevations (-70 to +70 degrees) traced against the
//                           world, range 10 m (misses likewise cut): 201,600 points.
// <res>: 0.10 or 0.05 m. t<n>: a task_arena of n threads (OctoMap's call runs on one either way).
//
// Inputs are frozen (fixed poses, no noise): do not modify them, or the figures stop being
// comparable. SURFRONT_BENCH_SHORT=1 inserts 5 scans and a quarter of the sphere, two iterations
// per case, so CI runs the binary in seconds.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <octomap/OcTree.h>
#include <tbb/task_arena.h>

#include "bench_common.h"
#include <surfront/map/octree_insert.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/world.h>

namespace {

using surfront::bench::shortMode;

using namespace surfront;

struct Scan {
  octomap::Pointcloud cloud;
  octomap::point3d origin;
};

struct Workload {
  std::vector<Scan> scans;
  double range_m = 0.0;
  std::size_t points = 0;
};

octomap::point3d toPoint(const Eigen::Vector3d& p) {
  return {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())};
}

// A return a hair past the surface, a miss 1 m past the range (sim/mapper.cpp's cloud).
octomap::point3d measured(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double range,
                          double max_range) {
  return toPoint(origin + dir * (std::isfinite(range) ? range + 1e-4 : max_range + 1.0));
}

Workload officePath(int scans) {
  const World world = builtinWorld("office");
  const WorldTracer tracer(world.mesh);
  const DepthSensorSpec spec;
  Workload w;
  w.range_m = spec.range_m;
  for (int i = 0; i < scans; ++i) {
    // Along the corridor and back into the first rooms, turning.
    const double t = static_cast<double>(i) / (scans - 1);
    const Eigen::Vector3d o(1.0 + 14.0 * t, 4.0 + 0.5 * std::sin(9.0 * t), 0.6);
    const DepthScan s = renderDepth(tracer, spec, o, 2.0 * std::numbers::pi * 2.3 * t);
    Scan scan;
    scan.origin = toPoint(s.origin);
    for (std::size_t k = 0; k < s.range.size(); ++k) {
      scan.cloud.push_back(
          measured(s.origin, s.directions[k].cast<double>(), s.range[k], spec.range_m));
    }
    w.points += scan.cloud.size();
    w.scans.push_back(std::move(scan));
  }
  return w;
}

Workload sphere(int azimuths, int elevations) {
  const World world = builtinWorld("office");
  const WorldTracer tracer(world.mesh);
  Workload w;
  w.range_m = 10.0;
  const Eigen::Vector3d o(8.0, 1.6, 1.2);
  Scan scan;
  scan.origin = toPoint(o);
  for (int e = 0; e < elevations; ++e) {
    const double el = (-70.0 + 140.0 * (e + 0.5) / elevations) * std::numbers::pi / 180.0;
    for (int a = 0; a < azimuths; ++a) {
      const double az = 2.0 * std::numbers::pi * a / azimuths;
      const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                              std::sin(el));
      scan.cloud.push_back(measured(o, d, tracer.cast(o, d, w.range_m), w.range_m));
    }
  }
  w.points = scan.cloud.size();
  w.scans.push_back(std::move(scan));
  return w;
}

const Workload& workload(const std::string& name) {
  const bool quick = shortMode();
  if (name == "office_path") {
    static const Workload w = officePath(quick ? 5 : 20);
    return w;
  }
  static const Workload w = quick ? sphere(360, 140) : sphere(720, 280);
  return w;
}

double otHash(const octomap::OcTree& tree) {
  std::stringstream s;
  tree.write(s);
  return static_cast<double>(std::hash<std::string>{}(s.str()) & 0xffffffffU);
}

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void insert(benchmark::State& state, const std::string& name, double res, bool ours, int threads) {
  const Workload& w = workload(name);
  tbb::task_arena arena(threads);
  std::unique_ptr<octomap::OcTree> tree;
  double keys_ms = 0.0, apply_ms = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    tree = std::make_unique<octomap::OcTree>(res);  // the previous iteration's tree is freed here
    state.ResumeTiming();
    arena.execute([&] {
      for (const Scan& s : w.scans) {
        if (ours) {
          auto t0 = std::chrono::steady_clock::now();
          const std::vector<KeyUpdate> u = computeScanUpdates(res, s.cloud, s.origin, w.range_m);
          keys_ms += msSince(t0);
          t0 = std::chrono::steady_clock::now();
          applyMortonUpdates(*tree, u);
          apply_ms += msSince(t0);
        } else {
          tree->insertPointCloud(s.cloud, s.origin, w.range_m, false, false);
        }
      }
    });
    benchmark::DoNotOptimize(tree->size());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(w.points * state.iterations()));
  state.counters["nodes"] = static_cast<double>(tree->size());
  state.counters["ot_hash"] = otHash(*tree);
  if (ours) {
    const auto n = static_cast<double>(state.iterations());
    state.counters["keys_ms"] = keys_ms / n;
    state.counters["apply_ms"] = apply_ms / n;
  }
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  const bool quick = shortMode();
  for (const std::string name : {"office_path", "sphere"}) {
    for (const double res : {0.1, 0.05}) {
      for (const int t : {1, 2}) {
        const std::string c = name + (res == 0.1 ? "_0.10" : "_0.05") + "_t" + std::to_string(t);
        for (const bool ours : {false, true}) {
          auto* b = benchmark::RegisterBenchmark(
              ("Insert/" + std::string(ours ? "surfront/" : "baseline_octomap/") + c).c_str(),
              insert, name, res, ours, t);
          b->UseRealTime()->Unit(benchmark::kMillisecond);
          if (quick) b->Iterations(2);
        }
      }
    }
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
