// The surfront command line, run as a child process.
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <octomap/OcTree.h>

#include <surfront/core/atomic_file.h>
#include <surfront/io/ray_file.h>
#include <surfront/visibility/exact_ray_caster.h>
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
    EXPECT_NEAR(ex, 39.0, 0.5);  // the map's documented extent, 39 x 15 x 3.1 m (docs/design.md §9)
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

namespace surfront {
namespace {

// A room corner at 0.1 m: a floor and a wall, free space above the floor, Unknown everywhere else
// (beyond the wall's far side, below the floor, above 1.5 m, outside x, y in [-1, 2)).
void writeRoomCorner(const std::string& path) {
  octomap::OcTree tree(0.1);
  for (int x = -10; x < 20; ++x) {
    for (int y = -10; y < 20; ++y) {
      for (int z = 0; z < 15; ++z) {
        const bool wall = x == 10 && z < 10;
        if (x > 10 && z > 0) continue;  // Unknown behind the wall
        const octomap::point3d c((x + 0.5) * 0.1, (y + 0.5) * 0.1, (z + 0.5) * 0.1);
        tree.updateNode(c, z == 0 || wall);
      }
    }
  }
  ASSERT_TRUE(tree.writeBinary(path));
}

// Rays from anywhere around the room (inside the floor and the wall, in Unknown space, outside the
// map) in random directions, with short, long, zero, tiny and a few unlimited ranges. `unlimited`:
// how many rays in 100 have no range (an unlimited ray that ignores Unknown runs to the edge of
// OctoMap's key range, 65,536 cells, in both casters).
std::string roomRays(int n, int unlimited, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> ux(-1.5f, 2.5f);
  std::uniform_real_distribution<float> uz(-0.3f, 1.8f);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int> pick(0, 99);
  std::string text = "# ox oy oz dx dy dz max_range\n";
  char line[256];
  for (int i = 0; i < n; ++i) {
    const int k = pick(rng);
    const double range = k < unlimited ? -1.0 : k < 40 ? 0.5 : k < 80 ? 3.0 : k < 90 ? 8.0 : k < 95 ? 0.0 : 1e-3;
    const float ox = ux(rng), oy = ux(rng), oz = uz(rng);
    const float dx = g(rng), dy = g(rng), dz = g(rng);
    std::snprintf(line, sizeof line, "%.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", ox, oy, oz, dx, dy, dz, range);
    text += line;
  }
  return text;
}

// The answer lines `hit end_x end_y end_z` of surfront raycast.
std::vector<RayAnswer> parseAnswers(const std::string& text) {
  std::vector<RayAnswer> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream l(line);
    int hit = -1;
    std::string x, y, z, extra;
    l >> hit >> x >> y >> z;
    EXPECT_TRUE(!l.fail() && !(l >> extra) && (hit == 0 || hit == 1)) << "bad answer line: " << line;
    RayAnswer a;
    a.hit = hit == 1;
    a.end = Eigen::Vector3f(std::strtof(x.c_str(), nullptr), std::strtof(y.c_str(), nullptr),
                            std::strtof(z.c_str(), nullptr));
    out.push_back(a);
  }
  return out;
}

// OcTree::castRay on each ray as the command reads it, `end` starting at (0, 0, 0).
std::vector<RayAnswer> octomapAnswers(const octomap::OcTree& tree, const std::vector<RayQuery>& rays,
                                      bool ignore_unknown) {
  std::vector<RayAnswer> out;
  const test::QuietStderr quiet;  // unlimited rays that ignore Unknown reach the key range's edge
  for (const RayQuery& q : rays) {
    octomap::point3d end(0, 0, 0);
    RayAnswer a;
    a.hit = tree.castRay(toPoint3d(q.origin), toPoint3d(q.direction), end, ignore_unknown, q.max_range);
    a.end = toEigen(end);
    out.push_back(a);
  }
  return out;
}

TEST(Cli, RaycastAnswersAsOctomapCastRayInInputOrder) {
  test::TempDir d;
  const std::string map = d.file("room.bt");
  writeRoomCorner(map);
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary(map));
  const std::string rays_path = d.file("rays.txt");
  test::writeBytes(rays_path, roomRays(3000, 1, 17));
  const std::vector<RayQuery> rays = readRayFile(rays_path);
  ASSERT_EQ(rays.size(), 3000u);

  for (bool ignore : {false, true}) {
    const std::vector<RayAnswer> want = octomapAnswers(tree, rays, ignore);
    std::size_t hits = 0;
    for (const RayAnswer& a : want) hits += a.hit;
    std::printf("ignore_unknown %d: %zu of %zu rays hit\n", ignore ? 1 : 0, hits, rays.size());
    EXPECT_GT(hits, 150u);  // the rays meet the scene, and pass it
    EXPECT_LT(hits, 2850u);
    const std::string flags = ignore ? " --ignore-unknown" : "";
    // Exact back end: castRay's answer, end included, on every ray, on stdout and in --out alike.
    auto r = run(cli() + " raycast " + map + " --rays " + rays_path + flags + " --threads 2");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("rays/s"), std::string::npos) << r.err;
    const std::vector<RayAnswer> got = parseAnswers(r.out);
    ASSERT_EQ(got.size(), rays.size());
    for (std::size_t i = 0; i < rays.size(); ++i) {
      EXPECT_EQ(got[i].hit, want[i].hit) << "ray " << i << " ignore " << ignore;
      EXPECT_EQ(got[i].end, want[i].end) << "ray " << i << " ignore " << ignore;
    }
    r = run(cli() + " raycast " + map + " --rays " + rays_path + flags + " --backend exact --threads 1 --out " +
            d.file("exact.txt") + " --compare-octomap");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(readFile(d.file("exact.txt")), test::run(cli() + " raycast " + map + " --rays " + rays_path + flags).out);
    EXPECT_NE(r.err.find("agreement 100.0000% (3000 / 3000 rays"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("100.0000% with the same end on every ray"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("speed ratio exact / OctoMap"), std::string::npos) << r.err;
    if (!ignore) continue;
    // Embree back end, occupancy only: castRay's hit/miss and hit cell on these rays (none lies on
    // a face plane or a corner); a miss may end a cell from OctoMap's end, as documented.
    for (const char* quality : {"", " --scene-quality low", " --scene-quality medium", " --scene-quality high"}) {
      r = run(cli() + " raycast " + map + " --rays " + rays_path + flags + " --backend embree" + quality +
              " --compare-octomap");
      ASSERT_EQ(r.status, 0) << quality << ": " << r.err;
      EXPECT_NE(r.err.find("agreement 100.0000% (3000 / 3000 rays"), std::string::npos) << r.err;
      EXPECT_NE(r.err.find(std::string("quality ") + (*quality ? quality + 17 : "low")), std::string::npos)
          << r.err;
      const std::vector<RayAnswer> emb = parseAnswers(r.out);
      ASSERT_EQ(emb.size(), rays.size());
      for (std::size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(emb[i].hit, want[i].hit) << "ray " << i << quality;
        if (want[i].hit) {
          EXPECT_EQ(emb[i].end, want[i].end) << "ray " << i << quality;
        }
      }
    }
  }
}

TEST(Cli, RaycastUsageErrors) {
  test::TempDir d;
  const std::string map = d.file("room.bt");
  writeRoomCorner(map);
  test::writeBytes(d.file("rays.txt"), roomRays(10, 0, 3));
  const std::string base = cli() + " raycast " + map + " --rays " + d.file("rays.txt");
  for (const char* args : {" --backend embree",  // Embree answers occupancy only
                           " --scene-quality high",  // the exact back end has no scene
                           " --backend embree --ignore-unknown --scene-quality best", " --backend optix"}) {
    const auto r = run(base + args);
    EXPECT_EQ(r.status, 2) << args << ": " << r.err;
    EXPECT_EQ(lineCount(r.err), 1) << args << ": " << r.err;
    EXPECT_TRUE(r.out.empty()) << args;
  }
  test::writeBytes(d.file("bad.txt"), "0 0 0 1 0 0 1\n0 0 0 1 0\n");
  const auto r = run(cli() + " raycast " + map + " --rays " + d.file("bad.txt"));
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find(d.file("bad.txt")), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
}

}  // namespace
}  // namespace surfront
