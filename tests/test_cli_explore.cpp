// `surfront explore` (and the demo's mission) run as a child process on the tiny world.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <surfront/core/atomic_file.h>
#include <surfront/core/timing.h>
#include "test_utils.h"

namespace surfront {
namespace {

using test::lineCount;
using test::run;

std::string cli() { return test::cliPath(); }

bool isPng(const std::string& path) {
  const std::string b = readFile(path);
  return b.size() > 8 && b.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
}

TEST(CliExplore, TinyMissionWritesEveryOutput) {
  test::TempDir d;
  const std::string out = d.file("run");
  const auto r = run(cli() + " explore --world tiny --method sf --seed 2 --out " + out + " --cache-dir " +
                     d.file("cache") + " --no-progress");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("coverage"), std::string::npos);
  const auto s = nlohmann::json::parse(readFile(out + "/summary.json"));
  for (const char* k : {"coverage", "distance_m", "time_s", "compute_s", "steps", "termination"}) {
    EXPECT_TRUE(s.contains(k)) << k;
  }
  EXPECT_GT(s["coverage"].get<double>(), 0.9);
  EXPECT_LE(s["coverage"].get<double>(), 1.0);
  EXPECT_EQ(s["collisions"].get<int>(), 0);
  EXPECT_EQ(s["world"], "tiny");
  EXPECT_EQ(s["method"], "sf");
  for (const char* png : {"map.png", "map_top.png", "coverage_distance.png", "coverage_time.png"}) {
    EXPECT_TRUE(isPng(out + "/" + png)) << png;
  }
  // The CSVs: a header and one row per step / per scan.
  const std::string steps = readFile(out + "/steps.csv");
  EXPECT_EQ(lineCount(steps), s["steps"].get<int>() + 1);
  EXPECT_EQ(lineCount(readFile(out + "/trajectory.csv")), s["scans"].get<int>() + 1);
  // The final map is a .bt that `info` reads.
  const auto info = run(cli() + " info --json " + out + "/final_map.bt");
  ASSERT_EQ(info.status, 0) << info.err;
  EXPECT_GT(nlohmann::json::parse(info.out)["occupied_voxels"].get<double>(), 1000);
  // The ground truth was cached, and a second run uses the cache and gives the same summary.
  EXPECT_FALSE(std::filesystem::is_empty(d.file("cache")));
  const auto again = run(cli() + " explore --world tiny --method sf --seed 2 --json --threads 1 --out " +
                         d.file("run2") + " --cache-dir " + d.file("cache"));
  ASSERT_EQ(again.status, 0) << again.err;
  auto j = nlohmann::json::parse(again.out);
  for (const char* k : {"coverage", "distance_m", "time_s", "steps", "termination", "scans"}) {
    EXPECT_EQ(j[k], s[k]) << k;
  }
  EXPECT_EQ(readFile(out + "/trajectory.csv"), readFile(d.file("run2") + "/trajectory.csv"));
}

TEST(CliExplore, ErrorsAreOneLine) {
  test::TempDir d;
  test::writeBytes(d.file("bad.world"), "<sdf><world><model name='m'><link name='l'><collision name='c'>"
                                         "<geometry><mesh><uri>missing.dae</uri></mesh></geometry>"
                                         "</collision></link></model></world></sdf>");
  struct Case {
    std::string args;
    int status;
  };
  for (const Case& c : {Case{" explore --world nosuchworld --out " + d.file("o"), 1},
                        Case{" explore --world " + d.file("bad.world") + " --out " + d.file("o"), 1},
                        Case{" explore --world tiny --method xx", 2},
                        Case{" explore --world tiny --set mission.scan_interval_s=0", 2},
                        Case{" explore --world tiny --set bogus=1", 2},
                        Case{" explore --world tiny --start 1,x", 2},
                        Case{" explore --world tiny --start -40,-40 --out " + d.file("o"), 2},
                        Case{" explore --world tiny --cache-dir '' --out /proc/no/such/dir", 1}}) {
    const auto r = run(cli() + c.args);
    EXPECT_EQ(r.status, c.status) << c.args << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << c.args << ": " << r.err;
  }
}

// Every output is written to a temporary file and renamed into place: a run killed at any moment
// leaves each output either as it was before or complete, never half-written.
TEST(CliExplore, KilledRunsLeaveOutputsWholeOrUntouched) {
  test::TempDir d;
  const std::string out = d.file("run");
  const std::string cache = d.file("cache");
  const std::vector<std::string> files = {"summary.json", "steps.csv", "trajectory.csv", "final_map.bt",
                                          "map.png", "map_top.png", "coverage_distance.png", "coverage_time.png"};
  // A mission of two decisions still writes all eight outputs. The first complete run fills the cache
  // (so later runs reach their writes quickly); the second times a run, T, which places the kills:
  // six spread over the run, ten over its last fifth and just past its end, where the outputs are
  // written.
  const std::string mission = cli() + " explore --world tiny --no-progress --set mission.max_steps=2 --out " +
                              out + " --cache-dir " + cache;
  ASSERT_EQ(run(mission).status, 0);
  const auto start = std::chrono::steady_clock::now();
  ASSERT_EQ(run(mission + " --seed 1").status, 0);
  const double t_run = secondsSince(start);
  std::vector<double> kill_at;
  for (int k = 1; k <= 6; ++k) kill_at.push_back(t_run * 0.8 * k / 7.0);
  for (int k = 0; k < 10; ++k) kill_at.push_back(t_run * (0.8 + 0.03 * k));
  int killed = 0, killed_writing = 0;
  for (std::size_t i = 0; i < kill_at.size(); ++i) {
    for (const auto& f : files) test::writeBytes(out + "/" + f, "OLD");
    const auto r = run("timeout -s KILL " + std::to_string(kill_at[i]) + " " + mission + " --seed " +
                       std::to_string(i + 2));
    killed += r.status != 0 ? 1 : 0;
    int rewritten = 0;
    for (const auto& f : files) {
      const std::string b = readFile(out + "/" + f);
      if (b == "OLD") continue;
      ++rewritten;
      SCOPED_TRACE(f + " after a kill at " + std::to_string(kill_at[i]) + " s of a " + std::to_string(t_run) +
                   " s run");
      if (f.ends_with(".png")) {
        ASSERT_GE(b.size(), 20u);
        EXPECT_EQ(b.compare(b.size() - 8, 4, "IEND"), 0);  // the PNG's last chunk is there
      } else if (f.ends_with(".json")) {
        EXPECT_TRUE(nlohmann::json::accept(b));  // whole, parseable JSON
      } else if (f.ends_with(".csv")) {
        EXPECT_EQ(b.back(), '\n');
      } else {
        const auto info = run(cli() + " info " + out + "/" + f);
        EXPECT_EQ(info.status, 0) << info.err;
      }
    }
    if (r.status != 0 && rewritten > 0) ++killed_writing;
  }
  std::printf("[kill test] %d of %zu runs killed before they finished, %d of them after writing some "
              "outputs (a whole run: %.2f s)\n",
              killed, kill_at.size(), killed_writing, t_run);
  EXPECT_GT(killed, 0);
}

TEST(CliExplore, ListParamsAndHelp) {
  const auto r = run(cli() + " explore --list-params");
  ASSERT_EQ(r.status, 0);
  for (const char* name : {"mission.scan_interval_s", "sensor.width_px", "robot.radius_m", "sampling.n_q",
                           "ff.radius_m", "map.clear_max_range"}) {
    EXPECT_NE(r.out.find(name), std::string::npos) << name;
  }
  const auto h = run(cli() + " explore --help");
  EXPECT_EQ(h.status, 0);
  EXPECT_NE(h.out.find("--clear-max-range"), std::string::npos);
}


// The header row of a CSV, split at its commas.
std::vector<std::string> csvHeader(const std::string& csv) {
  std::vector<std::string> names;
  std::string cell;
  for (char c : csv.substr(0, csv.find('\n'))) {
    if (c == ',') {
      names.push_back(cell);
      cell.clear();
    } else {
      cell += c;
    }
  }
  names.push_back(cell);
  return names;
}

// The outputs of a finished mission: gain.png, the summary's exploration keys (the metrics, what
// remains and why, the sites given up) and steps.csv's per-step gain columns, each row as long as the
// header. With `--cache-dir ""` nothing is cached. Guards: gain.png or a key left out of the writers,
// a remaining target without its reason, and rows out of step with the header.
TEST(CliExplore, MissionWritesGainPlotMetricsAndStepColumns) {
  test::TempDir d;
  const std::string out = d.file("run");
  const auto r = run(cli() + " explore --world tiny --out " + out + " --no-progress --cache-dir \"\"");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(isPng(out + "/gain.png"));
  const auto s = nlohmann::json::parse(readFile(out + "/summary.json"));
  for (const char* k : {"gain_rank_correlation", "longest_no_gain_m", "distance_after_95_m", "remaining",
                        "unresolvable_sites"}) {
    EXPECT_TRUE(s.contains(k)) << k;
  }
  // The metrics are numbers, or null where they are undefined (NaN).
  for (const char* k : {"gain_rank_correlation", "distance_after_95_m"}) {
    EXPECT_TRUE(s[k].is_number() || s[k].is_null()) << k << ": " << s[k];
  }
  EXPECT_TRUE(s["longest_no_gain_m"].is_number());
  EXPECT_GE(s["longest_no_gain_m"].get<double>(), 0.0);
  ASSERT_TRUE(s["remaining"].is_array());
  for (const auto& t : s["remaining"]) {
    ASSERT_TRUE(t.contains("reason")) << t;
    const std::string why = t["reason"];
    EXPECT_TRUE(why == "out_of_reach" || why == "unresolvable" || why == "no_valid_view") << why;
    EXPECT_EQ(t["p"].size(), 3U);
    EXPECT_EQ(t.contains("site"), why == "unresolvable") << t;
  }
  ASSERT_TRUE(s["unresolvable_sites"].is_array());
  for (const auto& site : s["unresolvable_sites"]) {
    for (const char* k : {"id", "p", "attempts", "steps", "given_up_at_step", "reason"}) {
      EXPECT_TRUE(site.contains(k)) << k << " in " << site;
    }
  }
  const std::string steps = readFile(out + "/steps.csv");
  const std::vector<std::string> header = csvHeader(steps);
  for (const char* c : {"predicted_gain", "realised_cells", "new_covered", "seen_targets"}) {
    EXPECT_EQ(std::count(header.begin(), header.end(), c), 1) << c;
  }
  EXPECT_EQ(lineCount(steps), s["steps"].get<int>() + 1);
  std::size_t pos = steps.find('\n') + 1;
  for (int row = 0; pos < steps.size(); ++row) {
    const std::size_t end = steps.find('\n', pos);
    EXPECT_EQ(csvHeader(steps.substr(pos, end - pos)).size(), header.size()) << "row " << row;
    pos = end + 1;
  }
}

// --method oracle runs the clairvoyant reference: it completes (its goal or its tour's end) and says
// it was the oracle; --method bogus is a usage error (exit 2) in one line. Guards: the option's check
// or the method's parse dropping "oracle", and a bad method running a mission anyway.
TEST(CliExplore, OracleMethodRunsAndABadMethodExitsTwo) {
  test::TempDir d;
  const auto r = run(cli() + " explore --world tiny --method oracle --out " + d.file("oracle") +
                     " --no-progress --cache-dir \"\" --set oracle.coverage_goal=0.9");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto s = nlohmann::json::parse(readFile(d.file("oracle") + "/summary.json"));
  EXPECT_EQ(s["method"], "oracle");
  EXPECT_EQ(s["termination"], "complete");
  EXPECT_GE(s["coverage"].get<double>(), 0.9);
  EXPECT_TRUE(isPng(d.file("oracle") + "/gain.png"));
  const auto bad = run(cli() + " explore --world tiny --method bogus --out " + d.file("bogus") + " --cache-dir \"\"");
  EXPECT_EQ(bad.status, 2) << bad.err;
  EXPECT_EQ(lineCount(bad.err), 1) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(d.file("bogus") + "/summary.json"));
}

}  // namespace
}  // namespace surfront
