// `surfront explore`: one exploration mission in a simulated world (docs/design.md §7), and the shared
// mission runner that `surfront demo` uses.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "explore_run.h"
#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/io/mission_writers.h>
#include <surfront/io/scan_graph.h>
#include <surfront/io/world_loader.h>

namespace surfront::cli {

namespace {

WorldStart parseStart(const std::string& text) {
  WorldStart s;
  double v[3] = {0, 0, 0};
  int n = 0;
  std::size_t pos = 0;
  while (n < 3 && pos <= text.size()) {
    const std::size_t comma = text.find(',', pos);
    const std::string part = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    try {
      std::size_t used = 0;
      v[n] = std::stod(part, &used);
      if (used != part.size() || !std::isfinite(v[n])) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw ParameterError("--start must be x,y or x,y,yaw (metres, radians), got '" + text + "'");
    }
    ++n;
    if (comma == std::string::npos) break;
    pos = comma + 1;
    if (n == 3) throw ParameterError("--start must be x,y or x,y,yaw (metres, radians), got '" + text + "'");
  }
  if (n < 2) throw ParameterError("--start must be x,y or x,y,yaw (metres, radians), got '" + text + "'");
  s.x = v[0];
  s.y = v[1];
  s.yaw = v[2];
  return s;
}

}  // namespace

World resolveWorld(const std::string& name, const std::vector<std::string>& models_paths,
                   const std::optional<std::string>& start, bool add_floor) {
  WorldLoadOptions lo;
  lo.models_paths = models_paths;
  if (start) lo.start = parseStart(*start);
  lo.add_floor = add_floor;
  return loadMissionWorld(name, lo);
}

ExploreOutputs runExploreToDir(const World& world, const MissionParams& params, const std::string& out_dir,
                               const std::string& cache_dir, bool show_progress, bool quiet) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir)) {
    throw IoError(out_dir, "cannot create the output directory" + (ec ? ": " + ec.message() : std::string()));
  }
  ExploreOutputs outs;
  const auto t0 = std::chrono::steady_clock::now();
  const WorldTracer tracer(world.mesh);
  GroundTruthParams gp = params.groundTruth();
  gp.cache_dir = cache_dir;
  const GroundTruth truth(world, tracer, gp, params.threaded);
  if (!quiet) {
    std::fprintf(stderr, "world %s: %zu triangles; observable surface %zu voxels from %zu sensor positions (%s, %.1f s)\n",
                 world.name.c_str(), world.mesh.size(), truth.observable().size(), truth.sensorPoses(),
                 truth.fromCache() ? "cached" : "computed", truth.computeMs() / 1000.0);
  }
  const bool tty = isatty(fileno(stderr)) != 0;
  MissionProgress progress;
  if (show_progress) {
    progress = [&, tty](const StepRecord& s, const MissionResult& r) {
      // How far along: coverage of the observable surface, the targets still to visit and those given up.
      std::fprintf(stderr,
                   "%sstep %3d  coverage %5.1f%%  distance %6.1f m  time %6.0f s  targets %4zu left, %3zu given up"
                   "  %s %6.1f ms%s",
                   tty ? "\r" : "", s.step, 100.0 * s.coverage, s.distance_m, s.time_s, s.active_targets,
                   r.unresolvable_count, methodName(r.method), s.detect.total_ms + s.plan.total_ms, tty ? "" : "\n");
      std::fflush(stderr);
    };
  }
  Mapper final_map;
  outs.result = runMission(world, tracer, truth, params, progress, &final_map);
  if (show_progress && tty) std::fprintf(stderr, "\n");
  const std::filesystem::path dir(out_dir);
  outs.summary = missionSummaryJson(outs.result, params);
  outs.summary["wall_s"] = secondsSince(t0);
  writeJson(outs.summary, (dir / "summary.json").string());
  writeFileAtomic((dir / "steps.csv").string(), missionStepsCsv(outs.result, params));
  writeFileAtomic((dir / "trajectory.csv").string(), missionTrajectoryCsv(outs.result));
  final_map.writeBt((dir / "final_map.bt").string());
  if (params.record_scans) {
    // Each cloud in its sensor's frame, the sensor at its origin with the world's axes.
    std::vector<SensorScan> scans;
    scans.reserve(final_map.recordedScans().size());
    for (const RecordedScan& r : final_map.recordedScans()) {
      SensorScan s;
      s.pose = octomap::pose6d(r.origin, octomath::Quaternion());
      s.cloud.reserve(r.cloud.size());
      for (const octomap::point3d& p : r.cloud) s.cloud.push_back(p - r.origin);
      scans.push_back(std::move(s));
    }
    writeScanGraph(scans, (dir / "scans.graph").string());
  }
  writeMissionImages(outs.result, final_map, world, out_dir);
  return outs;
}

void printMissionSummary(const nlohmann::json& s) {
  std::printf("%-14s %s\n", "world", s["world"].get<std::string>().c_str());
  std::printf("%-14s %s\n", "method", s["method"].get<std::string>().c_str());
  std::printf("%-14s %.1f %%\n", "coverage", 100.0 * s["coverage"].get<double>());
  std::printf("%-14s %.1f m\n", "distance", s["distance_m"].get<double>());
  std::printf("%-14s %.0f s\n", "time", s["time_s"].get<double>());
  std::printf("%-14s %.1f s\n", "compute", s["compute_s"].get<double>());
  std::printf("%-14s %zu\n", "steps", s["steps"].get<std::size_t>());
  std::printf("%-14s %s (%s)\n", "termination", s["termination"].get<std::string>().c_str(),
              s["termination_detail"].get<std::string>().c_str());
  std::printf("%-14s %zu\n", "collisions", s["collisions"].get<std::size_t>());
}

Runner addExploreCommand(CLI::App& app) {
  struct Opts {
    std::string world = "office";
    std::string method = "sf";
    std::uint64_t seed = 1;
    std::string out = "explore_out";
    std::vector<std::string> models_paths;
    std::vector<std::string> sets;
    std::optional<std::string> start;
    std::string cache_dir = defaultCacheDir();
    int max_steps = -1;
    double max_time_s = -1;
    bool clear_max_range = false;
    bool compare = false;
    bool list_params = false;
    bool json = false;
    bool no_progress = false;
    bool add_floor = false;
    bool scans_graph = false;
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "explore",
      "Run one exploration mission in a simulated world: a ground robot with the paper's RGB-D sensor\n"
      "(58 x 45 deg, 3.5 m) maps into a real OctoMap octree (0.1 m), starts with a full turn, then\n"
      "repeats detect frontiers -> next best view -> drive there, scanning once a second, until no\n"
      "resolvable target has a valid view (termination complete; the step and time budgets are safety\n"
      "limits). Writes summary.json, steps.csv, trajectory.csv, final_map.bt, map.png (the final map\n"
      "and the trajectory), map_top.png, coverage_distance.png, coverage_time.png and gain.png\n"
      "(predicted against realised gain per step) into --out.");
  sub->add_option("--world", o->world,
                  "office (16 x 8 m), workshop (12 x 15 m), tiny (4 x 3 m), or a file: a Gazebo .world/.sdf\n"
                  "or a mesh (OBJ, PLY, STL, DAE)")
      ->capture_default_str();
  sub->add_option("--method", o->method,
                  "sf: surface frontiers; ff: the free-space frontier baseline; oracle: the clairvoyant reference "
                  "(knows the world: views chosen greedily by newly covered observable voxels, then toured)")
      ->check(CLI::IsMember({"sf", "ff", "oracle"}))
      ->capture_default_str();
  sub->add_option("--seed", o->seed, "Seed of the view sampling and the sensor noise")->capture_default_str();
  sub->add_option("--out", o->out, "Output directory (created)")->capture_default_str();
  sub->add_option("--models-path", o->models_paths, "Folder searched for model://NAME (repeatable)");
  sub->add_option("--start", o->start, "Robot start x,y[,yaw] (m, rad); default: the world's own");
  sub->add_option("--max-steps", o->max_steps, "Decision step budget (default 200; same as --set mission.max_steps)");
  sub->add_option("--max-time", o->max_time_s, "Simulated time budget in s (default 3600)");
  sub->add_flag("--clear-max-range", o->clear_max_range,
                "Rays without a return clear free space up to the range (OctoMap's default clears nothing)");
  sub->add_flag("--compare-detectors", o->compare,
                "Also run the other method's detector on every step's map (times and counts in steps.csv)");
  sub->add_option("--set", o->sets, "Set a parameter, name=value (repeatable; see --list-params)")
      ->allow_extra_args(false);
  sub->add_option("--cache-dir", o->cache_dir,
                  "Where the observable-surface ground truth is cached (\"\" to disable); default\n"
                  "$SURFRONT_CACHE_DIR, else $XDG_CACHE_HOME/surfront, else ~/.cache/surfront");
  sub->add_flag("--list-params", o->list_params, "List every parameter with its default, unit, range and reason");
  sub->add_flag("--json", o->json, "Print summary.json to stdout instead of the table");
  sub->add_flag("--no-progress", o->no_progress, "No progress line on stderr");
  sub->add_flag("--add-floor", o->add_floor,
                "A world file without a floor (a mesh of walls and furniture) gets a floor slab at its lowest "
                "point; without it such a world is an error");
  sub->add_flag("--scans-graph", o->scans_graph,
                "Also write scans.graph: every scan the robot inserted, as an OctoMap scan graph (replay it\n"
                "with surfront live --graph DIR/scans.graph --max-range 3.5, or OctoMap's graph2tree)");
  addCommonOptions(*sub, o->common);
  return [o]() {
    MissionParams params;
    params.record_scans = o->scans_graph;
    params.method = parseMethod(o->method);
    params.seed = o->seed;
    for (const auto& s : o->sets) setMissionParam(params, s);
    if (o->max_steps >= 0) params.max_steps = o->max_steps;
    if (o->max_time_s >= 0) params.max_time_s = o->max_time_s;
    if (o->clear_max_range) params.clear_max_range = true;
    params.compare_detectors = o->compare;
    if (o->list_params) {
      printParamTable(missionParamInfo(), params);
      return kExitOk;
    }
    params.validate();
    auto threads = applyThreads(o->common);
    const World world = resolveWorld(o->world, o->models_paths, o->start, o->add_floor);
    const ExploreOutputs outs = runExploreToDir(world, params, o->out, o->cache_dir, !o->no_progress && !o->json,
                                                o->json);
    if (o->json) {
      std::printf("%s\n", outs.summary.dump(2).c_str());
    } else {
      printMissionSummary(outs.summary);
      std::printf("%-14s %s/\n", "outputs", o->out.c_str());
    }
    return kExitOk;
  };
}

}  // namespace surfront::cli
