// Shared pieces of the surfront subcommands: exit codes, thread control, map loading, JSON output.
#pragma once

#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include <surfront/core/param_table.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>

namespace surfront::cli {

// Exit codes (documented in docs/cli.md).
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;   // bad or unreadable input, failed output
inline constexpr int kExitUsage = 2;   // bad command line: missing argument, bad value
inline constexpr int kExitLimit = 3;   // a resource limit (memory budget) refused the work

// Options every subcommand that reads a map takes.
struct CommonOptions {
  int threads = 0;                    // 0: all cores
  std::string max_memory = "4G";      // budget for the map's expansion
};

void addCommonOptions(CLI::App& app, CommonOptions& o);
// Applies --threads for the life of the returned object.
[[nodiscard]] std::unique_ptr<tbb::global_control> applyThreads(const CommonOptions& o);
// Parses sizes such as 512M, 4G, 1000000 into bytes. Throws ParameterError.
[[nodiscard]] std::size_t parseBytes(const std::string& text, const std::string& option);

// The `info` facts of a loaded map as JSON (the schema in docs/cli.md).
[[nodiscard]] nlohmann::json infoJson(const LoadedMap& map, const std::string& path);
// Prints them as an aligned table.
void printInfo(const nlohmann::json& info);

// Prints a pipeline result's per-stage counts and times as a table.
void printStageTable(const FrontierResult& r);

// Prints a parameter table (`--list-params`): name, current value, unit, range, reason.
template <class Params>
void printParamTable(const std::vector<ParamSpec<Params>>& table, const Params& values) {
  std::size_t w = 9;
  for (const auto& info : table) w = std::max(w, info.name.size());
  const int width = static_cast<int>(w);
  std::printf("%-*s %10s  %-7s %-22s %s\n", width, "parameter", "value", "unit", "range", "why the default");
  for (const auto& info : table) {
    std::string range;
    for (const std::string& c : info.choices) range += (range.empty() ? "" : "|") + c;
    if (range.empty()) range = formatRange(info.min, info.max);
    const double v = info.get(values);
    char value[32];
    std::snprintf(value, sizeof value, "%g", v);
    std::printf("%-*s %10s  %-7s %-22s %s\n", width, info.name.c_str(),
                info.choices.empty() ? value : paramText(v, info.choices).c_str(), info.unit.c_str(),
                range.c_str(), info.reason.c_str());
  }
}

// Writes JSON (2-space indent, trailing newline) atomically.
void writeJson(const nlohmann::json& j, const std::string& path);

}  // namespace surfront::cli
