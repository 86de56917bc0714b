// `surfront live`: replays an OctoMap scan graph as a running robot's mapping would (docs/cli.md):
// each scan inserted as graph2tree inserts it, the store and the frontiers brought up to date after
// each one, and what every update cost.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/io/frontier_writers.h>
#include <surfront/io/scan_graph.h>
#include <surfront/kernels/free_space_tracker.h>
#include <surfront/kernels/frontier_tracker.h>
#include <surfront/map/live_map.h>

namespace surfront::cli {

Runner addLiveCommand(CLI::App& app) {
  struct Opts {
    std::string graph;
    double resolution_m = 0.1;
    double max_range_m = -1.0;
    std::string method = "sf";
    std::string out = "surfront_live";
    std::vector<std::string> sets;
    bool compare_full = false;
    bool no_progress = false;
    int threads = 0;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "live",
      "Replay an OctoMap scan graph (.graph: what log2graph writes and graph2tree reads) as a robot's\n"
      "mapping would: each scan is inserted into the octree as graph2tree inserts it (the cloud\n"
      "transformed by its node's pose, from the pose's origin) and the frontiers are brought up to date\n"
      "after it, incrementally (both methods). Writes DIR/updates.jsonl (one line per scan), DIR/final_map.ot and\n"
      "DIR/final_map.bt (the bytes graph2tree -i FILE -o X -res R [-m M] writes as X.ot and X) and\n"
      "DIR/frontiers.json (the frontiers --out schema).");
  sub->add_option("--graph", o->graph, "The scan graph file")->required();
  sub->add_option("--resolution", o->resolution_m, "Octree resolution, metres (graph2tree's -res)")->capture_default_str();
  sub->add_option("--max-range", o->max_range_m,
                  "Maximum range of the rays, metres; a longer ray clears space up to it and marks no end\n"
                  "(graph2tree's -m; negative: unlimited)")
      ->capture_default_str();
  sub->add_option("--method", o->method,
                  "sf: surface frontiers; ff: the free-space baseline (both updated incrementally)")
      ->check(CLI::IsMember({"sf", "ff"}))
      ->capture_default_str();
  sub->add_option("--out", o->out, "Output directory")->capture_default_str();
  sub->add_option("--set", o->sets, "Set a surface pipeline parameter, name=value (see frontiers --list-params)")
      ->allow_extra_args(false);
  sub->add_flag("--compare-full", o->compare_full,
                "Also run the full pipeline (sf) or baseline (ff) after every scan and fail (exit 1,\n"
                "nothing written) at the first scan where the incremental result differs from it");
  sub->add_flag("--no-progress", o->no_progress, "No progress bar on stderr");
  sub->add_option("--threads", o->threads, "Worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  return [o]() {
    if (!(o->resolution_m > 0.0) || !std::isfinite(o->resolution_m)) {
      throw ParameterError("--resolution must be a positive number of metres");
    }
    if (!std::isfinite(o->max_range_m)) throw ParameterError("--max-range must be a number");
    const bool sf = o->method == "sf";
    if (!sf && !o->sets.empty()) throw ParameterError("--set applies to --method sf");
    PipelineParams params;
    for (const auto& s : o->sets) setPipelineParam(params, s);
    CommonOptions common;
    common.threads = o->threads;
    auto threads = applyThreads(common);

    // All the input first: nothing is written for a graph that does not read.
    ScanGraphInfo info;
    const std::vector<GraphScan> scans = readScanGraph(o->graph, &info);
    const auto t_start = std::chrono::steady_clock::now();

    LiveMap live(o->resolution_m);
    // graph2tree sets the sensor model to an empty tree's, through the probabilities: the same round
    // trip, so that the log-odds and the files are the same to the bit.
    {
      octomap::OcTree& tree = live.tree();
      const octomap::OcTree defaults(0.1);
      tree.setClampingThresMin(defaults.getClampingThresMin());
      tree.setClampingThresMax(defaults.getClampingThresMax());
      tree.setProbHit(defaults.getProbHit());
      tree.setProbMiss(defaults.getProbMiss());
    }
    SurfaceFrontierTracker tracker(params);
    const Pipeline full_pipeline(params);
    FreeSpaceFrontierTracker ff_tracker;
    const bool tty = isatty(fileno(stderr)) != 0;
    const bool progress = !o->no_progress;
    std::string lines;
    double insert_total = 0.0, update_total = 0.0;
    for (std::size_t i = 0; i < scans.size(); ++i) {
      const GraphScan& scan = scans[i];
      const InsertStats in = live.insertPointCloud(scan.cloud, scan.origin, o->max_range_m);
      const auto t0 = std::chrono::steady_clock::now();
      std::vector<std::uint64_t> added, removed;
      std::size_t frontier_voxels = 0, targets = 0, recomputed_blocks = 0, redetected_blocks = 0,
                  reclustered_tiles = 0;
      if (sf) {
        FrontierUpdate up = tracker.update(live.store());
        added = std::move(up.added);
        removed = std::move(up.removed);
        recomputed_blocks = up.recomputed_blocks;
        frontier_voxels = tracker.result().frontier.voxels.size();
        targets = tracker.result().representatives.size();
      } else {
        FreeSpaceUpdate up = ff_tracker.update(live.store());
        added = std::move(up.added);
        removed = std::move(up.removed);
        redetected_blocks = up.redetected_blocks;
        reclustered_tiles = up.reclustered_tiles;
        frontier_voxels = ff_tracker.frontierCount();
        targets = ff_tracker.patchCount();
      }
      const double frontier_ms = msSince(t0);
      const double update_ms = in.sync.sync_ms + in.sync.refresh_ms + frontier_ms;
      insert_total += in.insert_ms;
      update_total += update_ms;
      if (o->compare_full) {
        const std::string d =
            sf ? frontierDifference(tracker.result(), full_pipeline.run(live.store()))
               : freeSpaceDifference(ff_tracker.result(), runFreeSpacePipeline(live.store(), ff_tracker.params()));
        if (!d.empty()) {
          if (progress && tty) std::fprintf(stderr, "\n");
          throw Error("scan " + std::to_string(i) + " (node " + std::to_string(scan.id) +
                      "): the incremental frontiers differ from the full pipeline's: " + d);
        }
      }
      nlohmann::json line = {{"scan", i},
                             {"node", scan.id},
                             {"points", scan.cloud.size()},
                             {"insert_ms", in.insert_ms},
                             {"update_ms", update_ms},
                             {"sync_ms", in.sync.sync_ms + in.sync.refresh_ms},
                             {"frontier_ms", frontier_ms},
                             {"changed_voxels", in.sync.changed_voxels},
                             {"changed_blocks", in.sync.changed_blocks},
                             {"frontier_voxels", frontier_voxels},
                             {"representatives", targets},
                             {"added", added},
                             {"removed", removed}};
      if (sf) {
        line["recomputed_blocks"] = recomputed_blocks;
      } else {
        line["redetected_blocks"] = redetected_blocks;
        line["reclustered_tiles"] = reclustered_tiles;
      }
      lines += line.dump() + "\n";
      if (progress && (tty || (i + 1) * 10 / scans.size() != i * 10 / scans.size() || i + 1 == scans.size())) {
        const int filled = static_cast<int>(30 * (i + 1) / scans.size());
        std::fprintf(stderr, "%sscan %zu/%zu [%-30s] %3zu%%  %s %zu  insert %.1f ms  update %.2f ms%s",
                     tty ? "\r" : "", i + 1, scans.size(), std::string(static_cast<std::size_t>(filled), '#').c_str(),
                     100 * (i + 1) / scans.size(), sf ? "representatives" : "patches", targets, in.insert_ms,
                     update_ms, tty ? "" : "\n");
        std::fflush(stderr);
      }
    }
    if (progress && tty) std::fprintf(stderr, "\n");

    std::error_code ec;
    std::filesystem::create_directories(o->out, ec);
    if (ec || !std::filesystem::is_directory(o->out)) {
      throw IoError(o->out, "cannot create the output directory" + (ec ? ": " + ec.message() : std::string()));
    }
    const std::filesystem::path dir(o->out);
    writeFileAtomic((dir / "updates.jsonl").string(), lines);
    {
      // The full tree first, then the .bt: writeBinary makes the tree maximum-likelihood and prunes it,
      // as graph2tree's toMaxLikelihood + prune + writeBinary do. Nothing reads the tree after that.
      std::ostringstream ot(std::ios::binary), bt(std::ios::binary);
      live.tree().write(ot);
      writeFileAtomic((dir / "final_map.ot").string(), ot.str());
      live.tree().writeBinary(bt);
      writeFileAtomic((dir / "final_map.bt").string(), bt.str());
    }
    if (sf) {
      writeJson(frontierResultJson(tracker.result(), live.store(), params), (dir / "frontiers.json").string());
    } else {
      writeJson(freeSpaceResultJson(ff_tracker.result(), live.store(), ff_tracker.params()), (dir / "frontiers.json").string());
    }
    std::printf("%zu scans, %zu points (%zu edges in the graph); insertion %.1f ms, updates %.1f ms (%.3f ms per scan);"
                " %.1f s in all\n",
                scans.size(), info.points, info.edges, insert_total, update_total,
                update_total / static_cast<double>(scans.size()), secondsSince(t_start));
    std::printf("wrote %s: updates.jsonl, final_map.ot, final_map.bt, frontiers.json\n", o->out.c_str());
    return kExitOk;
  };
}

}  // namespace surfront::cli
