// Determinism of every command's outputs: the same outputs for 1 and 2 threads and across repeated
// runs, on the real maps. Files are compared byte for byte, except the fields that are wall times
// (stage and total milliseconds, load and convert times, compute seconds) or the thread count itself,
// which the outputs carry on purpose; those are removed before the comparison and everything else
// must match.
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <surfront/core/atomic_file.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::run;

std::string cli() { return test::cliPath(); }

// Removes every key that holds a wall time, at any depth.
void dropTimings(nlohmann::json& j) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end();) {
      const std::string& k = it.key();
      const bool timing = k == "ms" || k == "wall_s" || k == "compute_s" || k == "detect_s" || k == "plan_s" ||
                          k == "map_s" || k == "timings_ms" || k == "threads" || k.ends_with("_ms") || k == "load" || k == "convert";
      if (timing) {
        it = j.erase(it);
      } else {
        dropTimings(*it);
        ++it;
      }
    }
  } else if (j.is_array()) {
    for (auto& e : j) dropTimings(e);
  }
}

std::string jsonWithoutTimings(const std::string& path) {
  nlohmann::json j = nlohmann::json::parse(readFile(path));
  dropTimings(j);
  return j.dump();
}

// Drops the CSV columns whose header ends in _ms.
std::string csvWithoutTimings(const std::string& path) {
  const std::string text = readFile(path);
  std::vector<std::vector<std::string>> rows;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    const std::string line = text.substr(pos, nl - pos);
    std::vector<std::string> cells;
    std::size_t c = 0;
    while (true) {
      const std::size_t comma = line.find(',', c);
      cells.push_back(line.substr(c, comma == std::string::npos ? std::string::npos : comma - c));
      if (comma == std::string::npos) break;
      c = comma + 1;
    }
    rows.push_back(cells);
    if (nl == std::string::npos) break;
    pos = nl + 1;
  }
  std::string out;
  for (const auto& r : rows) {
    for (std::size_t i = 0; i < r.size(); ++i) {
      if (i < rows[0].size() && rows[0][i].ends_with("_ms")) continue;
      out += r[i] + ",";
    }
    out += "\n";
  }
  return out;
}

// Runs `args` with --threads 1, --threads 2 and --threads 2 again, each writing into its own folder
// (the command's arguments use {out} for it), and returns the three folders.
std::vector<std::string> threeRuns(const test::TempDir& d, const std::string& name, const std::string& args) {
  std::vector<std::string> dirs;
  int k = 0;
  for (const char* threads : {"1", "2", "2"}) {
    const std::string dir = d.file(name + std::to_string(k++));
    std::filesystem::create_directories(dir);
    std::string a = args;
    for (std::size_t p; (p = a.find("{out}")) != std::string::npos;) a.replace(p, 5, dir);
    const auto r = run(cli() + " " + a + " --threads " + threads);
    EXPECT_EQ(r.status, 0) << a << ": " << r.err;
    dirs.push_back(dir);
  }
  return dirs;
}

void expectSameBytes(const std::vector<std::string>& dirs, const std::string& file) {
  const std::string first = readFile(dirs[0] + "/" + file);
  EXPECT_FALSE(first.empty()) << file;
  for (std::size_t i = 1; i < dirs.size(); ++i) EXPECT_TRUE(readFile(dirs[i] + "/" + file) == first) << file << " run " << i;
}

void expectSameJson(const std::vector<std::string>& dirs, const std::string& file) {
  const std::string first = jsonWithoutTimings(dirs[0] + "/" + file);
  for (std::size_t i = 1; i < dirs.size(); ++i) EXPECT_EQ(jsonWithoutTimings(dirs[i] + "/" + file), first) << file << " run " << i;
}

TEST(Determinism, FrontiersOnRealMaps) {
  for (const char* name : {"geb079.bt", "fr_078_tidyup.bt"}) {
    SURFRONT_DATA_OR_SKIP(map, std::string("maps/") + name);
    test::TempDir d;
    const auto dirs = threeRuns(d, "f", "frontiers " + map + " --method both --out {out}/r.json --ply {out}/f.ply");
    expectSameJson(dirs, "r.json");
    expectSameBytes(dirs, "f.ply");
    expectSameBytes(dirs, "f_ff.ply");
  }
}

TEST(Determinism, NbvOnRealMaps) {
  SURFRONT_DATA_OR_SKIP(map, "maps/geb079.bt");
  test::TempDir d;
  for (const char* method : {"sf", "ff"}) {
    const auto dirs = threeRuns(d, std::string("n") + method,
                                std::string("nbv ") + map + " --pose 12.36,-0.36,0.5,0 --method " + method +
                                    " --seed 5 --out {out}/v.json --png {out}/v.png");
    expectSameJson(dirs, "v.json");
    expectSameBytes(dirs, "v.png");
  }
}

TEST(Determinism, InfoAndRaycastOnRealMaps) {
  SURFRONT_DATA_OR_SKIP(map, "maps/fr_078_tidyup.bt");
  test::TempDir d;
  std::string rays;
  for (int i = 0; i < 2000; ++i) {
    const double a = 0.0031 * i;
    rays += std::to_string(1.0 + 0.001 * i) + " " + std::to_string(0.5 + 0.002 * i) + " 1.0 " + std::to_string(std::cos(a * 7)) +
            " " + std::to_string(std::sin(a * 7)) + " " + std::to_string(0.1 * std::sin(a)) + " " +
            (i % 3 == 0 ? "-1" : "4.0") + "\n";
  }
  test::writeBytes(d.file("rays.txt"), rays);
  for (const char* backend : {"exact", "embree"}) {
    const std::string extra = std::string(backend) == "embree" ? " --ignore-unknown" : "";
    const auto dirs = threeRuns(d, std::string("r") + backend,
                                "raycast " + map + " --rays " + d.file("rays.txt") + " --backend " + backend + extra +
                                    " --out {out}/hits.txt");
    expectSameBytes(dirs, "hits.txt");
  }
  std::vector<std::string> infos;
  for (const char* threads : {"1", "2"}) {
    const auto r = run(cli() + " info --json " + map + " --threads " + threads);
    ASSERT_EQ(r.status, 0) << r.err;
    nlohmann::json j = nlohmann::json::parse(r.out);
    dropTimings(j);
    infos.push_back(j.dump());
  }
  EXPECT_EQ(infos[0], infos[1]);
}

TEST(Determinism, ExploreMission) {
  test::TempDir d;
  const auto dirs = threeRuns(d, "e", "explore --world tiny --method ff --seed 4 --no-progress --out {out} --cache-dir " +
                                          d.file("cache"));
  for (const char* f : {"trajectory.csv", "final_map.bt", "map.png", "map_top.png", "coverage_distance.png",
                        "coverage_time.png"}) {
    expectSameBytes(dirs, f);
  }
  expectSameJson(dirs, "summary.json");
  const std::string steps = csvWithoutTimings(dirs[0] + "/steps.csv");
  for (std::size_t i = 1; i < dirs.size(); ++i) EXPECT_EQ(csvWithoutTimings(dirs[i] + "/steps.csv"), steps);
}

}  // namespace
}  // namespace surfront
