#include <cstdio>
#include <memory>
#include <string>

#include "cli_common.h"
#include "commands.h"

namespace surfront::cli {

Runner addInfoCommand(CLI::App& app) {
  struct Opts {
    std::string map;
    bool json = false;
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "info", "Load an OctoMap map (.bt or .ot) into the voxel store and print its facts:\n"
              "resolution, bounds, occupied/free/exposed voxel counts at full resolution, blocks,\n"
              "memory, load and convert times.");
  sub->add_option("MAP", o->map, "OctoMap file (.bt or .ot)")->required();
  sub->add_flag("--json", o->json, "Print one JSON object instead of the table");
  addCommonOptions(*sub, o->common);
  return [o]() {
    auto threads = applyThreads(o->common);
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const LoadedMap map = loadMap(o->map, lo);
    const nlohmann::json j = infoJson(map, o->map);
    if (o->json) {
      std::printf("%s\n", j.dump(2).c_str());
    } else {
      printInfo(j);
    }
    return kExitOk;
  };
}

}  // namespace surfront::cli
