#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "cli_common.h"
#include "commands.h"
#include "explore_run.h"
#include <surfront/core/error.h>
#include <surfront/io/frontier_writers.h>
#include <surfront/io/nbv_writers.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/planner/planner.h>
#include <surfront/render/nbv_render.h>
#include <surfront/render/png_writer.h>
#include <surfront/sim/box_world.h>

namespace surfront::cli {

Runner addDemoCommand(CLI::App& app) {
  struct Opts {
    std::string out = "surfront_demo";
    double resolution = 0.05;
    bool skip_mission = false;
    std::string world = "office";
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "demo", "The built-in default, no file needed. First one surface frontier exploration mission in the\n"
              "built-in office (as `surfront explore --world office --method sf --seed 1`), written to\n"
              "OUT/mission/: summary.json, steps.csv, trajectory.csv, final_map.bt, map.png,\n"
              "map_top.png, coverage_distance.png, coverage_time.png, gain.png. Then the pipeline on a single map:\n"
              "scans of a procedural room into a real OctoMap octree, written as OUT/demo_map.bt, loaded\n"
              "back, its info, the surface frontiers and the next best view from the scan pose:\n"
              "OUT/info.json, OUT/frontiers.json, OUT/frontiers.ply, OUT/views.json and OUT/views.png.");
  sub->add_option("--out", o->out, "Output directory")->capture_default_str();
  sub->add_option("--resolution", o->resolution, "Map resolution in metres")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 1.0));
  sub->add_option("--world", o->world, "World of the mission (office, workshop, tiny, or a file)")->capture_default_str();
  sub->add_flag("--skip-mission", o->skip_mission, "Only the single-map part (a second instead of about a minute)");
  addCommonOptions(*sub, o->common);
  return [o]() {
    auto threads = applyThreads(o->common);
    std::error_code ec;
    std::filesystem::create_directories(o->out, ec);
    if (ec) throw IoError(o->out, "cannot create the output directory: " + ec.message());
    if (!o->skip_mission) {
      std::printf("exploration mission: %s world, surface frontiers, seed 1\n", o->world.c_str());
      const World world = resolveWorld(o->world, {}, std::nullopt);
      MissionParams mp;
      const std::string mdir = (std::filesystem::path(o->out) / "mission").string();
      const ExploreOutputs outs = runExploreToDir(world, mp, mdir, defaultCacheDir(), true, false);
      printMissionSummary(outs.summary);
      std::printf("wrote %s/: summary.json, steps.csv, trajectory.csv, final_map.bt, map.png, map_top.png,\n"
                  "  coverage_distance.png, coverage_time.png, gain.png\n\n",
                  mdir.c_str());
    }
    std::printf("building the demo map (procedural room, 22 simulated scans, %.2f m)\n", o->resolution);
    auto tree = makeDemoOctree(o->resolution);
    const std::string map_path = (std::filesystem::path(o->out) / "demo_map.bt").string();
    VoxelStore store = fromOctree(*tree);
    writeBt(store, map_path);
    std::printf("wrote %s\n\n", map_path.c_str());
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const LoadedMap map = loadMap(map_path, lo);
    const nlohmann::json info = infoJson(map, map_path);
    printInfo(info);
    writeJson(info, (std::filesystem::path(o->out) / "info.json").string());

    const PipelineParams params;
    const FrontierResult r = Pipeline(params).run(map.store);
    std::printf("\nsurface frontiers\n");
    printStageTable(r);
    const std::filesystem::path dir(o->out);
    writeFrontierJson(r, map.store, params, (dir / "frontiers.json").string());
    writeFrontierPly(r, map.store, (dir / "frontiers.ply").string());

    // The next best view from where the demo's scans were taken (paper §IV).
    RobotPose pose;
    pose.position_m = Eigen::Vector3d(1.2, 1.2, 0.5);
    pose.yaw_rad = 0.0;
    const NbvParams nbv_params;
    const NbvResult nbv = planNextBestView(map.store, r, pose, nbv_params, /*seed=*/1);
    const std::vector<ViewTarget> targets = representativeTargets(map.store, r.representatives);
    writeJson(nbvResultJson(nbv, targets, pose, nbv_params, "sf", 1), (dir / "views.json").string());
    writePng(renderNbv(nbv, targets, pose), (dir / "views.png").string());
    if (nbv.views.empty()) {
      std::printf("\nnext best view: none (%s)\n", nbv.reason.c_str());
    } else {
      const NbvView& best = nbv.views.front();
      std::printf("\nnext best view from (1.2, 1.2): %zu candidates; best at (%.2f, %.2f) yaw %.2f rad, "
                  "sees %zu representatives, path %.2f m, U %.3f\n",
                  nbv.views.size(), best.pose.position_m.x(), best.pose.position_m.y(), best.pose.yaw_rad,
                  best.visible.size(), best.cost_m, best.utility);
    }
    std::printf("\nwrote %s: info.json, frontiers.json, frontiers.ply, views.json, views.png\n",
                dir.c_str());
    return kExitOk;
  };
}

}  // namespace surfront::cli
