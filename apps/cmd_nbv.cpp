#include <cstdio>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/error.h>
#include <surfront/io/nbv_writers.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/planner/planner.h>
#include <surfront/render/nbv_render.h>
#include <surfront/render/png_writer.h>

namespace surfront::cli {

namespace {

// "x,y,z,yaw" in metres and radians. "nan" parses, so that the planner's finiteness check names it.
RobotPose parsePose(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0')
      throw ParameterError("--pose: expected x,y,z,yaw (metres, radians), got '" + text + "'");
    v.push_back(x);
  }
  if (v.size() != 4) throw ParameterError("--pose: expected 4 numbers x,y,z,yaw, got '" + text + "'");
  RobotPose p;
  p.position_m = Eigen::Vector3d(v[0], v[1], v[2]);
  p.yaw_rad = v[3];
  return p;
}


}  // namespace

Runner addNbvCommand(CLI::App& app) {
  struct Opts {
    std::string map;
    std::string pose;
    std::string method = "sf";
    std::string out;
    std::string png;
    std::uint64_t seed = 1;
    std::vector<std::string> sets;
    bool list_params = false;
    bool json = false;
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "nbv",
      "Rank next-best views for a ground robot (paper §IV): ground map, path cost, view sampling\n"
      "(Alg. 1) around the frontiers, utility U = gamma I - (1 - gamma) C. Prints the best view.");
  sub->add_option("MAP", o->map, "OctoMap file (.bt or .ot)");
  sub->add_option("--pose", o->pose, "Robot pose x,y,z,yaw: the sensor's position (m) and heading (rad)");
  sub->add_option("--method", o->method,
                  "sf: views around surface frontier representatives, I = visible frontier length;\n"
                  "ff: views around free-space frontier patches, I = ray-cast Unknown count")
      ->check(CLI::IsMember({"sf", "ff"}))
      ->capture_default_str();
  sub->add_option("--out", o->out, "Write the views JSON (views best first, representatives, timings)");
  sub->add_option("--png", o->png, "Write a top-down PNG: ground map, frontiers, views, the path to the best");
  sub->add_option("--seed", o->seed, "Seed of the view sampling")->capture_default_str();
  sub->add_option("--set", o->sets, "Set a planner parameter, name=value (repeatable; see --list-params)")
      ->allow_extra_args(false);  // one name=value per --set, so a MAP after it stays the MAP
  sub->add_flag("--json", o->json,
                "Print the result JSON (the --out schema: views best first, representatives, timings) on\n"
                "stdout instead of the summary");
  sub->add_flag("--list-params", o->list_params, "List every parameter with its default, unit, range and reason");
  addCommonOptions(*sub, o->common);
  return [o]() {
    NbvParams params;
    for (const auto& s : o->sets) setNbvParam(params, s);
    params.validate();
    if (o->list_params) {
      printParamTable(nbvParamInfo(), params);
      return kExitOk;
    }
    if (o->map.empty()) throw ParameterError("nbv: MAP is required (see --help)");
    if (o->pose.empty()) throw ParameterError("nbv: --pose x,y,z,yaw is required");
    const RobotPose pose = parsePose(o->pose);
    auto threads = applyThreads(o->common);
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const LoadedMap map = loadMap(o->map, lo);
    // The ground map, path costs and visibility scene are built while the detection runs.
    NbvDecision d = decideNextBestView(map.store, pose, o->method == "sf" ? NbvMethod::kSurface : NbvMethod::kFreeSpace,
                                       params, o->seed);
    const std::vector<ViewTarget> targets = o->method == "sf"
                                                ? representativeTargets(map.store, d.frontiers.representatives)
                                                : patchTargets(d.free_space.patches);
    const NbvResult& result = d.plan;
    const double detection_ms = d.detection_ms;
    nlohmann::json j = nbvResultJson(result, targets, pose, params, o->method, o->seed);
    j["timings_ms"]["detection"] = detection_ms;
    j["timings_ms"]["decision"] = d.total_ms;
    if (!o->out.empty()) writeJson(j, o->out);
    if (!o->png.empty()) writePng(renderNbv(result, targets, pose), o->png);
    if (o->json) {
      std::printf("%s\n", j.dump(2).c_str());
      return kExitOk;
    }
    const NbvTimings& t = result.timings;
    std::printf("targets %zu, views %zu, floor z %.3f m (%s)\n", result.targets, result.views.size(),
                result.ground.floorZ(), result.ground.floorEstimated() ? "estimated" : "parameter");
    if (result.views.empty()) {
      std::printf("no view: %s\n", result.reason.c_str());
    } else {
      const NbvView& b = result.views.front();
      std::printf("best view: position %.2f %.2f %.2f yaw %.3f rad  I %.3f C %.3f U %.3f  sees %zu, path %.2f m\n",
                  b.pose.position_m.x(), b.pose.position_m.y(), b.pose.position_m.z(), b.pose.yaw_rad, b.info,
                  b.cost, b.utility, b.visible.size(), b.cost_m);
    }
    std::printf("ms: decision %.1f = detection %.1f, during it ground %.1f path %.1f visibility %.1f, then sampling "
                "%.1f utility %.1f\n",
                d.total_ms, detection_ms, t.ground_ms, t.path_ms, t.visibility_ms, t.sampling_ms, t.utility_ms);
    return kExitOk;
  };
}

}  // namespace surfront::cli
