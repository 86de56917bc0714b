// OctoMap scan graphs (io/scan_graph.h) and `surfront live`: the encoder writes ScanGraph::writeBinary's
// bytes; the parser reads what ScanGraph::readBinary reads and transforms as graph2tree does; bad
// files are one IoError naming the file; `surfront live` writes the .ot and .bt graph2tree writes,
// byte for byte, and its incremental frontiers equal the full pipeline's after every scan of a
// whole office mission.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <octomap/ScanGraph.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/io/scan_graph.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/world.h>
#include "test_utils.h"

namespace surfront {
namespace {

using octomap::point3d;
using octomap::pose6d;

// Scans of the office world along a path, each cloud in its sensor's frame (the sensor turned by its
// yaw and pitched a little, so that the poses' rotations are not trivial). Returns 1 cm past each
// surface; a ray without one ends 1 m past the range. `far` points (one per scan) lie beyond the
// key range of a 0.05 m tree.
std::vector<SensorScan> officeScans(int scans, int stride, bool far) {
  const World world = builtinWorld("office");
  const WorldTracer tracer(world.mesh);
  const DepthSensorSpec spec;
  std::vector<SensorScan> out;
  for (int i = 0; i < scans; ++i) {
    const double t = static_cast<double>(i) / std::max(1, scans - 1);
    const Eigen::Vector3d o(1.0 + 13.0 * t, 4.0 + 0.6 * std::sin(7.0 * t), 0.6);
    const double yaw = 2.0 * 3.14159265358979 * 1.7 * t;
    const DepthScan d = renderDepth(tracer, spec, o, yaw, 0.1 * std::sin(5.0 * t));
    SensorScan s;
    s.pose = pose6d(static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z()), 0.0, 0.1,
                    yaw);
    const pose6d to_sensor = s.pose.inv();
    for (std::size_t k = 0; k < d.range.size(); k += static_cast<std::size_t>(stride)) {
      const Eigen::Vector3d dir = d.directions[k].cast<double>();
      const double r = std::isfinite(d.range[k]) ? d.range[k] + 0.01 : spec.range_m + 1.0;
      const Eigen::Vector3d p = o + dir * r;
      s.cloud.push_back(to_sensor.transform(
          point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()))));
    }
    if (far) s.cloud.push_back(to_sensor.transform(point3d(5000.0f, 4.0f, 0.5f)));
    out.push_back(std::move(s));
  }
  return out;
}

std::string octomapGraphBytes(const std::vector<SensorScan>& scans) {
  octomap::ScanGraph graph;
  octomap::ScanNode* previous = nullptr;
  for (const SensorScan& s : scans) {
    octomap::ScanNode* node = graph.addNode(new octomap::Pointcloud(s.cloud), s.pose);
    if (previous != nullptr) (void)graph.addEdge(previous, node, previous->pose.inv() * node->pose);
    previous = node;
  }
  std::ostringstream out(std::ios::binary);
  const test::QuietStderr quiet;  // OctoMap's writer reports every cloud on stderr
  graph.writeBinary(out);
  return out.str();
}

TEST(ScanGraph, EncodesOctomapsBytes) {
  const std::vector<SensorScan> scans = officeScans(4, 97, true);
  EXPECT_EQ(encodeScanGraph(scans), octomapGraphBytes(scans));
  EXPECT_EQ(encodeScanGraph({scans[0]}), octomapGraphBytes({scans[0]}));
}

TEST(ScanGraph, ParsesAsOctomapsReaderAndTransformsAsGraph2tree) {
  const std::vector<SensorScan> scans = officeScans(5, 53, true);
  test::TempDir d;
  const std::string path = d.file("g.graph");
  writeScanGraph(scans, path);
  ScanGraphInfo info;
  const std::vector<GraphScan> parsed = readScanGraph(path, &info);
  EXPECT_EQ(info.nodes, 5u);
  EXPECT_EQ(info.edges, 4u);
  // OctoMap's reader, then graph2tree's transform.
  octomap::ScanGraph graph;
  {
    std::ifstream in(path, std::ios::binary);
    const test::QuietStderr quiet;
    graph.readBinary(in);
  }
  ASSERT_EQ(graph.size(), parsed.size());
  std::size_t points = 0;
  for (std::size_t n = 0; n < parsed.size(); ++n) {
    octomap::ScanNode* node = graph.getNodeByID(static_cast<unsigned>(n));
    ASSERT_NE(node, nullptr);
    const pose6d frame_origin = node->pose;
    const point3d sensor_origin = frame_origin.inv().transform(node->pose.trans());
    node->scan->transform(frame_origin);
    const point3d origin = frame_origin.transform(sensor_origin);
    EXPECT_EQ(parsed[n].id, n);
    EXPECT_TRUE(parsed[n].origin == origin) << n;
    ASSERT_EQ(parsed[n].cloud.size(), node->scan->size());
    for (std::size_t k = 0; k < parsed[n].cloud.size(); ++k) {
      ASSERT_TRUE(parsed[n].cloud[k] == (*node->scan)[k]) << n << " " << k;
    }
    points += parsed[n].cloud.size();
  }
  EXPECT_EQ(info.points, points);
}

// Overwrites the float64 at byte `at` with v.
std::string withDouble(std::string bytes, std::size_t at, double v) {
  std::memcpy(bytes.data() + at, &v, 8);
  return bytes;
}

std::string withU32(std::string bytes, std::size_t at, std::uint32_t v) {
  std::memcpy(bytes.data() + at, &v, 4);
  return bytes;
}

TEST(ScanGraph, BadBytesAreOneErrorNamingTheFile) {
  const std::vector<SensorScan> scans = officeScans(2, 4000, false);
  const std::string good = encodeScanGraph(scans);
  ASSERT_NO_THROW((void)parseScanGraph(good, "g.graph"));
  const std::size_t n0 = scans[0].cloud.size();
  const std::size_t first_point = 4 + 4;                   // node count, point count
  const std::size_t first_pose = first_point + 28 * n0;    // after the first cloud
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::pair<std::string, std::string>> bad = {
      {"", "empty"},
      {std::string(4, '\0') + good.substr(4), "no scans"},
      {"this is a text file, not a graph\n", "node count"},
      {withU32(good, 4, 0), "no points"},
      {withU32(good, 4, 0xffffffffU), "point count"},
      {withU32(good, 0, 0x7fffffffU), "node count"},
      {withDouble(good, first_point + 4, nan), "not finite"},
      {withDouble(good, first_point + 12, std::numeric_limits<double>::infinity()), "not finite"},
      {withDouble(good, first_pose + 4, nan), "translation"},
      {withDouble(withDouble(withDouble(withDouble(good, first_pose + 32, 0), first_pose + 40, 0), first_pose + 48, 0),
                  first_pose + 56, 0),
       "unit quaternion"},
      {withDouble(good, first_pose + 32, nan), "rotation"},
      {good + "x", "follow the last edge"},
      {withU32(good, good.size() - 80, 7), "node id"},
  };
  // Every truncation.
  for (std::size_t len = 1; len < good.size(); len += 1 + len / 50) bad.emplace_back(good.substr(0, len), "");
  for (const auto& [bytes, why] : bad) {
    try {
      (void)parseScanGraph(bytes, "dir/g.graph");
      ADD_FAILURE() << "accepted: " << why << " (" << bytes.size() << " bytes)";
    } catch (const IoError& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("dir/g.graph: ", 0), 0u) << m;
      EXPECT_NE(m.find(why), std::string::npos) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
  }
  EXPECT_THROW((void)readScanGraph("/nonexistent/g.graph"), IoError);
}

// graph2tree from Debian's octomap-tools; where it is missing the comparison is skipped, but not in CI
// (scripts/setup installs it).
std::string graph2tree() {
  if (test::run("command -v graph2tree").status == 0) return "graph2tree";
  return "";
}

TEST(LiveCommand, WritesTheTreesGraph2treeWrites) {
  const std::string g2t = graph2tree();
  if (g2t.empty()) {
    if (test::dataRequired()) FAIL() << "graph2tree (octomap-tools) is not installed: run scripts/setup";
    GTEST_SKIP() << "graph2tree (octomap-tools) is not installed";
  }
  test::TempDir d;
  const std::string graph = d.file("office.graph");
  writeScanGraph(officeScans(8, 3, true), graph);
  for (const char* res : {"0.1", "0.05"}) {
    for (const char* range : {"", "3"}) {
      const std::string tag = std::string(res) + "_" + (*range ? range : "none");
      const std::string out = d.file("live_" + tag);
      const std::string x = d.file("g2t_" + tag + ".bt");
      std::string live = test::cliPath() + " live --no-progress --graph " + graph + " --resolution " + res +
                         " --out " + out;
      std::string ref = g2t + " -i " + graph + " -o " + x + " -res " + res;
      if (*range) {
        live += std::string(" --max-range ") + range;
        ref += std::string(" -m ") + range;
      }
      const auto r = test::run(live);
      ASSERT_EQ(r.status, 0) << tag << ": " << r.err;
      ASSERT_EQ(test::run(ref + " > /dev/null 2>&1").status, 0) << tag;
      EXPECT_TRUE(readFile(out + "/final_map.ot") == readFile(x + ".ot")) << tag << ": .ot differs";
      EXPECT_TRUE(readFile(out + "/final_map.bt") == readFile(x)) << tag << ": .bt differs";
      // One line per scan with the documented keys; the representatives add up.
      std::istringstream lines(readFile(out + "/updates.jsonl"));
      std::string line;
      int n = 0;
      long long live_reps = 0;
      while (std::getline(lines, line)) {
        const auto j = nlohmann::json::parse(line);
        for (const char* k : {"scan", "points", "insert_ms", "update_ms", "frontier_voxels", "representatives",
                              "added", "removed"}) {
          ASSERT_TRUE(j.contains(k)) << k;
        }
        EXPECT_EQ(j["scan"].get<int>(), n);
        live_reps += static_cast<long long>(j["added"].size()) - static_cast<long long>(j["removed"].size());
        EXPECT_EQ(live_reps, j["representatives"].get<long long>()) << tag << " scan " << n;
        ++n;
      }
      EXPECT_EQ(n, 8);
      const auto f = nlohmann::json::parse(readFile(out + "/frontiers.json"));
      EXPECT_EQ(static_cast<long long>(f["representatives"].size()), live_reps);
    }
  }
}

// The whole office mission's scans, replayed with the full pipeline (sf) or baseline (ff) run after
// every one to compare, at 1 and 2 threads; the ff patch ids add up as the representatives' do.
TEST(LiveCommand, IncrementalEqualsFullOverAWholeOfficeMission) {
  test::TempDir d;
  auto r = test::run(test::cliPath() + " explore --world office --seed 1 --no-progress --cache-dir '' --scans-graph --out " +
                     d.file("m"));
  ASSERT_EQ(r.status, 0) << r.err;
  // The same frontiers at both thread counts (times aside: the stages' ms differ).
  auto strip = [](nlohmann::json j) {
    j.erase("stages");
    j.erase("total_ms");
    return j;
  };
  for (const char* method : {"sf", "ff"}) {
    for (const char* threads : {"1", "2"}) {
      r = test::run(test::cliPath() + " live --no-progress --compare-full --max-range 3.5 --method " + method +
                    " --threads " + threads + " --graph " + d.file("m/scans.graph") + " --out " +
                    d.file(std::string("live_") + method + threads));
      EXPECT_EQ(r.status, 0) << method << " " << threads << ": " << r.err;
    }
    const std::string one = d.file(std::string("live_") + method + "1");
    EXPECT_EQ(strip(nlohmann::json::parse(readFile(one + "/frontiers.json"))),
              strip(nlohmann::json::parse(readFile(d.file(std::string("live_") + method + "2/frontiers.json")))));
    std::istringstream lines(readFile(one + "/updates.jsonl"));
    std::string line;
    long long targets = 0;
    while (std::getline(lines, line)) {
      const auto j = nlohmann::json::parse(line);
      targets += static_cast<long long>(j["added"].size()) - static_cast<long long>(j["removed"].size());
      EXPECT_EQ(targets, j["representatives"].get<long long>()) << method << " scan " << j["scan"];
    }
    EXPECT_GT(targets, 0) << method;
  }
}

TEST(LiveCommand, BadInputIsOneLineExitOneAndWritesNothing) {
  test::TempDir d;
  const std::string good = encodeScanGraph(officeScans(2, 4000, false));
  test::writeBytes(d.file("text.graph"), "not a graph\n");
  test::writeBytes(d.file("cut.graph"), good.substr(0, good.size() / 2));
  test::writeBytes(d.file("nan.graph"), withDouble(good, 8 + 28 * 5 + 4, std::nan("")));
  test::writeBytes(d.file("empty.graph"), withU32(good, 0, 0));
  for (const std::string f : {"text.graph", "cut.graph", "empty.graph", "missing.graph"}) {
    const std::string out = d.file("out_" + f);
    const auto r = test::run(test::cliPath() + " live --graph " + d.file(f) + " --out " + out);
    EXPECT_EQ(r.status, 1) << f << ": " << r.err;
    EXPECT_EQ(test::lineCount(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(d.file(f)), std::string::npos) << r.err;
    EXPECT_FALSE(std::ifstream(out + "/updates.jsonl").good()) << f;
  }
  for (const char* args : {" --resolution 0", " --resolution -1", " --method ff --set edges.kappa=1",
                           " --set nosuch=1", " --method xx"}) {
    const auto r = test::run(test::cliPath() + " live --graph " + d.file("nan.graph") + args + " --out " + d.file("o"));
    EXPECT_EQ(r.status, 2) << args << ": " << r.err;
    EXPECT_EQ(test::lineCount(r.err), 1) << args << ": " << r.err;
  }
}

TEST(LiveCommand, NanPoseIsAnError) {
  test::TempDir d;
  const std::vector<SensorScan> scans = officeScans(2, 4000, false);
  const std::string good = encodeScanGraph(scans);
  const std::size_t pose = 8 + 28 * scans[0].cloud.size();
  test::writeBytes(d.file("nanpose.graph"), withDouble(good, pose + 4, std::nan("")));
  const auto r = test::run(test::cliPath() + " live --graph " + d.file("nanpose.graph") + " --out " + d.file("o"));
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("scan 0's pose"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace surfront
