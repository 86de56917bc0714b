// The surfront command line, run as a child process.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "surfront/io/atomic_file.h"
#include "test_utils.h"

namespace surfront {
namespace {

using test::lineCount;
using test::run;

std::string cli() { return test::cliPath(); }

TEST(Cli, HelpAndVersion) {
  auto r = run(cli() + " --help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  EXPECT_NE(r.out.find("demo"), std::string::npos);
  r = run(cli() + " info --help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("--json"), std::string::npos);
  EXPECT_EQ(run(cli() + " --version").status, 0);
}

TEST(Cli, UsageErrorsExitTwoWithOneLine) {
  for (const char* args : {"", " info", " nosuchcommand", " info a.bt --threads -3", " info a.bt --bogus",
                           " info a.bt --max-memory 12Q"}) {
    std::string map_arg = args;
    const auto r = run(cli() + map_arg);
    EXPECT_EQ(r.status, 2) << args << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << args << ": " << r.err;
  }
}

TEST(Cli, BadFilesExitOneWithOneLineNamingTheFile) {
  test::TempDir d;
  test::writeBytes(d.file("junk.bt"), "not a map\n");
  test::writeBytes(d.file("empty.bt"), "");
  for (const std::string& f : {d.file("missing.bt"), d.file("junk.bt"), d.file("empty.bt"), d.path()}) {
    const auto r = run(cli() + " info " + f);
    EXPECT_EQ(r.status, 1) << f << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(f), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(Cli, DemoWritesAMapThatInfoReads) {
  test::TempDir d;
  auto r = run(cli() + " demo --skip-mission --out " + d.file("demo") + " --resolution 0.1");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("occupied voxels"), std::string::npos);
  r = run(cli() + " info --json " + d.file("demo/demo_map.bt"));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  for (const char* key : {"resolution", "bounds_min", "bounds_max", "occupied_voxels", "free_voxels",
                          "exposed_voxels", "blocks", "memory_bytes", "load_ms", "convert_ms"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_DOUBLE_EQ(j["resolution"].get<double>(), 0.1);
  EXPECT_EQ(j["bounds_min"].size(), 3u);
  EXPECT_GT(j["occupied_voxels"].get<long>(), 0);
  const auto saved = nlohmann::json::parse(readFile(d.file("demo/info.json")));
  EXPECT_EQ(saved["occupied_voxels"], j["occupied_voxels"]);
}

TEST(Cli, MemoryBudgetRefusalExitsThree) {
  test::TempDir d;
  ASSERT_EQ(run(cli() + " demo --skip-mission --out " + d.file("demo") + " --resolution 0.1").status, 0);
  const auto r = run(cli() + " info " + d.file("demo/demo_map.bt") + " --max-memory 1K");
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_NE(r.err.find("estimated"), std::string::npos) << r.err;
  EXPECT_EQ(lineCount(r.err), 1);
}

TEST(Cli, InfoOnRealMapMatchesKnownExtent) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  for (int threads : {1, 2}) {
    const auto r = run(cli() + " info --json --threads " + std::to_string(threads) + " " + path);
    ASSERT_EQ(r.status, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_DOUBLE_EQ(j["resolution"].get<double>(), 0.08);
    const double ex = j["bounds_max"][0].get<double>() - j["bounds_min"][0].get<double>();
    EXPECT_NEAR(ex, 39.0, 0.5);  // SOURCES.md: 39 x 15 x 3.1 m
    EXPECT_EQ(j["threads"].get<int>(), threads);
  }
}

TEST(Cli, FrontiersWritesJsonAndPly) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  test::TempDir d;
  auto r = run(cli() + " frontiers " + path + " --out " + d.file("f.json") + " --ply " + d.file("f.ply"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("representatives"), std::string::npos);
  EXPECT_NE(r.out.find("total"), std::string::npos);
  const auto j = nlohmann::json::parse(readFile(d.file("f.json")));
  EXPECT_FALSE(j["representatives"].empty());
  EXPECT_EQ(readFile(d.file("f.ply")).substr(0, 4), "ply\n");
  r = run(cli() + " frontiers --json " + path);
  ASSERT_EQ(r.status, 0) << r.err;
  const auto k = nlohmann::json::parse(r.out);
  EXPECT_EQ(k["stages"].size(), 7u);
  EXPECT_TRUE(k.contains("total_ms"));
}

TEST(Cli, FrontiersParameterErrors) {
  auto r = run(cli() + " frontiers --list-params");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("edges.kappa"), std::string::npos);
  test::TempDir d;
  ASSERT_EQ(run(cli() + " demo --skip-mission --out " + d.file("demo") + " --resolution 0.1").status, 0);
  const std::string map = d.file("demo/demo_map.bt");
  for (const char* bad : {" --set edges.kappa=7", " --set nosuch=1", " --set edges.kappa", " --method xx", ""}) {
    const std::string cmd = std::string(bad).empty() ? cli() + " frontiers" : cli() + " frontiers " + map + bad;
    r = run(cmd);
    EXPECT_EQ(r.status, 2) << bad << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
  }
  // --set takes one name=value each time, so the map may follow it.
  r = run(cli() + " frontiers --set edges.kappa=0.4 --set normals.radius_vox=2 " + map + " --json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(run(cli() + " frontiers --method ff --set edges.kappa=0.4 " + map).status, 2);
  EXPECT_EQ(run(cli() + " frontiers --radius 0.3 " + map).status, 2);
  r = run(cli() + " frontiers --method both --json " + map);
  ASSERT_EQ(r.status, 0) << r.err;
  const auto both = nlohmann::json::parse(r.out);
  EXPECT_TRUE(both.contains("sf") && both.contains("ff"));
  EXPECT_TRUE(both["ff"].contains("stages") && both["ff"].contains("total_ms") && both["ff"].contains("counts"));
  r = run(cli() + " frontiers " + map + " --out " + d.file("no/such/dir/f.json"));
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_EQ(lineCount(r.err), 1) << r.err;
}

}  // namespace
}  // namespace surfront

// surfront render (apps/cmd_render.cpp).
namespace surfront {
namespace {

TEST(Cli, RenderWritesPngsAndRejectsBadInput) {
  const std::string cli = test::cliPath();
  test::TempDir d;
  ASSERT_EQ(test::run(cli + " demo --skip-mission --out " + d.file("demo") + " --resolution 0.1").status, 0);
  const std::string map = d.file("demo/demo_map.bt");
  test::writeBytes(d.file("path.txt"), "# x y z\n0 0 0.5\n1.0, 0.5, 0.5\n\n2 1 0.5 extra\n");
  const std::string png_magic("\x89PNG\r\n\x1a\n", 8);
  for (const std::string& extra : {std::string(""), std::string(" --top-down"),
                                   " --trajectory " + d.file("path.txt") + " --max-z 1.5 --elevation 70"}) {
    const std::string out = d.file("map.png");
    const auto r = test::run(cli + " render " + map + " --out " + out + " --width 160 --height 120" + extra);
    ASSERT_EQ(r.status, 0) << extra << ": " << r.err;
    EXPECT_NE(r.out.find("pixels show voxels"), std::string::npos) << r.out;
    EXPECT_EQ(readFile(out).substr(0, 8), png_magic);
  }
  // Bad command lines exit 2, bad files 1, each with one line naming the problem.
  for (const std::string& bad : {std::string(" --width 0"), std::string(" --height 99999"), std::string(" --eye 1,2"),
                                 std::string(" --fov 200"), std::string(" --target a,b,c")}) {
    const auto r = test::run(cli + " render " + map + " --out " + d.file("x.png") + bad);
    EXPECT_EQ(r.status, 2) << bad << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
  }
  test::writeBytes(d.file("bad_path.txt"), "0 0 0\n1 one 2\n");
  for (const std::string& bad : {" --trajectory " + d.file("bad_path.txt"), " --trajectory " + d.file("missing.txt"),
                                 " --out " + d.file("no/such/dir/x.png")}) {
    const auto r = test::run(cli + " render " + map + bad);
    EXPECT_EQ(r.status, 1) << bad << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << r.err;
  }
  const auto r = test::run(cli + " render " + d.file("missing.bt") + " --out " + d.file("x.png"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("missing.bt"), std::string::npos) << r.err;
}

TEST(Cli, NbvJsonPrintsTheOutSchemaOnStdout) {
  test::TempDir d;
  ASSERT_EQ(run(cli() + " demo --skip-mission --out " + d.file("demo") + " --resolution 0.1").status, 0);
  const std::string map = d.file("demo/demo_map.bt");
  const std::string base = cli() + " nbv " + map + " --pose 1.2,1.2,0.5,0 --seed 3";  // the demo's scan pose
  auto r = run(base + " --json --out " + d.file("v.json"));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto printed = nlohmann::json::parse(r.out);  // nothing but the JSON on stdout
  const auto written = nlohmann::json::parse(readFile(d.file("v.json")));
  for (const char* k : {"method", "seed", "pose", "views", "representatives", "timings_ms", "counts", "params", "reason"}) {
    EXPECT_TRUE(printed.contains(k)) << k;
  }
  // The same document as --out, but for the times.
  auto strip = [](nlohmann::json j) {
    j.erase("timings_ms");
    return j;
  };
  EXPECT_EQ(strip(printed), strip(written));
  EXPECT_EQ(printed["params"]["robot.linear_speed_mps"], 0.5);
  // --list-params names the new parameters; a region set on the command line reaches the params.
  r = run(cli() + " nbv --list-params");
  ASSERT_EQ(r.status, 0);
  for (const char* n : {"robot.linear_speed_mps", "robot.angular_speed_radps", "ground.region_min_x_m",
                        "ground.region_max_y_m"}) {
    EXPECT_NE(r.out.find(n), std::string::npos) << n;
  }
  ASSERT_FALSE(printed["views"].empty()) << printed["reason"];
  r = run(base + " --json --set ground.region_max_x_m=2.0");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto bounded = nlohmann::json::parse(r.out);
  EXPECT_EQ(bounded["params"]["ground.region_max_x_m"], 2.0);
  // A view's cell centre is inside the region, so the view is within half a cell of it.
  for (const auto& v : bounded["views"]) EXPECT_LE(v["position"][0].get<double>(), 2.0 + 0.05);
  r = run(base + " --json --set ground.region_min_x_m=2 --set ground.region_max_x_m=1");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(lineCount(r.err), 1) << r.err;
}

}  // namespace
}  // namespace surfront
