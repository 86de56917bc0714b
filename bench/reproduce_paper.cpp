// Reproduces the paper's simulated experiments (§V): both worlds x both methods x N seeds of full
// missions -> Table I (average time and distance to complete, and the coverage reached), and the data
// of Fig. 6 / Fig. 7 (detection time and frontier count per decision step, both detectors run on the
// same maps of one mission per world). scripts/reproduce runs this and the plots.
//
//   reproduce_paper [--out DIR] [--worlds office,workshop] [--seeds 5] [--jobs 2] [--max-steps N]
//                   [--clear-max-range]   (no-return rays clear free space, for both methods)
//
// Output: DIR/<world>_<method>_<seed>/ (summary.json, steps.csv, trajectory.csv, final_map.bt),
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
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/io/mission_writers.h>
#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>

namespace {

using namespace surfront;

struct Job {
  std::string world;
  ExploreMethod method;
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
  return v.empty() ? 0.0 : s / static_cast<double>(v.size());
}

std::string fmt(double v, int decimals) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  return b;
}

double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  const double m = mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

int run(int argc, char** argv) {
  std::string out = "out/reproduce";
  std::vector<std::string> worlds = {"office", "workshop"};
  int seeds = 5, jobs = 2, max_steps = -1;
  bool clear_max_range = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw ParameterError(a + " needs a value");
      return argv[++i];
    };
    if (a == "--out") out = next();
    else if (a == "--worlds") worlds = splitCommas(next());
    else if (a == "--seeds") seeds = std::stoi(next());
    else if (a == "--jobs") jobs = std::stoi(next());
    else if (a == "--max-steps") max_steps = std::stoi(next());
    else if (a == "--clear-max-range") clear_max_range = true;
    else if (a == "-h" || a == "--help") {
      std::printf("reproduce_paper [--out DIR] [--worlds office,workshop] [--seeds 5] [--jobs 2] [--max-steps N] [--clear-max-range]\n");
      return 0;
    } else {
      throw ParameterError("unknown argument '" + a + "' (see --help)");
    }
  }
  if (seeds < 1 || jobs < 1) throw ParameterError("--seeds and --jobs must be >= 1");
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
    p.world = builtinWorld(w);
    p.tracer = std::make_unique<WorldTracer>(p.world.mesh);
    p.truth = std::make_unique<GroundTruth>(p.world, *p.tracer, base.groundTruth());
    std::printf("world %-9s %7zu triangles, %7zu observable voxels from %zu positions (%.1f s)\n", w.c_str(),
                p.world.mesh.size(), p.truth->observable().size(), p.truth->sensorPoses(), p.truth->computeMs() / 1000);
    prepared.emplace(w, std::move(p));
  }

  // Fig. 6 / 7: one surface frontier mission per world, both detectors on every step's map, alone.
  for (const auto& w : worlds) {
    MissionParams p = base;
    p.method = ExploreMethod::kSurface;
    p.seed = 1;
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

  // Table I: every mission, `jobs` at a time (each on one thread: the missions are the parallelism).
  std::vector<Job> all;
  for (const auto& w : worlds)
    for (ExploreMethod m : {ExploreMethod::kSurface, ExploreMethod::kFreeSpace})
      for (int s = 1; s <= seeds; ++s) all.push_back({w, m, static_cast<std::uint64_t>(s)});
  std::vector<nlohmann::json> summaries(all.size());
  std::mutex print_mutex;
  std::atomic<int> done{0};
  tbb::task_arena arena(jobs);
  arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, all.size(), [&](std::size_t i) {
      const Job& job = all[i];
      MissionParams p = base;
      p.method = job.method;
      p.seed = job.seed;
      p.threaded = false;
      const Prepared& pr = prepared.at(job.world);
      Mapper map;
      const auto t0 = std::chrono::steady_clock::now();
      const MissionResult r = runMission(pr.world, *pr.tracer, *pr.truth, p, {}, &map);
      const std::string dir =
          out + "/" + job.world + "_" + methodName(job.method) + "_" + std::to_string(job.seed);
      writeOutputs(r, p, map, dir);
      summaries[i] = missionSummaryJson(r, p);
      summaries[i]["wall_s"] = secondsSince(t0);
      std::lock_guard<std::mutex> lock(print_mutex);
      std::printf("[%2d/%zu] %-9s %s seed %llu: coverage %.3f, %.1f m, %.0f s, %zu steps, %s, %zu collisions "
                  "(%.1f s wall)\n",
                  ++done, all.size(), job.world.c_str(), methodName(job.method),
                  static_cast<unsigned long long>(job.seed), r.coverage, r.distance_m, r.time_s, r.steps.size(),
                  r.termination.c_str(), r.collisions, summaries[i]["wall_s"].get<double>());
      std::fflush(stdout);
    });
  });

  // Table I: averages per world and method.
  nlohmann::json table = nlohmann::json::array();
  std::string md =
      "| world | method | missions | time to complete (s) | distance (m) | coverage | reached 95% | time to 95% (s) | "
      "distance to 95% (m) | landmark coverage (worst side) | steps | compute (s) | terminations | collisions |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& w : worlds) {
    for (ExploreMethod m : {ExploreMethod::kSurface, ExploreMethod::kFreeSpace}) {
      std::vector<double> t, d, c, st, cs, t95, d95, lm, lm_min;
      std::string lm_name;
      std::map<std::string, int> term;
      std::size_t collisions = 0;
      for (std::size_t i = 0; i < all.size(); ++i) {
        if (all[i].world != w || all[i].method != m) continue;
        const auto& s = summaries[i];
        t.push_back(s["time_s"].get<double>());
        d.push_back(s["distance_m"].get<double>());
        c.push_back(s["coverage"].get<double>());
        st.push_back(s["steps"].get<double>());
        cs.push_back(s["compute_s"].get<double>());
        for (const auto& l : s["landmarks"]) {
          lm_name = l["name"].get<std::string>();
          lm.push_back(l["coverage"].get<double>());
          double worst = 1.0;
          for (const auto& [side, v] : l["sides"].items()) {
            if (v.get<double>() >= 0) worst = std::min(worst, v.get<double>());
          }
          lm_min.push_back(worst);
        }
        if (!s["time_to_95_s"].is_null()) {
          t95.push_back(s["time_to_95_s"].get<double>());
          d95.push_back(s["distance_to_95_m"].get<double>());
        }
        ++term[s["termination"].get<std::string>()];
        collisions += s["collisions"].get<std::size_t>();
      }
      std::string terms;
      for (const auto& [k, n] : term) terms += (terms.empty() ? "" : ", ") + k + " " + std::to_string(n);
      char row[1024];
      std::snprintf(row, sizeof row,
                    "| %s | %s | %zu | %.0f ± %.0f | %.1f ± %.1f | %.1f%% ± %.1f | %zu of %zu | %s | %s | %s | %.1f | %.1f | %s | %zu |\n",
                    w.c_str(), methodName(m), t.size(), mean(t), stddev(t), mean(d), stddev(d), 100 * mean(c),
                    100 * stddev(c), t95.size(), t.size(), t95.empty() ? "-" : fmt(mean(t95), 0).c_str(),
                    d95.empty() ? "-" : fmt(mean(d95), 1).c_str(),
                    lm.empty() ? "-" : (lm_name + " " + fmt(100 * mean(lm), 0) + "% (" + fmt(100 * mean(lm_min), 0) + "%)").c_str(),
                    mean(st), mean(cs), terms.c_str(), collisions);
      md += row;
      table.push_back({{"world", w}, {"method", methodName(m)}, {"missions", t.size()}, {"time_s", mean(t)},
                       {"time_s_sd", stddev(t)}, {"distance_m", mean(d)}, {"distance_m_sd", stddev(d)},
                       {"coverage", mean(c)}, {"coverage_sd", stddev(c)}, {"steps", mean(st)},
                       {"compute_s", mean(cs)}, {"terminations", term}, {"collisions", collisions},
                       {"reached_95", t95.size()}, {"time_to_95_s", t95.empty() ? nlohmann::json() : nlohmann::json(mean(t95))},
                       {"distance_to_95_m", d95.empty() ? nlohmann::json() : nlohmann::json(mean(d95))}});
    }
  }
  const double wall = secondsSince(t_all);
  char tail[256];
  std::snprintf(tail, sizeof tail,
                "\n%zu missions (%d seeds), %d at a time, %s, %.0f s wall in all (reproduce_paper, this machine).\n",
                all.size(), seeds, jobs, clear_max_range ? "no-return rays clear free space" : "OctoMap's default: no-return rays clear nothing", wall);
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
