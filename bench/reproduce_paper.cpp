// Reproduces the paper's simulated experiments (§V) and compares the planners on more worlds: per world
// and configuration N seeds of full missions -> Table I (how missions end, coverage, time and distance
// to 95% coverage, total distance, distance after 95%, the longest stretch without gain, the ratio to
// the clairvoyant oracle's distance to 95%, decision time), and the data of Fig. 6 / Fig. 7 (detection
// time and frontier count per decision step, both detectors on the same maps of one mission per
// built-in world). scripts/reproduce runs this and the plots.
//
//   reproduce_paper [--out DIR] [--worlds office,workshop,turtlebot3_house,aws_small_warehouse]
//                   [--configs sf-greedy,sf-tour,ff-greedy,ff-tour,oracle] [--seeds 5] [--jobs 2]
//                   [--max-steps N] [--clear-max-range] [--data DIR] [--no-fig67]
//
// Worlds: the built-in office, workshop and tiny, the shared Gazebo worlds by name (turtlebot3_house,
// aws_small_warehouse, read from DIR/worlds of --data, default the tests' data folder), or a .world /
// .sdf path. Configurations: sf-greedy is the paper's method (the visible frontier length as the
// information gain, the best utility, Alg. 1 over [r_min, r_max]); sf-tour the probe gain and the tour;
// ff-greedy and ff-tour the free-space baseline with the same machinery; oracle the clairvoyant
// reference (one mission per world: it draws no random numbers). All use the same lifecycle and
// termination.
//
// Output: DIR/<world>_<config>_<seed>/ (summary.json, steps.csv, trajectory.csv, final_map.bt),
// DIR/fig67_<world>/steps.csv (the Fig. 6/7 mission, run alone so its timings are not disturbed),
// DIR/table_i.md and DIR/table_i.json.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/io/mission_writers.h>
#include <surfront/io/world_loader.h>
#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>

namespace {

using namespace surfront;

// One way of running missions.
struct Config {
  std::string name;
  ExploreMethod method;
  NbvGain gain;
  NbvMode mode;
  bool paper_sampling;  // Alg. 1 over all of [r_min, r_max]
};

const std::vector<Config>& knownConfigs() {
  static const std::vector<Config> configs = {
      {"sf-greedy", ExploreMethod::kSurface, NbvGain::kPaper, NbvMode::kGreedy, true},
      {"sf-tour", ExploreMethod::kSurface, NbvGain::kProbes, NbvMode::kTour, false},
      {"ff-greedy", ExploreMethod::kFreeSpace, NbvGain::kProbes, NbvMode::kGreedy, true},
      {"ff-tour", ExploreMethod::kFreeSpace, NbvGain::kProbes, NbvMode::kTour, false},
      {"oracle", ExploreMethod::kOracle, NbvGain::kProbes, NbvMode::kTour, false},
  };
  return configs;
}

struct Job {
  std::string world;
  Config config;
  std::uint64_t seed;
};

std::vector<std::string> splitCommas(const std::string& s) {
  std::vector<std::string> out;
  std::size_t pos = 0;
  while (pos <= s.size()) {
    const std::size_t c = s.find(',', pos);
    out.push_back(s.substr(pos, c == std::string::npos ? std::string::npos : c - pos));
    if (c == std::string::npos) break;
    pos = c + 1;
  }
  return out;
}

void writeOutputs(const MissionResult& r, const MissionParams& p, const Mapper& map, const std::string& dir) {
  std::filesystem::create_directories(dir);
  writeFileAtomic(dir + "/summary.json", missionSummaryJson(r, p).dump(2) + "\n");
  writeFileAtomic(dir + "/steps.csv", missionStepsCsv(r, p));
  writeFileAtomic(dir + "/trajectory.csv", missionTrajectoryCsv(r));
  map.writeBt(dir + "/final_map.bt");
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? std::numeric_limits<double>::quiet_NaN() : s / static_cast<double>(v.size());
}

double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  const double m = mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

std::string fmt(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  return b;
}

// A mean and its standard deviation over the missions, or "-" when there is none.
std::string meanSd(const std::vector<double>& v, int decimals) {
  if (v.empty()) return "-";
  return fmt(mean(v), decimals) + " ± " + fmt(stddev(v), decimals);
}

// The world a name stands for: built-in, one of the shared Gazebo worlds, or a file.
World resolveWorld(const std::string& name, const std::string& data) {
  for (const std::string& b : builtinWorldNames()) {
    if (b == name) return builtinWorld(name);
  }
  std::string path = name;
  if (name == "turtlebot3_house") path = data + "/worlds/turtlebot3_house/worlds/turtlebot3_house.world";
  if (name == "aws_small_warehouse") path = data + "/worlds/aws_small_warehouse/worlds/small_warehouse.world";
  if (!std::filesystem::exists(path)) {
    throw IoError(path, "--worlds: '" + name + "' is neither a built-in world nor a world file (see --data)");
  }
  // As `surfront explore` loads it: a ground robot drives on the floor and its sensor must see it, so
  // the ground plane is kept (as a slab).
  WorldLoadOptions options;
  options.skip_ground_plane = false;
  World w = loadWorld(path, options);
  if (!w.has_floor) throw IoError(path, "--worlds: the world has no floor for the robot to drive on");
  w.name = name;
  return w;
}

int run(int argc, char** argv) {
  std::string out = "out/reproduce";
  std::vector<std::string> worlds = {"office", "workshop", "turtlebot3_house", "aws_small_warehouse"};
  std::vector<std::string> config_names = {"sf-greedy", "sf-tour", "ff-greedy", "ff-tour", "oracle"};
  std::string data = SURFRONT_DATA_DIR;
  if (const char* env = std::getenv("SURFRONT_DATA_DIR")) data = env;
  int seeds = 5, jobs = 2, max_steps = -1;
  bool clear_max_range = false, fig67 = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw ParameterError(a + " needs a value");
      return argv[++i];
    };
    if (a == "--out") out = next();
    else if (a == "--worlds") worlds = splitCommas(next());
    else if (a == "--configs") config_names = splitCommas(next());
    else if (a == "--seeds") seeds = std::stoi(next());
    else if (a == "--jobs") jobs = std::stoi(next());
    else if (a == "--max-steps") max_steps = std::stoi(next());
    else if (a == "--data") data = next();
    else if (a == "--clear-max-range") clear_max_range = true;
    else if (a == "--no-fig67") fig67 = false;
    else if (a == "-h" || a == "--help") {
      std::printf(
          "reproduce_paper [--out DIR] [--worlds office,workshop,turtlebot3_house,aws_small_warehouse]\n"
          "                [--configs sf-greedy,sf-tour,ff-greedy,ff-tour,oracle] [--seeds 5] [--jobs 2]\n"
          "                [--max-steps N] [--clear-max-range] [--data DIR] [--no-fig67]\n");
      return 0;
    } else {
      throw ParameterError("unknown argument '" + a + "' (see --help)");
    }
  }
  if (seeds < 1 || jobs < 1) throw ParameterError("--seeds and --jobs must be >= 1");
  std::vector<Config> configs;
  for (const std::string& n : config_names) {
    const auto it = std::find_if(knownConfigs().begin(), knownConfigs().end(), [&](const Config& c) { return c.name == n; });
    if (it == knownConfigs().end()) {
      throw ParameterError("--configs: unknown configuration '" + n + "' (sf-greedy, sf-tour, ff-greedy, ff-tour, oracle)");
    }
    configs.push_back(*it);
  }
  std::filesystem::create_directories(out);
  const auto t_all = std::chrono::steady_clock::now();

  // Per world: the mesh, its tracer and ground truth, built once and shared by its missions.
  struct Prepared {
    World world;
    std::unique_ptr<WorldTracer> tracer;
    std::unique_ptr<GroundTruth> truth;
  };
  MissionParams base;
  if (max_steps >= 0) base.max_steps = max_steps;
  base.clear_max_range = clear_max_range;
  std::map<std::string, Prepared> prepared;
  for (const auto& w : worlds) {
    Prepared p;
    p.world = resolveWorld(w, data);
    p.tracer = std::make_unique<WorldTracer>(p.world.mesh);
    p.truth = std::make_unique<GroundTruth>(p.world, *p.tracer, base.groundTruth());
    std::printf("world %-20s %7zu triangles, %7zu observable voxels from %zu positions (%.1f s)\n", w.c_str(),
                p.world.mesh.size(), p.truth->observable().size(), p.truth->sensorPoses(), p.truth->computeMs() / 1000);
    prepared.emplace(w, std::move(p));
  }
  auto paramsOf = [&](const Config& c, std::uint64_t seed) {
    MissionParams p = base;
    p.method = c.method;
    p.nbv.gain = c.gain;
    p.nbv.mode = c.mode;
    p.nbv.sampler.feasible_distance = !c.paper_sampling;
    p.seed = seed;
    return p;
  };

  // Fig. 6 / 7: one paper-method mission per built-in world, both detectors on every step's map, alone.
  if (fig67) {
    for (const auto& w : worlds) {
      if (w != "office" && w != "workshop") continue;
      MissionParams p = paramsOf(knownConfigs().front(), 1);
      p.compare_detectors = true;
      const Prepared& pr = prepared.at(w);
      Mapper map;
      const auto t0 = std::chrono::steady_clock::now();
      const MissionResult r = runMission(pr.world, *pr.tracer, *pr.truth, p, {}, &map);
      writeOutputs(r, p, map, out + "/fig67_" + w);
      std::printf("fig67 %-9s %3zu steps, coverage %.3f (%.1f s)\n", w.c_str(), r.steps.size(), r.coverage,
                  secondsSince(t0));
      std::fflush(stdout);
    }
  }

  // Table I: every mission, `jobs` at a time (each on one thread: the missions are the parallelism). The
  // oracle draws no random numbers: one mission per world.
  std::vector<Job> all;
  for (const auto& w : worlds)
    for (const Config& c : configs)
      for (int s = 1; s <= (c.method == ExploreMethod::kOracle ? 1 : seeds); ++s)
        all.push_back({w, c, static_cast<std::uint64_t>(s)});
  std::vector<nlohmann::json> summaries(all.size());
  std::vector<double> decision_ms(all.size(), 0.0);
  std::mutex print_mutex;
  std::atomic<int> done{0};
  tbb::task_arena arena(jobs);
  arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, all.size(), [&](std::size_t i) {
      const Job& job = all[i];
      MissionParams p = paramsOf(job.config, job.seed);
      p.threaded = false;
      const Prepared& pr = prepared.at(job.world);
      Mapper map;
      const auto t0 = std::chrono::steady_clock::now();
      const MissionResult r = runMission(pr.world, *pr.tracer, *pr.truth, p, {}, &map);
      const std::string dir = out + "/" + job.world + "_" + job.config.name + "_" + std::to_string(job.seed);
      writeOutputs(r, p, map, dir);
      summaries[i] = missionSummaryJson(r, p);
      summaries[i]["wall_s"] = secondsSince(t0);
      double ms = 0.0;
      std::size_t n = 0;
      for (const StepRecord& s : r.steps) {
        if (s.views == 0) continue;
        ms += s.detect.total_ms + s.plan.total_ms;
        ++n;
      }
      decision_ms[i] = n > 0 ? ms / static_cast<double>(n) : 0.0;
      std::lock_guard<std::mutex> lock(print_mutex);
      std::printf("[%3d/%zu] %-20s %-9s seed %llu: coverage %.3f, %.1f m, %.0f s, %zu steps, %s, %zu collisions "
                  "(%.1f s wall)\n",
                  ++done, all.size(), job.world.c_str(), job.config.name.c_str(),
                  static_cast<unsigned long long>(job.seed), r.coverage, r.distance_m, r.time_s, r.steps.size(),
                  r.termination.c_str(), r.collisions, summaries[i]["wall_s"].get<double>());
      std::fflush(stdout);
    });
  });

  // Table I: per world and configuration, means and standard deviations over the seeds.
  auto number = [](const nlohmann::json& v) {
    return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
  };
  nlohmann::json table = nlohmann::json::array();
  std::string md =
      "| world | config | missions | terminations | coverage | reached 95% | time to 95% (s) | distance to 95% (m) | "
      "total distance (m) | after 95% (m) | longest no-gain (m) | oracle ratio | gain rank corr. | decision (ms) | "
      "collisions |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& w : worlds) {
    // The oracle's distance to 95% in this world, the scale of the ratios.
    double oracle_d95 = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t i = 0; i < all.size(); ++i) {
      if (all[i].world == w && all[i].config.method == ExploreMethod::kOracle) oracle_d95 = number(summaries[i]["distance_to_95_m"]);
    }
    for (const Config& c : configs) {
      std::vector<double> cov, t95, d95, dist, after, nogain, ratio, corr, dms;
      std::map<std::string, int> term;
      std::size_t collisions = 0, missions = 0;
      for (std::size_t i = 0; i < all.size(); ++i) {
        if (all[i].world != w || all[i].config.name != c.name) continue;
        const auto& s = summaries[i];
        ++missions;
        cov.push_back(s["coverage"].get<double>());
        dist.push_back(s["distance_m"].get<double>());
        nogain.push_back(s["longest_no_gain_m"].get<double>());
        dms.push_back(decision_ms[i]);
        if (s["distance_to_95_m"].is_number()) {
          t95.push_back(number(s["time_to_95_s"]));
          d95.push_back(number(s["distance_to_95_m"]));
          after.push_back(number(s["distance_after_95_m"]));
          if (std::isfinite(oracle_d95) && oracle_d95 > 0) ratio.push_back(d95.back() / oracle_d95);
        }
        if (s["gain_rank_correlation"].is_number()) corr.push_back(number(s["gain_rank_correlation"]));
        ++term[s["termination"].get<std::string>()];
        collisions += s["collisions"].get<std::size_t>();
      }
      std::string terms;
      for (const auto& [k, n] : term) terms += (terms.empty() ? "" : ", ") + k + " " + std::to_string(n);
      md += "| " + w + " | " + c.name + " | " + std::to_string(missions) + " | " + terms + " | " +
            fmt(100 * mean(cov), 1) + "% ± " + fmt(100 * stddev(cov), 1) + " | " + std::to_string(t95.size()) +
            " of " + std::to_string(missions) + " | " + meanSd(t95, 0) + " | " + meanSd(d95, 1) + " | " +
            meanSd(dist, 1) + " | " + meanSd(after, 1) + " | " + meanSd(nogain, 1) + " | " +
            (ratio.empty() ? "-" : fmt(mean(ratio), 2)) + " | " + (corr.empty() ? "-" : fmt(mean(corr), 2)) + " | " +
            fmt(mean(dms), 1) + " | " + std::to_string(collisions) + " |\n";
      auto value = [](const std::vector<double>& v) { return v.empty() ? nlohmann::json() : nlohmann::json(mean(v)); };
      table.push_back({{"world", w}, {"config", c.name}, {"missions", missions}, {"terminations", term},
                       {"coverage", value(cov)}, {"coverage_sd", stddev(cov)}, {"reached_95", t95.size()},
                       {"time_to_95_s", value(t95)}, {"distance_to_95_m", value(d95)}, {"distance_m", value(dist)},
                       {"distance_m_sd", stddev(dist)}, {"distance_after_95_m", value(after)},
                       {"longest_no_gain_m", value(nogain)}, {"oracle_ratio", value(ratio)},
                       {"gain_rank_correlation", value(corr)}, {"decision_ms", value(dms)},
                       {"collisions", collisions}});
    }
  }
  const double wall = secondsSince(t_all);
  char tail[320];
  std::snprintf(tail, sizeof tail,
                "\n%zu missions (%d seeds; the oracle once per world), %d at a time, %s, %.0f s wall in all "
                "(reproduce_paper, this machine). Distances and times to 95%% are over the missions that reached "
                "it; the oracle ratio divides them by the oracle's.\n",
                all.size(), seeds, jobs,
                clear_max_range ? "no-return rays clear free space" : "OctoMap's default: no-return rays clear nothing",
                wall);
  md += tail;
  writeFileAtomic(out + "/table_i.md", md);
  writeFileAtomic(out + "/table_i.json", nlohmann::json{{"rows", table}, {"wall_s", wall}}.dump(2) + "\n");
  std::printf("\n%s", md.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const surfront::ParameterError& e) {
    std::fprintf(stderr, "reproduce_paper: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "reproduce_paper: %s\n", e.what());
    return 1;
  }
}
