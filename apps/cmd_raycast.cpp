// surfront raycast: OctoMap's castRay over a file of rays, on the exact or the Embree back end.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>
#include <octomap/OcTreeStamped.h>
#include <tbb/blocked_range.h>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/io/ray_file.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/embree_ray_caster.h>
#include <surfront/visibility/exact_ray_caster.h>
#include <surfront/visibility/visibility.h>

namespace surfront::cli {
namespace {

using Clock = std::chrono::steady_clock;

// OctoMap's castRay on each ray, in parallel: castRay is const and only reads the tree.
template <class Tree>
std::vector<RayAnswer> octomapCastAll(const Tree& tree, const std::vector<RayQuery>& rays,
                                      bool ignore_unknown) {
  std::vector<RayAnswer> out(rays.size());
  parallelFor(tbb::blocked_range<std::size_t>(0, rays.size(), 256),
              [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                  octomap::point3d end(0, 0, 0);
                  out[i].hit = tree.castRay(toPoint3d(rays[i].origin),
                                            toPoint3d(rays[i].direction), end,
                                            ignore_unknown, rays[i].max_range);
                  out[i].end = toEigen(end);
                }
              });
  return out;
}

std::vector<RayAnswer> octomapCastAny(const octomap::AbstractOccupancyOcTree& tree,
                                      const std::vector<RayQuery>& rays, bool ignore_unknown) {
  if (const auto* t = dynamic_cast<const octomap::OcTree*>(&tree)) {
    return octomapCastAll(*t, rays, ignore_unknown);
  }
  if (const auto* t = dynamic_cast<const octomap::ColorOcTree*>(&tree)) {
    return octomapCastAll(*t, rays, ignore_unknown);
  }
  if (const auto* t = dynamic_cast<const octomap::OcTreeStamped*>(&tree)) {
    return octomapCastAll(*t, rays, ignore_unknown);
  }
  throw Error("--compare-octomap: unsupported tree type " + tree.getTreeType());
}

}  // namespace

Runner addRaycastCommand(CLI::App& app) {
  struct Opts {
    std::string map;
    std::string rays;
    std::string backend = "exact";
    std::string scene_quality;  // empty: not given
    bool ignore_unknown = false;
    std::string out;
    bool compare = false;
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "raycast",
      "Cast rays into a map with the semantics of OctoMap's OcTree::castRay.\n"
      "Reads one ray per line, 'ox oy oz dx dy dz max_range' (max_range <= 0: unlimited),\n"
      "and writes one line per ray in input order, 'hit end_x end_y end_z' (hit 1 or 0, end as\n"
      "castRay returns it; 0 0 0 where castRay leaves it unchanged). Prints rays/s on stderr.");
  sub->add_option("MAP", o->map, "OctoMap file (.bt or .ot)")->required();
  sub->add_option("--rays", o->rays, "Ray file, one ray per line")->required();
  sub->add_option("--backend", o->backend,
                  "exact: voxel traversal, identical to OctoMap; embree: BVH over surface faces,\n"
                  "occupancy only (needs --ignore-unknown)")
      ->check(CLI::IsMember({"exact", "embree"}))
      ->capture_default_str();
  sub->add_option("--scene-quality", o->scene_quality,
                  "--backend embree: Embree's build quality for the scene. low (the default)\n"
                  "builds fastest; medium and high (alike on the real maps) build about 2.5-3.5x\n"
                  "slower and trace about 1.2x faster: worth it from about a million rays on")
      ->check(CLI::IsMember({"low", "medium", "high"}));
  sub->add_flag("--ignore-unknown", o->ignore_unknown,
                "Let rays pass unknown cells (castRay's ignoreUnknownCells)");
  sub->add_option("--out", o->out, "Write the results here (atomically) instead of stdout");
  sub->add_flag("--compare-octomap", o->compare,
                "Also run OctoMap's castRay on the same rays; print agreement and speed ratio");
  addCommonOptions(*sub, o->common);
  return [o]() {
    auto threads = applyThreads(o->common);
    if (o->backend == "embree" && !o->ignore_unknown) {
      throw ParameterError(
          "--backend embree answers occupancy only: add --ignore-unknown, or use --backend exact");
    }
    if (o->backend != "embree" && !o->scene_quality.empty()) {
      throw ParameterError("--scene-quality is the Embree scene's: it needs --backend embree");
    }
    VisibilityOptions scene_options;
    if (o->scene_quality == "medium") scene_options.build_quality = RTC_BUILD_QUALITY_MEDIUM;
    if (o->scene_quality == "high") scene_options.build_quality = RTC_BUILD_QUALITY_HIGH;
    const std::vector<RayQuery> rays = readRayFile(o->rays);
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const std::unique_ptr<octomap::AbstractOccupancyOcTree> tree = readOctree(o->map, lo);
    ConvertOptions co;
    co.max_memory_bytes = lo.max_memory_bytes;
    const VoxelStore store = fromOctree(*tree, co);

    std::vector<RayAnswer> answers;
    double cast_s = 0.0;
    if (o->backend == "exact") {
      const ExactRayCaster caster(store);
      const auto t0 = Clock::now();
      answers = caster.castRays(rays, o->ignore_unknown);
      cast_s = secondsSince(t0);
    } else {
      const auto tb = Clock::now();
      const Visibility vis(store, scene_options);
      std::fprintf(stderr,
                   "raycast: Embree scene of %zu quads (%zu voxel faces), quality %s, built in "
                   "%.1f ms\n",
                   vis.stats().quads, vis.stats().faces,
                   o->scene_quality.empty() ? "low" : o->scene_quality.c_str(),
                   msSince(tb));
      const EmbreeRayCaster caster(store, vis);
      const auto t0 = Clock::now();
      answers = caster.castRays(rays, true);
      cast_s = secondsSince(t0);
    }
    const double rate = cast_s > 0 ? static_cast<double>(rays.size()) / cast_s : 0.0;
    std::fprintf(stderr, "raycast: %zu rays, backend %s, %.0f rays/s (%.3f s)\n", rays.size(),
                 o->backend.c_str(), rate, cast_s);

    std::string text;
    text.reserve(rays.size() * 40);
    char buf[128];
    for (const RayAnswer& a : answers) {
      // %.9g round-trips a float, so the output names the cell centre exactly.
      const int n = std::snprintf(buf, sizeof buf, "%d %.9g %.9g %.9g\n", a.hit ? 1 : 0,
                                  static_cast<double>(a.end.x()), static_cast<double>(a.end.y()),
                                  static_cast<double>(a.end.z()));
      text.append(buf, static_cast<std::size_t>(n));
    }
    if (o->out.empty()) {
      std::fwrite(text.data(), 1, text.size(), stdout);
      std::fflush(stdout);
    } else {
      writeFileAtomic(o->out, text);
    }

    if (o->compare) {
      const auto t0 = Clock::now();
      const std::vector<RayAnswer> want = octomapCastAny(*tree, rays, o->ignore_unknown);
      const double octo_s = secondsSince(t0);
      // Occupancy agreement: same hit/miss and, on a hit, the same cell. Strict: same `end` on
      // every ray (the Embree back end's miss ends are approximate by design).
      std::size_t agree = 0;
      std::size_t strict = 0;
      for (std::size_t i = 0; i < rays.size(); ++i) {
        const bool same_end = want[i].end == answers[i].end;
        if (want[i].hit == answers[i].hit && (!want[i].hit || same_end)) ++agree;
        if (want[i].hit == answers[i].hit && same_end) ++strict;
      }
      const double n = rays.empty() ? 1.0 : static_cast<double>(rays.size());
      std::fprintf(stderr,
                   "compare-octomap: agreement %.4f%% (%zu / %zu rays: hit/miss and hit cell), "
                   "%.4f%% with the same end on every ray; OctoMap castRay %.0f rays/s (%.3f s); "
                   "speed ratio %s / OctoMap %.1fx\n",
                   100.0 * agree / n, agree, rays.size(), 100.0 * strict / n,
                   octo_s > 0 ? rays.size() / octo_s : 0.0, octo_s, o->backend.c_str(),
                   cast_s > 0 ? octo_s / cast_s : 0.0);
    }
    return kExitOk;
  };
}

}  // namespace surfront::cli
