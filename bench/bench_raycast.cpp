// Ray casting throughput against OctoMap's castRay on the same rays, same maps, same binary.
//   Raycast/baseline_octomap/<map>_<rays>_t<n>: OcTree::castRay, TBB-parallel over rays (it is const).
//   Raycast/exact/<map>_<rays>_t<n>:            ExactRayCaster::castRays (same answers as OctoMap), in
//                                               AVX-512 lanes where the CPU has them (counter
//                                               lanes: 1 when it ran in lanes).
//   Raycast/exact_scalar/...:                   the same, one ray after another (RayLanes::kScalar).
//   Raycast/embree/<map>_<rays>_t<n>:           EmbreeRayCaster::castRays (occupancy only), on the
//                                               default scene (incremental, RTC_BUILD_QUALITY_LOW).
//   Raycast/embree_medium/...:                  the same on a scene built with
//                                               RTC_BUILD_QUALITY_MEDIUM.
//   Raycast/embree_unmerged/...:                the same on a scene of one quad per voxel face
//                                               (VisibilityOptions::merge_faces = false).
//   Raycast/bvh_only_embree/..., bvh_only_embree_medium/...: not castRay: one rtcIntersect1 per ray
//                                               on that scene (normalised direction, tfar = range +
//                                               a voxel, as EmbreeRayCaster asks it) and nothing
//                                               else, no origin cell, hit voxel or end. The bound on
//                                               any castRay built on Embree's traversal of the scene.
// <rays>: `gain`, rays from poses in free space to targets within 3.5 m (the information-gain
// workload); `long`, rays from free space in random directions with a 20 m range. All rays ignore
// unknown cells so that the three casters answer the same occupancy question. t<n>: a task_arena of
// n threads.
//   Visible/<impl>/<map>_t<n>:     the information-gain question itself, as the planner asks it: is
//                                   this exposed voxel visible from this sensor position? Fans of 64
//                                   targets within 3.5 m of a pose in free space. baseline_octomap:
//                                   castRay towards the target's centre, visible when the first
//                                   occupied cell is the target's (how an OctoMap planner asks it);
//                                   exact: the same through ExactRayCaster; embree: Visibility::visible
//                                   (one rtcOccluded1, the target's own faces excluded), which the
//                                   planner's gain and view tests call. Counters: the visible fraction
//                                   and the agreement with the baseline's answers.
//                                   exact_batch: the same castRay questions as one castRays batch.
//   SceneBuild/<scene>/<map>_t<n>:  a full Visibility build on an existing device (items: quads;
//                                   faces: the exposed voxel faces they cover;
//                                   faces_ms: the part spent on faces and per-chunk geometries).
//   SceneUpdate/<scene>/<map>_t<n>: update() after toggling one voxel of one block (items: updates;
//                                   first_update_ms: the one-off first update, see VisibilityOptions).
//   CasterUpdate/<impl>/<map>_t1:   the exact caster after toggling one voxel of one block (the
//                                   SceneUpdate edit). update: ExactRayCaster::update on the caster
//                                   made before the edit (counters: blocks_read, its return;
//                                   dense_table); baseline_construct: a new ExactRayCaster on the
//                                   edited store instead. Both serial, so t1 only.
//   EmbreeDevice/create: rtcNewDevice + rtcReleaseDevice, which the scene builds above exclude.
//
// Inputs are frozen (fixed seeds, fixed counts): do not modify them, or the figures stop being
// comparable. SURFRONT_BENCH_SHORT=1 casts a tenth of the rays and runs two iterations per case, so
// CI runs the binary in seconds.
#include <cstdlib>
#include <span>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>
#include <octomap/OcTree.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "bench_common.h"
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/embree_ray_caster.h>
#include <surfront/visibility/exact_ray_caster.h>
#include <surfront/visibility/visibility.h>

namespace {

using surfront::bench::mapPath;
using surfront::bench::shortMode;

using namespace surfront;


// Scene configurations compared by the benchmarks; "embree" is Visibility's default.
const std::map<std::string, VisibilityOptions>& sceneVariants() {
  static const std::map<std::string, VisibilityOptions> v = {
      {"embree", VisibilityOptions{}},
      {"embree_medium", VisibilityOptions{.build_quality = RTC_BUILD_QUALITY_MEDIUM}},
      {"embree_flat", VisibilityOptions{.incremental = false}},  // differs in update() only
      {"embree_unmerged", VisibilityOptions{.merge_faces = false}},
  };
  return v;
}

// One device for every scene, made before any timing: its creation is not part of a build.
const std::shared_ptr<const EmbreeDevice>& sharedDevice() {
  static const auto device = std::make_shared<const EmbreeDevice>();
  return device;
}

struct Loaded {
  std::unique_ptr<octomap::AbstractOccupancyOcTree> tree;
  std::unique_ptr<VoxelStore> store;
  std::map<std::string, std::unique_ptr<Visibility>> scenes;  // by variant, made on first use
  std::map<std::string, std::vector<RayQuery>> rays;
  // The Visible/ workload: sensor positions, their target voxels, and OctoMap's answers (made on
  // first use, for the agreement counter).
  std::vector<Eigen::Vector3f> points;
  std::vector<Index3> targets;
  std::vector<std::uint8_t> visible_baseline;

  const Visibility& scene(const std::string& variant) {
    std::unique_ptr<Visibility>& v = scenes[variant];
    if (!v) v = std::make_unique<Visibility>(sharedDevice(), *store, sceneVariants().at(variant));
    return *v;
  }
};

// A random free voxel, by rejection over blocks that hold free voxels.
class FreeSampler {
 public:
  explicit FreeSampler(const VoxelStore& store) : store_(store) {
    for (std::size_t s = 0; s < store.blockCount(); ++s) {
      const VoxelBlock& b = store.block(s);
      if (b.known.count() > b.occupied.count()) slots_.push_back(s);
    }
  }
  Eigen::Vector3f point(std::mt19937_64& rng) const {
    std::uniform_int_distribution<std::size_t> pick(0, slots_.size() - 1);
    std::uniform_int_distribution<int> local(0, kBlockVoxels - 1);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (;;) {
      const VoxelBlock& b = store_.block(slots_[pick(rng)]);
      const int l = local(rng);
      if (b.state(l) != VoxelState::kFree) continue;
      const Index3 v = b.voxelIndex(l);
      const double r = store_.resolution();
      return Eigen::Vector3d((v.x() + u(rng)) * r, (v.y() + u(rng)) * r, (v.z() + u(rng)) * r)
          .cast<float>();
    }
  }

 private:
  const VoxelStore& store_;
  std::vector<std::size_t> slots_;
};

std::vector<RayQuery> makeRays(const VoxelStore& store, bool gain, std::size_t n,
                               std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const FreeSampler free(store);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<RayQuery> rays(n);
  Eigen::Vector3f pose = free.point(rng);
  for (std::size_t i = 0; i < n; ++i) {
    // Gain rays come in fans of 64 from one pose, as a sensor's rays do.
    if (!gain || i % 64 == 0) pose = free.point(rng);
    Eigen::Vector3f d(g(rng), g(rng), g(rng));
    if (d.squaredNorm() == 0.0f) d = Eigen::Vector3f::UnitX();
    d.normalize();
    rays[i].origin = pose;
    if (gain) {
      const float len = static_cast<float>(0.2 + 3.3 * u(rng));
      rays[i].direction = d * len;  // to the target
      rays[i].max_range = len;
    } else {
      rays[i].direction = d;
      rays[i].max_range = 20.0;
    }
  }
  return rays;
}

// Fans of 64 exposed voxels whose centres lie 0.2 to 3.5 m from a random free point, by rejection.
void makeTargets(const VoxelStore& store, std::size_t n, std::uint64_t seed, std::vector<Eigen::Vector3f>* points,
                 std::vector<Index3>* targets) {
  std::mt19937_64 rng(seed);
  const FreeSampler free(store);
  const std::vector<Index3>& exposed = store.exposedVoxels();
  std::uniform_int_distribution<std::size_t> pick(0, exposed.size() - 1);
  while (points->size() < n) {
    const Eigen::Vector3f pose = free.point(rng);
    std::size_t found = 0;
    for (int tries = 0; tries < 100000 && found < 64 && points->size() < n; ++tries) {
      const Index3& v = exposed[pick(rng)];
      const Eigen::Vector3f c = store.centre(v).cast<float>();
      const float d = (c - pose).norm();
      if (d < 0.2f || d > 3.5f) continue;
      points->push_back(pose);
      targets->push_back(v);
      ++found;
    }
  }
}

std::size_t rayCount(bool gain) {
  const std::size_t n = gain ? 200'000 : 20'000;
  return shortMode() ? n / 10 : n;
}

Loaded& loaded(const std::string& name) {
  static std::map<std::string, Loaded> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    Loaded l;
    l.tree = readOctree(mapPath(name));
    l.store = std::make_unique<VoxelStore>(fromOctree(*l.tree));
    l.rays["gain"] = makeRays(*l.store, true, rayCount(true), 42);
    l.rays["long"] = makeRays(*l.store, false, rayCount(false), 43);
    makeTargets(*l.store, rayCount(true), 44, &l.points, &l.targets);
    it = cache.emplace(name, std::move(l)).first;
  }
  return it->second;
}

enum class Impl { kOctomap, kExact, kExactScalar, kExactBatch, kEmbree, kEmbreeBvhOnly };

// rtcIntersect1 alone for rays [r.begin(), r.end()): the ray EmbreeRayCaster traces for each
// (normalised direction, tfar = range + a voxel), without the rest of castRay. 1 where it hit.
void intersectOnly(RTCScene scene, std::span<const RayQuery> rays, float res,
                   const tbb::blocked_range<std::size_t>& r, std::uint8_t* hit) {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  for (std::size_t i = r.begin(); i != r.end(); ++i) {
    const Eigen::Vector3f d = rays[i].direction.normalized();
    RTCRayHit rh;
    rh.ray.org_x = rays[i].origin.x();
    rh.ray.org_y = rays[i].origin.y();
    rh.ray.org_z = rays[i].origin.z();
    rh.ray.dir_x = d.x();
    rh.ray.dir_y = d.y();
    rh.ray.dir_z = d.z();
    rh.ray.tnear = 0.0f;
    rh.ray.tfar = static_cast<float>(rays[i].max_range) + res;
    rh.ray.time = 0.0f;
    rh.ray.mask = 0xFFFFFFFFu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene, &context, &rh);
    hit[i] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? 1 : 0;
  }
}

void raycast(benchmark::State& state, const std::string& map, const std::string& kind, Impl impl,
             const std::string& variant, int threads) {
  Loaded& l = loaded(map);
  const std::vector<RayQuery>& rays = l.rays.at(kind);
  const auto& tree = dynamic_cast<const octomap::OcTree&>(*l.tree);
  const ExactRayCaster exact(*l.store,
                             impl == Impl::kExactScalar ? RayLanes::kScalar : RayLanes::kAutomatic);
  // Only the Embree cases build a scene: `variant` is empty for the others.
  std::optional<EmbreeRayCaster> embree;
  if (impl == Impl::kEmbree) embree.emplace(*l.store, l.scene(variant));
  const RTCScene bvh = impl == Impl::kEmbreeBvhOnly ? l.scene(variant).scene() : nullptr;
  const auto res = static_cast<float>(l.store->resolution());
  tbb::task_arena arena(threads);
  std::size_t hits = 0;
  for (auto _ : state) {
    hits = 0;
    arena.execute([&] {
      if (impl == Impl::kOctomap) {
        std::vector<std::uint8_t> hit(rays.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 64),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              octomap::point3d end;
                              hit[i] = tree.castRay(toPoint3d(rays[i].origin),
                                                    toPoint3d(rays[i].direction), end, true,
                                                    rays[i].max_range);
                            }
                          });
        for (auto h : hit) hits += h;
      } else if (impl == Impl::kEmbreeBvhOnly) {
        std::vector<std::uint8_t> hit(rays.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 64),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                            intersectOnly(bvh, rays, res, r, hit.data());
                          });
        for (auto h : hit) hits += h;
      } else {
        const std::vector<RayAnswer> a = impl == Impl::kEmbree ? embree->castRays(rays, true)
                                                               : exact.castRays(rays, true);
        for (const RayAnswer& x : a) hits += x.hit;
      }
    });
    benchmark::DoNotOptimize(hits);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(rays.size() * state.iterations()));
  state.counters["hit_fraction"] = static_cast<double>(hits) / static_cast<double>(rays.size());
  if (impl == Impl::kExact || impl == Impl::kExactScalar) state.counters["lanes"] = exact.usesLanes();
}

// castRay towards the target's centre (range: its distance plus a voxel): visible when the first
// occupied cell is the target's.
template <class Caster>
bool firstHitIsTarget(const Caster& caster, const VoxelStore& store, const Eigen::Vector3f& point,
                      const Index3& target) {
  const double res = store.resolution();
  const Eigen::Vector3f c = store.centre(target).cast<float>();
  octomap::point3d end;
  const octomap::point3d o = toPoint3d(point);
  const octomap::point3d d = toPoint3d(c - point);
  if (!caster.castRay(o, d, end, true, static_cast<double>((c - point).norm()) + res)) return false;
  return (toEigen(end) - c).cwiseAbs().maxCoeff() < 0.25 * res;
}

void visibleQueries(benchmark::State& state, const std::string& map, Impl impl, int threads) {
  Loaded& l = loaded(map);
  const auto& tree = dynamic_cast<const octomap::OcTree&>(*l.tree);
  const ExactRayCaster exact(*l.store);
  const Visibility* scene = impl == Impl::kEmbree ? &l.scene("embree") : nullptr;
  tbb::task_arena arena(threads);
  const std::size_t n = l.points.size();
  std::vector<std::uint8_t> visible(n);
  const auto viaCastRay = [&](const auto& caster) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        visible[i] = firstHitIsTarget(caster, *l.store, l.points[i], l.targets[i]) ? 1 : 0;
      }
    });
  };
  for (auto _ : state) {
    arena.execute([&] {
      if (impl == Impl::kOctomap) {
        viaCastRay(tree);
      } else if (impl == Impl::kExact) {
        viaCastRay(exact);
      } else if (impl == Impl::kExactBatch) {
        // The same castRay questions in one castRays batch (in lanes where the CPU has them).
        const double res = l.store->resolution();
        std::vector<RayQuery> q(n);
        for (std::size_t i = 0; i < n; ++i) {
          const Eigen::Vector3f d = l.store->centre(l.targets[i]).cast<float>() - l.points[i];
          q[i] = {l.points[i], d, static_cast<double>(d.norm()) + res};
        }
        const std::vector<RayAnswer> a = exact.castRays(q, true);
        for (std::size_t i = 0; i < n; ++i) {
          const Eigen::Vector3f c = l.store->centre(l.targets[i]).cast<float>();
          visible[i] = a[i].hit && (a[i].end - c).cwiseAbs().maxCoeff() < 0.25 * res ? 1 : 0;
        }
      } else {
        visible = scene->visible(l.points, l.targets);
      }
    });
    benchmark::DoNotOptimize(visible.data());
  }
  // Untimed: the baseline's answers, for the agreement.
  std::vector<std::uint8_t>& want = l.visible_baseline;
  if (want.empty()) {
    want.resize(n);
    for (std::size_t i = 0; i < n; ++i) want[i] = firstHitIsTarget(tree, *l.store, l.points[i], l.targets[i]) ? 1 : 0;
  }
  std::size_t seen = 0, agree = 0;
  for (std::size_t i = 0; i < n; ++i) seen += visible[i], agree += visible[i] == want[i];
  state.SetItemsProcessed(static_cast<std::int64_t>(n * state.iterations()));
  state.counters["visible_fraction"] = static_cast<double>(seen) / static_cast<double>(n);
  state.counters["agreement"] = static_cast<double>(agree) / static_cast<double>(n);
}

void sceneBuild(benchmark::State& state, const std::string& map, const std::string& variant,
                int threads) {
  const Loaded& l = loaded(map);
  const VisibilityOptions& options = sceneVariants().at(variant);
  const std::shared_ptr<const EmbreeDevice>& device = sharedDevice();
  tbb::task_arena arena(threads);
  std::size_t faces = 0;
  std::size_t quads = 0;
  std::size_t chunks = 0;
  double faces_ms = 0.0;
  for (auto _ : state) {
    arena.execute([&] {
      const Visibility v(device, *l.store, options);
      faces = v.stats().faces;
      quads = v.stats().quads;
      chunks = v.stats().chunks;
      faces_ms += v.stats().faces_ms;
    });
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(quads * state.iterations()));
  state.counters["faces"] = static_cast<double>(faces);
  state.counters["quads"] = static_cast<double>(quads);
  state.counters["chunks"] = static_cast<double>(chunks);
  state.counters["faces_ms"] = faces_ms / static_cast<double>(state.iterations());
  state.counters["ns_per_quad"] = benchmark::Counter(
      static_cast<double>(quads), benchmark::Counter::kIsIterationInvariantRate |
                                      benchmark::Counter::kInvert);
}

void sceneUpdate(benchmark::State& state, const std::string& map, const std::string& variant,
                 int threads) {
  // Its own copy of the store, so the edits do not touch the frozen inputs of the other cases.
  const Loaded& l = loaded(map);
  VoxelStore store = *l.store;
  tbb::task_arena arena(threads);
  std::unique_ptr<Visibility> vis;
  arena.execute([&] {
    vis = std::make_unique<Visibility>(sharedDevice(), store, sceneVariants().at(variant));
    // The first update moves an incremental scene from its flat BVH to the two-level layout; time
    // it apart, so the loop measures the per-edit cost.
    vis->update(store);
  });
  state.counters["first_update_ms"] = vis->stats().build_ms;
  // One exposed voxel in the middle of the map's exposed list: toggling it changes one block.
  const Index3 v = l.store->exposedVoxels()[l.store->exposedVoxels().size() / 2];
  bool occupied = true;
  std::size_t rebuilt = 0;
  for (auto _ : state) {
    state.PauseTiming();
    occupied = !occupied;
    store.setState(v, occupied ? VoxelState::kOccupied : VoxelState::kFree);
    state.ResumeTiming();
    arena.execute([&] { vis->update(store); });
    rebuilt = vis->stats().rebuilt_chunks;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["rebuilt_chunks"] = static_cast<double>(rebuilt);
}

// The exact caster brought up to date after a one-voxel edit: update() on the caster made before it,
// or (fresh) a new caster on the edited store.
void casterUpdate(benchmark::State& state, const std::string& map, bool fresh) {
  // Its own copy of the store, so the edits do not touch the frozen inputs of the other cases.
  const Loaded& l = loaded(map);
  VoxelStore store = *l.store;
  std::optional<ExactRayCaster> caster(std::in_place, store);
  const Index3 v = l.store->exposedVoxels()[l.store->exposedVoxels().size() / 2];
  bool occupied = true;
  std::size_t read = 0;
  for (auto _ : state) {
    state.PauseTiming();
    occupied = !occupied;
    store.setState(v, occupied ? VoxelState::kOccupied : VoxelState::kFree);
    if (fresh) caster.reset();  // the old caster's release is not part of the new one's cost
    state.ResumeTiming();
    if (fresh) {
      caster.emplace(store);
    } else {
      read = caster->update();
    }
    benchmark::DoNotOptimize(&*caster);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  if (!fresh) state.counters["blocks_read"] = static_cast<double>(read);
  state.counters["dense_table"] = caster->denseBlockTable();
}

void deviceCreate(benchmark::State& state) {
  for (auto _ : state) {
    const EmbreeDevice device;
    benchmark::DoNotOptimize(device.get());
  }
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  const bool quick = shortMode();
  auto* dc = benchmark::RegisterBenchmark("EmbreeDevice/create", deviceCreate);
  dc->UseRealTime()->Unit(benchmark::kMillisecond);
  if (quick) dc->Iterations(3);
  for (const std::string map : {"geb079.bt", "fr_078_tidyup.bt"}) {
    const std::string tag = map.substr(0, map.find('.'));
    for (int t : {1, 2}) {
      const std::string ts = "_t" + std::to_string(t);
      for (const std::string kind : {"gain", "long"}) {
        const std::string c = tag + "_" + kind + ts;
        std::vector<benchmark::internal::Benchmark*> cases = {
            benchmark::RegisterBenchmark(("Raycast/baseline_octomap/" + c).c_str(), raycast, map,
                                         kind, Impl::kOctomap, std::string(), t),
            benchmark::RegisterBenchmark(("Raycast/exact/" + c).c_str(), raycast, map, kind,
                                         Impl::kExact, std::string(), t),
            benchmark::RegisterBenchmark(("Raycast/exact_scalar/" + c).c_str(), raycast, map, kind,
                                         Impl::kExactScalar, std::string(), t)};
        // embree_flat traces the same flat BVH as embree: it differs in update() only.
        for (const std::string variant : {"embree", "embree_medium", "embree_unmerged"}) {
          cases.push_back(benchmark::RegisterBenchmark(("Raycast/" + variant + "/" + c).c_str(),
                                                       raycast, map, kind, Impl::kEmbree, variant,
                                                       t));
        }
        for (const std::string variant : {"embree", "embree_medium"}) {
          cases.push_back(benchmark::RegisterBenchmark(
              ("Raycast/bvh_only_" + variant + "/" + c).c_str(), raycast, map, kind,
              Impl::kEmbreeBvhOnly, variant, t));
        }
        for (auto* x : cases) {
          x->UseRealTime()->Unit(benchmark::kMillisecond);
          if (quick) x->Iterations(2);
        }
      }
      for (const auto& [name, impl] :
           {std::pair{"baseline_octomap", Impl::kOctomap}, std::pair{"exact", Impl::kExact},
            std::pair{"exact_batch", Impl::kExactBatch}, std::pair{"embree", Impl::kEmbree}}) {
        auto* v = benchmark::RegisterBenchmark(("Visible/" + std::string(name) + "/" + tag + ts).c_str(), visibleQueries,
                                               map, impl, t);
        v->UseRealTime()->Unit(benchmark::kMillisecond);
        if (quick) v->Iterations(2);
      }
      if (t == 1) {
        for (const auto& [name, fresh] :
             {std::pair{"baseline_construct", true}, std::pair{"update", false}}) {
          auto* cu = benchmark::RegisterBenchmark(
              ("CasterUpdate/" + std::string(name) + "/" + tag + ts).c_str(), casterUpdate, map, fresh);
          cu->UseRealTime()->Unit(benchmark::kMicrosecond);
          if (quick) cu->Iterations(20);
        }
      }
      for (const auto& [variant, options] : sceneVariants()) {
        auto* sb = benchmark::RegisterBenchmark(
            ("SceneBuild/" + variant + "/" + tag + ts).c_str(), sceneBuild, map, variant, t);
        auto* su = benchmark::RegisterBenchmark(
            ("SceneUpdate/" + variant + "/" + tag + ts).c_str(), sceneUpdate, map, variant, t);
        sb->UseRealTime()->Unit(benchmark::kMillisecond);
        su->UseRealTime()->Unit(benchmark::kMicrosecond);
        if (quick) {
          sb->Iterations(2);
          su->Iterations(20);
        }
      }
    }
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
