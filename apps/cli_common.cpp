#include "cli_common.h"

#include <cmath>
#include <cstdio>
#include <iostream>
#include <thread>

#include <tbb/info.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>

namespace surfront::cli {

void addCommonOptions(CLI::App& app, CommonOptions& o) {
  app.add_option("--threads", o.threads, "Worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  app.add_option("--max-memory", o.max_memory,
                 "Memory budget for the map's voxel store, e.g. 512M or 4G; a bigger map is refused")
      ->capture_default_str();
}

std::unique_ptr<tbb::global_control> applyThreads(const CommonOptions& o) {
  if (o.threads <= 0) return nullptr;
  return std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                               static_cast<std::size_t>(o.threads));
}

std::size_t parseBytes(const std::string& text, const std::string& option) {
  std::size_t pos = 0;
  double v = 0;
  try {
    v = std::stod(text, &pos);
  } catch (const std::exception&) {
    throw ParameterError(option + ": expected a size such as 512M or 4G, got '" + text + "'");
  }
  std::string suffix = text.substr(pos);
  double mult = 1;
  if (suffix == "" || suffix == "B") mult = 1;
  else if (suffix == "K" || suffix == "KiB") mult = 1024.0;
  else if (suffix == "M" || suffix == "MiB") mult = 1024.0 * 1024;
  else if (suffix == "G" || suffix == "GiB") mult = 1024.0 * 1024 * 1024;
  else if (suffix == "T" || suffix == "TiB") mult = 1024.0 * 1024 * 1024 * 1024;
  else throw ParameterError(option + ": unknown size suffix '" + suffix + "' (use K, M, G or T)");
  if (!std::isfinite(v) || v <= 0) throw ParameterError(option + ": must be positive, got '" + text + "'");
  return static_cast<std::size_t>(v * mult);
}

nlohmann::json infoJson(const LoadedMap& map, const std::string& path) {
  const VoxelStore& s = map.store;
  nlohmann::json j;
  j["path"] = path;
  j["tree_type"] = map.tree_type;
  j["resolution"] = s.resolution();
  Index3 lo, hi;
  if (s.knownBounds(&lo, &hi)) {
    const double r = s.resolution();
    j["bounds_min"] = {lo.x() * r, lo.y() * r, lo.z() * r};
    j["bounds_max"] = {(hi.x() + 1) * r, (hi.y() + 1) * r, (hi.z() + 1) * r};
  } else {
    j["bounds_min"] = {0.0, 0.0, 0.0};
    j["bounds_max"] = {0.0, 0.0, 0.0};
  }
  j["occupied_voxels"] = s.occupiedCount();
  j["free_voxels"] = s.freeCount();
  j["exposed_voxels"] = s.exposedVoxels().size();
  j["blocks"] = s.blockCount();
  j["memory_bytes"] = s.memoryBytes();
  j["load_ms"] = map.load_ms;
  j["convert_ms"] = map.convert_ms;
  j["threads"] = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  return j;
}

void printInfo(const nlohmann::json& j) {
  auto vec = [](const nlohmann::json& a) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "[%.3f, %.3f, %.3f]", a[0].get<double>(), a[1].get<double>(),
                  a[2].get<double>());
    return std::string(buf);
  };
  const auto& mn = j["bounds_min"];
  const auto& mx = j["bounds_max"];
  std::printf("map              %s (%s)\n", j["path"].get<std::string>().c_str(),
              j["tree_type"].get<std::string>().c_str());
  std::printf("resolution       %g m\n", j["resolution"].get<double>());
  std::printf("bounds           %s .. %s m\n", vec(mn).c_str(), vec(mx).c_str());
  std::printf("extent           %.2f x %.2f x %.2f m\n", mx[0].get<double>() - mn[0].get<double>(),
              mx[1].get<double>() - mn[1].get<double>(), mx[2].get<double>() - mn[2].get<double>());
  std::printf("occupied voxels  %llu\n", j["occupied_voxels"].get<unsigned long long>());
  std::printf("free voxels      %llu\n", j["free_voxels"].get<unsigned long long>());
  std::printf("exposed voxels   %llu\n", j["exposed_voxels"].get<unsigned long long>());
  std::printf("blocks           %llu\n", j["blocks"].get<unsigned long long>());
  std::printf("memory           %llu bytes (%.1f MiB)\n", j["memory_bytes"].get<unsigned long long>(),
              j["memory_bytes"].get<double>() / (1024.0 * 1024.0));
  std::printf("load             %.1f ms\n", j["load_ms"].get<double>());
  std::printf("convert          %.1f ms (%d threads)\n", j["convert_ms"].get<double>(),
              j["threads"].get<int>());
}

void writeJson(const nlohmann::json& j, const std::string& path) {
  writeFileAtomic(path, j.dump(2) + "\n");
}

}  // namespace surfront::cli
