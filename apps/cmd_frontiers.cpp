#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/io/frontier_writers.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>

namespace surfront::cli {


void printStageTable(const FrontierResult& r) {
  std::printf("%-16s %10s %10s\n", "stage", "count", "ms");
  for (const auto& s : r.stages) std::printf("%-16s %10zu %10.2f\n", s.name.c_str(), s.count, s.ms);
  std::printf("%-16s %10s %10.2f\n", "total", "", r.total_ms);
}

Runner addFrontiersCommand(CLI::App& app) {
  struct Opts {
    std::string map;
    std::string out;
    std::string ply;
    std::vector<std::string> sets;
    bool json = false;
    bool list_params = false;
    std::string method = "sf";
    double radius_m = 0.25;
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "frontiers",
      "Detect surface frontiers (paper §III): normals, edges, boundary filter, thinning, contours,\n"
      "segmentation, representatives. Prints each stage's output count and time.");
  sub->add_option("MAP", o->map, "OctoMap file (.bt or .ot)");
  sub->add_option("--out", o->out, "Write the result JSON (representatives, contours, segments, stages)");
  sub->add_option("--ply", o->ply, "Write a coloured PLY of the surface, edge, frontier and thinned voxels "
                                   "and the representatives' s vectors");
  sub->add_option("--set", o->sets, "Set a pipeline parameter, name=value (repeatable; see --list-params)")
      ->allow_extra_args(false);  // one name=value per --set, so a MAP after it stays the MAP
  sub->add_flag("--json", o->json, "Print the stage table as JSON (method, stages, total_ms, counts; with\n"
                                   "--method both one object with keys sf and ff)");
  sub->add_flag("--list-params", o->list_params, "List every parameter with its default, unit, range and reason");
  sub->add_option("--method", o->method,
                  "sf: surface frontiers; ff: the free-space frontier baseline (free voxels next to Unknown,\n"
                  "clustered into 0.25 m patches); both: run both on the same map and compare. With both,\n"
                  "--out holds {\"sf\": ..., \"ff\": ...} and --ply X.ply writes X.ply (sf) and X_ff.ply (ff)")
      ->check(CLI::IsMember({"sf", "ff", "both"}))
      ->capture_default_str();
  CLI::Option* radius = sub->add_option("--radius", o->radius_m, "ff: patch radius in metres (the paper's 0.25 m)")
      ->capture_default_str();
  addCommonOptions(*sub, o->common);
  return [o, radius]() {
    if (o->method == "sf" && radius->count() > 0) {
      throw ParameterError("--radius applies to the free-space method; use it with --method ff or both");
    }
    if (o->method == "ff" && !o->sets.empty()) {
      throw ParameterError("--set applies to the surface pipeline; use it with --method sf or both");
    }
    PipelineParams params;
    for (const auto& s : o->sets) setPipelineParam(params, s);
    if (o->list_params) {
      printParamTable(pipelineParamInfo(), params);
      return kExitOk;
    }
    if (o->map.empty()) throw ParameterError("frontiers: MAP is required (see --help)");
    auto threads = applyThreads(o->common);
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const LoadedMap map = loadMap(o->map, lo);
    FreeSpaceParams ff_params;
    ff_params.cluster.radius_m = o->radius_m;
    const bool run_sf = o->method != "ff", run_ff = o->method != "sf";
    std::optional<FrontierResult> sf;
    std::optional<FreeSpaceResult> ff;
    if (run_sf) sf.emplace(Pipeline(params).run(map.store));
    if (run_ff) ff.emplace(runFreeSpacePipeline(map.store, ff_params));
    nlohmann::json sf_json, ff_json;
    if (sf) sf_json = frontierResultJson(*sf, map.store, params);
    if (ff) ff_json = freeSpaceResultJson(*ff, map.store, ff_params);
    if (!o->out.empty()) {
      if (sf && ff) writeJson({{"sf", sf_json}, {"ff", ff_json}}, o->out);
      else writeJson(sf ? sf_json : ff_json, o->out);
    }
    if (!o->ply.empty()) {
      if (sf) writeFrontierPly(*sf, map.store, o->ply);
      if (ff) {
        std::string path = o->ply;
        if (sf) {
          const std::size_t dot = path.rfind('.');
          const std::size_t slash = path.rfind('/');
          const bool has_ext = dot != std::string::npos && (slash == std::string::npos || dot > slash);
          path = has_ext ? path.substr(0, dot) + "_ff" + path.substr(dot) : path + "_ff";
        }
        writeFileAtomic(path, encodeFreeSpacePly(*ff, map.store));
      }
    }
    auto summary = [](const nlohmann::json& full) {
      return nlohmann::json{{"method", full["method"]}, {"stages", full["stages"]},
                            {"total_ms", full["total_ms"]}, {"counts", full["counts"]}};
    };
    if (o->json) {
      nlohmann::json j = (sf && ff) ? nlohmann::json{{"sf", summary(sf_json)}, {"ff", summary(ff_json)}}
                                    : summary(sf ? sf_json : ff_json);
      std::printf("%s\n", j.dump(2).c_str());
      return kExitOk;
    }
    if (sf) {
      if (ff) std::printf("surface frontiers (sf)\n");
      printStageTable(*sf);
    }
    if (ff) {
      if (sf) std::printf("\nfree-space frontiers (ff)\n");
      std::printf("%-16s %10s %10s\n", "stage", "count", "ms");
      for (const auto& st : ff->stages) std::printf("%-16s %10zu %10.2f\n", st.name.c_str(), st.count, st.ms);
      std::printf("%-16s %10s %10.2f\n", "total", "", ff->total_ms);
    }
    if (sf && ff) {
      std::printf("\ncomparison            sf           ff\n");
      std::printf("input voxels %12llu %12llu   (exposed occupied / free)\n",
                  static_cast<unsigned long long>(sf->normals.voxels.size()),
                  static_cast<unsigned long long>(map.store.freeCount()));
      std::printf("frontier voxels %9zu %12zu\n", sf->frontier.voxels.size(), ff->frontier.size());
      std::printf("representatives %9zu %12zu   (sf representatives / ff patches)\n",
                  sf->representatives.size(), ff->patches.size());
      std::printf("total ms %16.2f %12.2f   ff/sf time ratio %.2f\n", sf->total_ms, ff->total_ms,
                  sf->total_ms > 0 ? ff->total_ms / sf->total_ms : 0.0);
    }
    return kExitOk;
  };
}

}  // namespace surfront::cli
