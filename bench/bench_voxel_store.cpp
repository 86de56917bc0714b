// Conversion and neighbourhood-lookup throughput against OctoMap on the same maps, same binary.
//   Convert/baseline_serial_leaves/<map>: OctoMap's leaf iterator expanding every leaf (serial).
//   Convert/surfront/<map>:               fromOctree (parallel).
//   Neighbors26/baseline_octomap_search/<map>: OcTree::search on the 26 neighbours of exposed voxels.
//   Neighbors26/surfront_neighborhood/<map>:   the same lookups through BlockNeighborhood.
#include <bit>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "bench_common.h"
#include <surfront/map/octomap_io.h>

namespace {

using surfront::bench::mapPath;

using namespace surfront;


struct Loaded {
  std::unique_ptr<octomap::AbstractOccupancyOcTree> tree;
  std::unique_ptr<VoxelStore> store;
};

// Loaded once per map and kept: benchmark inputs are frozen.
const Loaded& loaded(const std::string& name) {
  static std::map<std::string, Loaded> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    Loaded l;
    l.tree = readOctree(mapPath(name));
    l.store = std::make_unique<VoxelStore>(fromOctree(*l.tree));
    it = cache.emplace(name, std::move(l)).first;
  }
  return it->second;
}

void convertBaseline(benchmark::State& state, const std::string& name) {
  const auto& tree = dynamic_cast<const octomap::OcTree&>(*loaded(name).tree);
  std::uint64_t voxels = 0;
  for (auto _ : state) {
    // The straightforward serial expansion a user would write: every leaf to its voxels in a hashed
    // block store.
    VoxelStore s(tree.getResolution());
    const unsigned depth = tree.getTreeDepth();
    voxels = 0;
    for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
      const int side = 1 << (depth - it.getDepth());
      const octomap::OcTreeKey k = it.getIndexKey();
      const Index3 lo(k[0] - kOctomapKeyOffset, k[1] - kOctomapKeyOffset, k[2] - kOctomapKeyOffset);
      s.fillBox(lo, lo + Index3::Constant(side - 1),
                tree.isNodeOccupied(*it) ? VoxelState::kOccupied : VoxelState::kFree);
      voxels += static_cast<std::uint64_t>(side) * side * side;
    }
    benchmark::DoNotOptimize(s.blockCount());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(voxels * state.iterations()));
}

void convertSurfront(benchmark::State& state, const std::string& name) {
  const auto& tree = *loaded(name).tree;
  std::uint64_t voxels = 0;
  for (auto _ : state) {
    VoxelStore s = fromOctree(tree);
    voxels = s.knownCount();
    benchmark::DoNotOptimize(s.blockCount());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(voxels * state.iterations()));
}

octomap::OcTreeKey keyOf(const Index3& v) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(v.x() + kOctomapKeyOffset),
                            static_cast<octomap::key_type>(v.y() + kOctomapKeyOffset),
                            static_cast<octomap::key_type>(v.z() + kOctomapKeyOffset));
}

// The first exposed voxels in store order, block by block, as the kernels visit them.
constexpr std::size_t kLookupVoxels = 50000;

void neighborsBaseline(benchmark::State& state, const std::string& name) {
  const auto& l = loaded(name);
  const auto& tree = dynamic_cast<const octomap::OcTree&>(*l.tree);
  const auto& exposed = l.store->exposedVoxels();
  const std::size_t n = std::min(kLookupVoxels, exposed.size());
  for (auto _ : state) {
    int occ = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Index3& v = exposed[i];
      for (const auto& o : kNeighborOffsets) {
        const octomap::OcTreeNode* node = tree.search(keyOf(v + Index3(o[0], o[1], o[2])));
        occ += (node != nullptr && tree.isNodeOccupied(node));
      }
    }
    benchmark::DoNotOptimize(occ);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(n * 26 * state.iterations()));
}

void neighborsSurfront(benchmark::State& state, const std::string& name) {
  const VoxelStore& s = *loaded(name).store;
  const auto& exposed = s.exposedVoxels();
  const std::size_t n = std::min(kLookupVoxels, exposed.size());
  // The kernels' access pattern: per block, one 27-block table, then mask tests.
  for (auto _ : state) {
    int occ = 0;
    Index3 last_block(INT32_MAX, 0, 0);
    BlockNeighborhood nb;
    for (std::size_t i = 0; i < n; ++i) {
      const Index3& v = exposed[i];
      const Index3 b = blockIndexOf(v);
      if (b != last_block) {
        nb = s.neighborhood(static_cast<std::size_t>(s.findSlot(b)));
        last_block = b;
      }
      occ += std::popcount(nb.occupancy27(v.x() & 7, v.y() & 7, v.z() & 7) & ~(1U << 13));
    }
    benchmark::DoNotOptimize(occ);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(n * 26 * state.iterations()));
}

void registerAll() {
  std::vector<std::string> maps = {"geb079.bt", "fr_campus.bt"};
  for (const auto& m : maps) {
    const std::string tag = m.substr(0, m.find('.'));
    auto* a = benchmark::RegisterBenchmark(("Convert/baseline_serial_leaves/" + tag).c_str(), convertBaseline, m);
    auto* b = benchmark::RegisterBenchmark(("Convert/surfront/" + tag).c_str(), convertSurfront, m);
    auto* c = benchmark::RegisterBenchmark(("Neighbors26/baseline_octomap_search/" + tag).c_str(), neighborsBaseline, m);
    auto* d = benchmark::RegisterBenchmark(("Neighbors26/surfront/" + tag).c_str(), neighborsSurfront, m);
    // Every case here is fast: in the harness's short mode --benchmark_min_time bounds the run.
    for (auto* x : {a, b, c, d}) x->UseRealTime()->Unit(benchmark::kMillisecond);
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
