#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <numbers>
#include <queue>

#include <gtest/gtest.h>

#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/io/world_loader.h>
#include <surfront/sim/world.h>
#include "test_utils.h"

namespace surfront {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

constexpr double kPi = std::numbers::pi;

// Every undirected edge in exactly two triangles, and as a directed edge once each way: the surface is
// closed and consistently oriented.
void expectClosed(const TriangleMesh& m) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (const auto& t : m.triangles) {
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  }
  for (const auto& [edge, count] : directed) {
    ASSERT_EQ(count, 1) << "edge " << edge.first << "-" << edge.second << " used twice in one direction";
    ASSERT_EQ(directed.count({edge.second, edge.first}), 1u)
        << "edge " << edge.first << "-" << edge.second << " has no opposite";
  }
}

// Positive for a closed surface whose triangles wind counter-clockwise seen from outside.
double signedVolume(const TriangleMesh& m) {
  double v = 0.0;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d a = m.vertices[t[0]].cast<double>(), b = m.vertices[t[1]].cast<double>(),
                          c = m.vertices[t[2]].cast<double>();
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

void expectBox(const Eigen::AlignedBox3d& b, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double tol,
               const std::string& what = "") {
  ASSERT_FALSE(b.isEmpty()) << what;
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(b.min()[a], lo[a], tol) << what << " min axis " << a;
    EXPECT_NEAR(b.max()[a], hi[a], tol) << what << " max axis " << a;
  }
}

// Area of a regular n-gon inscribed in a circle of radius r.
double polygonArea(double r, int n) { return 0.5 * n * r * r * std::sin(2.0 * kPi / n); }

// ---- primitives ------------------------------------------------------------------------------------

TEST(WorldPrimitives, BoxIsClosedOutwardAndExact) {
  const TriangleMesh m = makeBoxMesh(Eigen::Vector3d(2.0, 1.0, 0.5));
  EXPECT_EQ(m.size(), 12u);
  expectClosed(m);
  EXPECT_NEAR(signedVolume(m), 1.0, 1e-6);
  expectBox(m.bounds(), Eigen::Vector3d(-1, -0.5, -0.25), Eigen::Vector3d(1, 0.5, 0.25), 1e-6);
}

TEST(WorldPrimitives, CylinderIsClosedOutwardAndClose) {
  const double r = 0.5, l = 2.0;
  const TriangleMesh m = makeCylinderMesh(r, l, 32);
  EXPECT_EQ(m.size(), 4u * 32);
  expectClosed(m);
  EXPECT_NEAR(signedVolume(m), polygonArea(r, 32) * l, 1e-5);
  EXPECT_NEAR(signedVolume(m) / (kPi * r * r * l), 1.0, 0.01);
  expectBox(m.bounds(), Eigen::Vector3d(-r, -r, -l / 2), Eigen::Vector3d(r, r, l / 2), 1e-6);
}

TEST(WorldPrimitives, SphereIsClosedOutwardAndClose) {
  const double r = 1.5;
  const TriangleMesh m = makeSphereMesh(r, 16, 32);
  EXPECT_EQ(m.size(), 2u * 32 * 15);
  expectClosed(m);
  EXPECT_GT(signedVolume(m), 0.0);
  EXPECT_NEAR(signedVolume(m) / (4.0 / 3.0 * kPi * r * r * r), 1.0, 0.03);
  expectBox(m.bounds(), Eigen::Vector3d::Constant(-r), Eigen::Vector3d::Constant(r), 1e-5);
}

TEST(WorldPrimitives, ConeIsClosedOutwardAndExact) {
  const double r = 0.3, h = 0.7;
  const TriangleMesh m = makeConeMesh(r, h, 32);
  EXPECT_EQ(m.size(), 2u * 32);
  expectClosed(m);
  EXPECT_NEAR(signedVolume(m), polygonArea(r, 32) * h / 3.0, 1e-6);
  EXPECT_NEAR(signedVolume(m) / (kPi * r * r * h / 3.0), 1.0, 0.01);
  expectBox(m.bounds(), Eigen::Vector3d(-r, -r, 0), Eigen::Vector3d(r, r, h), 1e-6);
}

TEST(WorldPrimitives, BadParametersThrow) {
  EXPECT_THROW((void)makeBoxMesh(Eigen::Vector3d(1, 0, 1)), ParameterError);
  EXPECT_THROW((void)makeCylinderMesh(-1, 1), ParameterError);
  EXPECT_THROW((void)makeCylinderMesh(1, 1, 2), ParameterError);
  EXPECT_THROW((void)makeSphereMesh(1, 1), ParameterError);
  EXPECT_THROW((void)makeConeMesh(1, std::nan("")), ParameterError);
}

TEST(WorldPrimitives, AppendTransformsAndKeepsOrientationUnderMirroring) {
  TriangleMesh m;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  pose.translation() = Eigen::Vector3d(10, 0, 1);
  m.append(makeBoxMesh(Eigen::Vector3d(2, 1, 1)), pose, Eigen::Vector3d(1, 1, 2));
  expectBox(m.bounds(), Eigen::Vector3d(9.5, -1, 0), Eigen::Vector3d(10.5, 1, 2), 1e-5);
  m.append(makeConeMesh(1, 1), Eigen::Isometry3d::Identity(), Eigen::Vector3d(-1, 1, 1));
  EXPECT_EQ(m.size(), 12u + 64u);
  EXPECT_NEAR(signedVolume(m), 4.0 + polygonArea(1, 32) / 3.0, 1e-4);
  EXPECT_TRUE(TriangleMesh().bounds().isEmpty());
}

TEST(WorldPrimitives, ClearanceOfACylinderAroundAPoint) {
  const TriangleMesh box = makeBoxMesh(Eigen::Vector3d(1, 1, 1));  // [-0.5, 0.5]^3
  EXPECT_FALSE(hasClearance(box, Eigen::Vector2d(0, 0), 0.1, -2, 2));       // inside
  EXPECT_FALSE(hasClearance(box, Eigen::Vector2d(0.8, 0), 0.31, -2, 2));    // 0.3 from the side
  EXPECT_TRUE(hasClearance(box, Eigen::Vector2d(0.8, 0), 0.29, -2, 2));
  EXPECT_TRUE(hasClearance(box, Eigen::Vector2d(0.8, 0.8), 0.42, -2, 2));   // corner at 0.424
  EXPECT_FALSE(hasClearance(box, Eigen::Vector2d(0.8, 0.8), 0.43, -2, 2));
  EXPECT_TRUE(hasClearance(box, Eigen::Vector2d(0, 0), 0.1, 0.6, 2));       // above it
}

// ---- built-in worlds -------------------------------------------------------------------------------

// Cells of a 0.1 m grid over the region whose centre a robot of `radius` reaches from the start.
std::vector<std::vector<bool>> reachable(const World& w, double radius) {
  const double step = 0.1;
  const int nx = static_cast<int>(std::round(w.region.sizes().x() / step));
  const int ny = static_cast<int>(std::round(w.region.sizes().y() / step));
  const double x0 = w.region.min().x(), y0 = w.region.min().y();
  auto centre = [&](int i, int j) { return Eigen::Vector2d(x0 + (i + 0.5) * step, y0 + (j + 0.5) * step); };
  std::vector<std::vector<int>> state(nx, std::vector<int>(ny, -1));  // -1 unknown, 0 blocked, 1 reached
  std::vector<std::vector<bool>> out(nx, std::vector<bool>(ny, false));
  auto free = [&](int i, int j) {
    if (state[i][j] < 0) state[i][j] = hasClearance(w.mesh, centre(i, j), radius, w.floor_z + 0.05, w.floor_z + 2.0);
    return state[i][j] == 1;
  };
  const int si = static_cast<int>((w.start.x() - w.region.min().x()) / step);
  const int sj = static_cast<int>((w.start.y() - w.region.min().y()) / step);
  if (!free(si, sj)) return out;
  std::queue<std::pair<int, int>> q;
  q.push({si, sj});
  out[si][sj] = true;
  while (!q.empty()) {
    const auto [i, j] = q.front();
    q.pop();
    for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
      const int a = i + di, b = j + dj;
      if (a < 0 || b < 0 || a >= nx || b >= ny || out[a][b] || !free(a, b)) continue;
      out[a][b] = true;
      q.push({a, b});
    }
  }
  return out;
}

void expectStartClear(const World& w, double radius, double height = 2.0) {
  EXPECT_TRUE(w.region.contains(w.start)) << w.name;
  EXPECT_TRUE(hasClearance(w.mesh, w.start, radius, w.floor_z + 0.05, w.floor_z + height)) << w.name;
}

TEST(BuiltinWorld, OfficeExtentsAndStart) {
  const World w = makeOfficeWorld();
  EXPECT_EQ(w.name, "office");
  const Eigen::AlignedBox3d b = w.bounds();
  expectBox(b, Eigen::Vector3d(0, 0, -0.05), Eigen::Vector3d(16, 8, 2.5), 0.2, "office");
  EXPECT_NEAR(b.sizes().x(), 16.0, 0.2);
  EXPECT_NEAR(b.sizes().y(), 8.0, 0.2);
  EXPECT_EQ(w.floor_z, 0.0);
  expectBox(Eigen::AlignedBox3d(Eigen::Vector3d(w.region.min().x(), w.region.min().y(), 0),
                                Eigen::Vector3d(w.region.max().x(), w.region.max().y(), 0)),
            Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(16, 8, 0), 1e-9, "office region");
  EXPECT_EQ(w.start_yaw, 0.0);
  expectStartClear(w, 0.4);
  std::cout << "office: " << w.mesh.size() << " triangles\n";
}

// Every room: the spot 1 m inside its door and a good part of its floor are reachable by a 0.3 m
// robot that keeps 0.1 m from everything.
TEST(BuiltinWorld, OfficeRoomsReachableFromTheCorridor) {
  const World w = makeOfficeWorld();
  const auto r = reachable(w, 0.4);
  struct Room {
    double x0, y0, x1, y1;
    Eigen::Vector2d inside_door;
  };
  const std::vector<Room> rooms = {{0.1, 0.1, 5.3, 3.0, {2.7, 2.0}},   {5.4, 0.1, 10.6, 3.0, {8.0, 2.0}},
                                   {10.7, 0.1, 15.9, 3.0, {13.3, 2.0}}, {0.1, 5.0, 7.95, 7.9, {4.0, 6.0}},
                                   {8.05, 5.0, 15.9, 7.9, {12.0, 5.9}}};
  auto cell = [&](const Eigen::Vector2d& p) {
    return std::pair{static_cast<int>(p.x() / 0.1), static_cast<int>(p.y() / 0.1)};
  };
  for (const Room& room : rooms) {
    const auto [di, dj] = cell(room.inside_door);
    EXPECT_TRUE(r[di][dj]) << "room at x " << room.x0 << ".." << room.x1 << ", y " << room.y0 << ".." << room.y1;
    int reached = 0, total = 0;
    for (int i = cell({room.x0, 0}).first; i < cell({room.x1, 0}).first; ++i) {
      for (int j = cell({0, room.y0}).second; j < cell({0, room.y1}).second; ++j) {
        ++total;
        reached += r[i][j] ? 1 : 0;
      }
    }
    std::cout << "office room x " << room.x0 << ".." << room.x1 << ", y " << room.y0 << ".." << room.y1 << ": "
              << 100 * reached / total << "% of its cells reachable\n";
    EXPECT_GT(reached, total * 3 / 10) << "room at x " << room.x0 << ".." << room.x1 << ", y " << room.y0;
  }
}

TEST(BuiltinWorld, WorkshopExtentsAndTheConeOnATable) {
  const World w = makeWorkshopWorld();
  const Eigen::AlignedBox3d b = w.bounds();
  expectBox(b, Eigen::Vector3d(0, 0, -0.05), Eigen::Vector3d(12, 15, 2.5), 0.2, "workshop");
  EXPECT_NEAR(b.sizes().x(), 12.0, 0.2);
  EXPECT_NEAR(b.sizes().y(), 15.0, 0.2);
  expectStartClear(w, 0.4);
  // The cone's apex at 0.8 + 0.7 m above the centre of table A, its base on the table top.
  bool apex = false;
  for (const Eigen::Vector3f& v : w.mesh.vertices) {
    apex = apex || (v.cast<double>() - Eigen::Vector3d(3.0, 4.0, 1.5)).norm() < 1e-5;
  }
  EXPECT_TRUE(apex);
  EXPECT_FALSE(hasClearance(w.mesh, Eigen::Vector2d(3.0, 4.0), 0.05, 0.85, 1.4));       // the cone
  EXPECT_TRUE(hasClearance(w.mesh, Eigen::Vector2d(3.5, 4.0), 0.1, 0.81, 2.4));         // beside it
  EXPECT_FALSE(hasClearance(w.mesh, Eigen::Vector2d(3.0, 4.0), 0.3, 0.70, 0.79));       // the top under it
  EXPECT_TRUE(hasClearance(w.mesh, Eigen::Vector2d(3.0, 4.0), 0.3, 0.05, 0.7));         // between the legs
  std::cout << "workshop: " << w.mesh.size() << " triangles\n";
}

TEST(BuiltinWorld, TinyRoom) {
  const World w = makeTinyWorld();
  expectBox(w.bounds(), Eigen::Vector3d(0, 0, -0.05), Eigen::Vector3d(4, 3, 2.0), 1e-5, "tiny");
  expectStartClear(w, 0.5);
  EXPECT_FALSE(hasClearance(w.mesh, Eigen::Vector2d(2.6, 1.6), 0.1, 0.05, 2.0));  // the box
  EXPECT_TRUE(reachable(w, 0.4)[26][6]);                                           // beside the box
}

TEST(BuiltinWorld, DeterministicAndByName) {
  for (const std::string& name : builtinWorldNames()) {
    const World a = builtinWorld(name), b = builtinWorld(name);
    EXPECT_EQ(a.name, name);
    EXPECT_EQ(a.mesh.triangles, b.mesh.triangles) << name;
    ASSERT_EQ(a.mesh.vertices.size(), b.mesh.vertices.size()) << name;
    for (std::size_t i = 0; i < a.mesh.vertices.size(); ++i) ASSERT_EQ(a.mesh.vertices[i], b.mesh.vertices[i]);
    EXPECT_EQ(a.start, b.start);
    EXPECT_TRUE(a.region.contains(a.start)) << name;
  }
  EXPECT_EQ(builtinWorldNames().size(), 3u);
  try {
    (void)builtinWorld("kitchen");
    FAIL() << "no exception";
  } catch (const ParameterError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("kitchen"), std::string::npos) << m;
    EXPECT_NE(m.find("office, workshop, tiny"), std::string::npos) << m;
  }
}

// ---- mesh files ------------------------------------------------------------------------------------

constexpr const char* kObjBox = R"(# a 2 x 1 x 0.5 box, quads, with a line and a point that must be dropped
v -1 -0.5 0
v 1 -0.5 0
v 1 0.5 0
v -1 0.5 0
v -1 -0.5 0.5
v 1 -0.5 0.5
v 1 0.5 0.5
v -1 0.5 0.5
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
l 1 7
p 3
)";

constexpr const char* kPlyBox = R"(ply
format ascii 1.0
element vertex 8
property float x
property float y
property float z
element face 6
property list uchar int vertex_indices
end_header
0 0 0
3 0 0
3 2 0
0 2 0
0 0 1
3 0 1
3 2 1
0 2 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 1 2 6 5
4 2 3 7 6
4 3 0 4 7
)";

std::string stlTetrahedron() {
  const char* facets[4][3] = {{"0 0 0", "0 3 0", "2 0 0"},
                              {"0 0 0", "2 0 0", "0 0 4"},
                              {"0 0 0", "0 0 4", "0 3 0"},
                              {"2 0 0", "0 3 0", "0 0 4"}};
  std::string s = "solid tet\n";
  for (const auto& f : facets) {
    s += " facet normal 0 0 0\n  outer loop\n";
    for (const char* v : f) s += "   vertex " + std::string(v) + "\n";
    s += "  endloop\n endfacet\n";
  }
  return s + "endsolid tet\n";
}

// A tetrahedron in centimetres, placed twice: by a <translate> and by a <matrix>.
std::string daeTetrahedron(const std::string& up_axis, bool second_node) {
  std::string s = R"(<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset>
    <unit name="centimeter" meter="0.01"/>
    <up_axis>)" + up_axis + R"(</up_axis>
  </asset>
  <library_geometries>
    <geometry id="tet" name="tet">
      <mesh>
        <source id="tet-pos">
          <float_array id="tet-pos-array" count="12">0 0 0 100 0 0 0 200 0 0 0 300</float_array>
          <technique_common>
            <accessor source="#tet-pos-array" count="4" stride="3">
              <param name="X" type="float"/>
              <param name="Y" type="float"/>
              <param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="tet-vtx">
          <input semantic="POSITION" source="#tet-pos"/>
        </vertices>
        <triangles count="4">
          <input semantic="VERTEX" source="#tet-vtx" offset="0"/>
          <p>0 2 1 0 1 3 0 3 2 1 2 3</p>
        </triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene">
      <node id="a" name="a">
        <translate>50 0 0</translate>
        <instance_geometry url="#tet"/>
      </node>)";
  if (second_node) {
    s += R"(
      <node id="b" name="b">
        <matrix>1 0 0 0 0 1 0 0 0 0 1 -100 0 0 0 1</matrix>
        <instance_geometry url="#tet"/>
      </node>)";
  }
  return s + R"(
    </visual_scene>
  </library_visual_scenes>
  <scene>
    <instance_visual_scene url="#scene"/>
  </scene>
</COLLADA>
)";
}

TEST(WorldMeshFile, ObjQuadsTriangulatedLinesDropped) {
  TempDir d;
  test::writeBytes(d.file("box.obj"), kObjBox);
  const TriangleMesh m = loadMesh(d.file("box.obj"));
  EXPECT_EQ(m.size(), 12u);
  expectBox(m.bounds(), Eigen::Vector3d(-1, -0.5, 0), Eigen::Vector3d(1, 0.5, 0.5), 1e-6);
  EXPECT_NEAR(signedVolume(m), 1.0, 1e-6);
}

TEST(WorldMeshFile, Ply) {
  TempDir d;
  test::writeBytes(d.file("box.ply"), kPlyBox);
  const TriangleMesh m = loadMesh(d.file("box.ply"));
  EXPECT_EQ(m.size(), 12u);
  expectBox(m.bounds(), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3, 2, 1), 1e-6);
  EXPECT_NEAR(signedVolume(m), 6.0, 1e-5);
}

TEST(WorldMeshFile, Stl) {
  TempDir d;
  test::writeBytes(d.file("tet.stl"), stlTetrahedron());
  const TriangleMesh m = loadMesh(d.file("tet.stl"));
  EXPECT_EQ(m.size(), 4u);
  expectBox(m.bounds(), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 3, 4), 1e-6);
  EXPECT_NEAR(signedVolume(m), 4.0, 1e-5);
}

TEST(WorldMeshFile, ColladaUnitScaleAndNodeTransforms) {
  TempDir d;
  test::writeBytes(d.file("tet.dae"), daeTetrahedron("Z_UP", true));
  const TriangleMesh m = loadMesh(d.file("tet.dae"));
  EXPECT_EQ(m.size(), 8u);
  // Node a: x + 0.5 m; node b: z - 1 m; the tetrahedron spans 1 x 2 x 3 m.
  expectBox(m.bounds(), Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(1.5, 2, 3), 1e-5);
  EXPECT_NEAR(signedVolume(m), 2.0, 1e-4);
}

TEST(WorldMeshFile, ColladaYUpTurnedToZUp) {
  TempDir d;
  test::writeBytes(d.file("tet.dae"), daeTetrahedron("Y_UP", false));
  const TriangleMesh m = loadMesh(d.file("tet.dae"));
  // The file's +y (2 m) becomes +z, its +z (3 m) becomes -y.
  expectBox(m.bounds(), Eigen::Vector3d(0.5, -3, 0), Eigen::Vector3d(1.5, 0, 2), 1e-5);
  EXPECT_NEAR(signedVolume(m), 1.0, 1e-4);
}

TEST(WorldMeshFile, ErrorsNameTheFile) {
  TempDir d;
  auto expectIoError = [](const std::string& path, const std::string& words) {
    try {
      (void)loadMesh(path);
      ADD_FAILURE() << "no exception for " << path;
    } catch (const IoError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(path), std::string::npos) << m;
      EXPECT_NE(m.find(words), std::string::npos) << m;
    }
  };
  expectIoError(d.file("missing.obj"), "not found");
  test::writeBytes(d.file("lines.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3\n");
  expectIoError(d.file("lines.obj"), "no triangles");
  test::writeBytes(d.file("junk.stl"), "this is not a mesh at all\n");
  expectIoError(d.file("junk.stl"), "");
  test::writeBytes(d.file("bad.dae"), "<COLLADA><broken");
  expectIoError(d.file("bad.dae"), "");
}

// A folder given as a world is an IoError naming it and the world files it (or its worlds/) holds.
TEST(WorldMeshFile, AFolderIsAnErrorListingItsWorldFiles) {
  TempDir d;
  auto message = [](const std::string& path) -> std::string {
    try {
      (void)loadWorld(path);
    } catch (const IoError& e) {
      return e.what();
    }
    ADD_FAILURE() << "no exception for " << path;
    return {};
  };
  std::string m = message(d.path());
  EXPECT_NE(m.find(d.path()), std::string::npos) << m;
  EXPECT_NE(m.find("holds no .world or .sdf file"), std::string::npos) << m;
  std::filesystem::create_directories(d.file("worlds"));
  test::writeBytes(d.file("worlds/house.world"), "<sdf/>");
  test::writeBytes(d.file("b.sdf"), "<sdf/>");
  test::writeBytes(d.file("readme.txt"), "not a world");
  m = message(d.path());
  EXPECT_NE(m.find("is a folder, not a world file; the world files in it: b.sdf, worlds/house.world"),
            std::string::npos)
      << m;
  // As the mission's world (surfront explore --world) too.
  try {
    (void)loadMissionWorld(d.path());
    ADD_FAILURE() << "no exception";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("worlds/house.world"), std::string::npos) << e.what();
  }
}

TEST(WorldMeshFile, LoadWorldFromAMesh) {
  TempDir d;
  test::writeBytes(d.file("box.ply"), kPlyBox);
  const World w = loadWorld(d.file("box.ply"));
  EXPECT_EQ(w.name, "box");
  EXPECT_EQ(w.floor_z, 0.0);
  expectBox(Eigen::AlignedBox3d(Eigen::Vector3d(w.region.min().x(), w.region.min().y(), 0),
                                Eigen::Vector3d(w.region.max().x(), w.region.max().y(), 0)),
            Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3, 2, 0), 1e-6);
  WorldLoadOptions o;
  o.start = WorldStart{0.5, 0.25, 1.0};
  o.floor_z = -1.0;
  const World v = loadWorld(d.file("box.ply"), o);
  EXPECT_EQ(v.start, Eigen::Vector2d(0.5, 0.25));
  EXPECT_EQ(v.start_yaw, 1.0);
  EXPECT_EQ(v.floor_z, -1.0);
}

// ---- SDF -------------------------------------------------------------------------------------------

// A models folder with model://widget: a box whose own pose the include overrides, and an OBJ mesh
// through a model:// URI.
void writeWidgetModel(const fs::path& models) {
  fs::create_directories(models / "widget" / "meshes");
  test::writeBytes((models / "widget" / "model.config").string(), R"(<?xml version="1.0"?>
<model><name>Widget</name>
  <sdf version="1.4">old.sdf</sdf>
  <sdf version="1.6">model.sdf</sdf>
</model>)");
  test::writeBytes((models / "widget" / "old.sdf").string(), "<sdf version='1.4'><model name='old'><link name='l'>"
                   "<collision name='c'><geometry><box><size>50 50 50</size></box></geometry></collision>"
                   "</link></model></sdf>");
  test::writeBytes((models / "widget" / "model.sdf").string(), R"(<?xml version="1.0"?>
<sdf version="1.6">
  <model name="widget">
    <pose>100 100 100 0 0 0</pose>
    <link name="body">
      <pose>0 0 0.5 0 0 0</pose>
      <collision name="c">
        <geometry><box><size>1 1 1</size></box></geometry>
      </collision>
      <visual name="v">
        <geometry><box><size>9 9 9</size></box></geometry>
      </visual>
    </link>
    <link name="knob">
      <visual name="v">
        <pose>0 0 1 0 0 0</pose>
        <geometry><mesh><uri>model://widget/meshes/knob.obj</uri></mesh></geometry>
      </visual>
    </link>
  </model>
</sdf>)");
  // A 0.2 m cube [0, 0.2]^3.
  test::writeBytes((models / "widget" / "meshes" / "knob.obj").string(),
                   "v 0 0 0\nv 0.2 0 0\nv 0.2 0.2 0\nv 0 0.2 0\nv 0 0 0.2\nv 0.2 0 0.2\nv 0.2 0.2 0.2\nv 0 0.2 0.2\n"
                   "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n");
}

constexpr const char* kHandWorld = R"(<?xml version="1.0"?>
<sdf version="1.6">
  <world name="hand_made">
    <include><uri>https://fuel.gazebosim.org/1.0/OpenRobotics/models/Sun</uri></include>
    <include><uri>model://ground_plane</uri></include>
    <light name="l" type="point"><pose>0 0 30 0 0 0</pose></light>
    <!-- a 2 x 1 x 1 box turned by 90 degrees: 1 along x, 2 along y -->
    <model name="turned_box">
      <static>true</static>
      <pose>1 0 0 0 0 1.5707963267948966</pose>
      <link name="l">
        <pose>0 0 0.5 0 0 0</pose>
        <collision name="c"><geometry><box><size>2 1 1</size></box></geometry></collision>
      </link>
    </model>
    <!-- a cylinder rolled onto its side (axis along y), pose in degrees -->
    <model name="rolled_cylinder">
      <pose degrees="true">5 0 0.5 90 0 0</pose>
      <link name="l">
        <visual name="v"><geometry><cylinder><radius>0.5</radius><length>2</length></cylinder></geometry></visual>
      </link>
    </model>
    <!-- nested models: the inner pose is relative to the outer model, which is turned -->
    <model name="outer">
      <pose>0 4 0 0 0 3.141592653589793</pose>
      <model name="inner">
        <pose>0 -1 0.25 0 0 0</pose>
        <link name="l">
          <collision name="c"><geometry><sphere><radius>0.25</radius></sphere></geometry></collision>
        </link>
      </model>
    </model>
    <!-- a mesh through a relative URI, scaled by 2 and lifted by its link -->
    <model name="meshed">
      <pose>-10 0 0 0 0 0</pose>
      <link name="l">
        <pose>0 0 0.0 0 0 0</pose>
        <collision name="c">
          <geometry><mesh><uri>meshes/unit.obj</uri><scale>2 2 2</scale></mesh></geometry>
        </collision>
      </link>
    </model>
    <model name="holder">
      <pose>0 -6 0 0 0 0</pose>
      <include>
        <uri>model://widget</uri>
        <pose>0 0 0 0 0 0</pose>
      </include>
    </model>
  </world>
</sdf>
)";

// Builds dir/worlds/<name>.world, dir/worlds/meshes/unit.obj and dir/models/widget.
std::string writeHandWorld(const TempDir& d, const std::string& xml, const std::string& name = "hand") {
  const fs::path root(d.path());
  fs::create_directories(root / "worlds" / "meshes");
  writeWidgetModel(root / "models");
  test::writeBytes((root / "worlds" / "meshes" / "unit.obj").string(),
                   "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                   "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n");
  const std::string path = (root / "worlds" / (name + ".world")).string();
  test::writeBytes(path, xml);
  return path;
}

TEST(SdfWorld, HandMadeWorldExactExtents) {
  TempDir d;
  const World w = loadWorld(writeHandWorld(d, kHandWorld));
  EXPECT_EQ(w.name, "hand_made");
  // The mesh: x -10..-8, y 0..2, z 0..2; the cylinder: x 4.5..5.5; the widget down to y -6.5.
  expectBox(w.bounds(), Eigen::Vector3d(-10, -6.5, 0), Eigen::Vector3d(5.5, 5.25, 2), 1e-5, "hand-made world");
  const std::size_t expected = 12 + 4 * 32 + 2 * 32 * 15 + 12 + 12 + 12;
  EXPECT_EQ(w.mesh.size(), expected);
  EXPECT_NEAR(w.floor_z, 0.0, 1e-6);
  expectStartClear(w, 0.4);
}

// Each part alone, by loading the world with one model: the poses compose as SDF says.
TEST(SdfWorld, PosesComposeParentToChild) {
  TempDir d;
  const std::string dir = (fs::path(d.path()) / "worlds").string();
  writeHandWorld(d, kHandWorld);
  auto only = [&](const std::string& model_xml) {
    WorldLoadOptions o;
    o.models_paths = {(fs::path(d.path()) / "models").string()};
    return loadSdfWorldFromString("<sdf version='1.6'><world name='w'>" + model_xml + "</world></sdf>", dir, o)
        .bounds();
  };
  const std::string hand(kHandWorld);
  auto model = [&](const std::string& name) {
    const auto a = hand.find("<model name=\"" + name + "\"");
    std::size_t depth = 0, p = a;
    while (true) {  // the matching </model>
      const auto open = hand.find("<model", p + 1), close = hand.find("</model>", p + 1);
      if (open < close) {
        ++depth, p = open;
      } else if (depth > 0) {
        --depth, p = close;
      } else {
        return hand.substr(a, close + 8 - a);
      }
    }
  };
  expectBox(only(model("turned_box")), Eigen::Vector3d(0.5, -1, 0), Eigen::Vector3d(1.5, 1, 1), 1e-5, "turned");
  expectBox(only(model("rolled_cylinder")), Eigen::Vector3d(4.5, -1, 0), Eigen::Vector3d(5.5, 1, 1), 1e-5,
            "rolled");
  expectBox(only(model("outer")), Eigen::Vector3d(-0.25, 4.75, 0), Eigen::Vector3d(0.25, 5.25, 0.5), 1e-5,
            "nested");
  expectBox(only(model("meshed")), Eigen::Vector3d(-10, 0, 0), Eigen::Vector3d(-8, 2, 2), 1e-5, "mesh");
  // The include's pose replaces the widget's own (100, 100, 100); the body's collision box is used,
  // not its 9 m visual; the knob has only a visual.
  expectBox(only(model("holder")), Eigen::Vector3d(-0.5, -6.5, 0), Eigen::Vector3d(0.5, -5.5, 1.2), 1e-5,
            "include");
  // Visual shapes when asked for: the body's 9 m box.
  {
    WorldLoadOptions o;
    o.models_paths = {(fs::path(d.path()) / "models").string()};
    o.prefer_visual = true;
    const World v = loadSdfWorldFromString("<sdf version='1.6'><world name='w'>" + model("holder") + "</world></sdf>",
                                           dir, o);
    expectBox(v.bounds(), Eigen::Vector3d(-4.5, -10.5, -4), Eigen::Vector3d(4.5, -1.5, 5), 1e-5, "visual");
  }
  // Without a pose in the include, the model's own pose counts.
  expectBox(only("<include><uri>model://widget</uri></include>"), Eigen::Vector3d(99.5, 99.5, 100),
            Eigen::Vector3d(100.5, 100.5, 101.2), 1e-4, "include without pose");
  // Pitch then yaw: R = Rz(yaw) Ry(pitch) Rx(roll). A 2 x 0.2 x 0.2 bar along x pitched by 90 degrees
  // stands along z; a yaw on top of it leaves it standing.
  expectBox(only("<model name='bar'><pose>0 0 1 0 1.5707963267948966 0.5</pose><link name='l'><collision name='c'>"
                 "<geometry><box><size>2 0.2 0.2</size></box></geometry></collision></link></model>"),
            Eigen::Vector3d(-0.1 * (std::cos(0.5) + std::sin(0.5)), -0.1 * (std::cos(0.5) + std::sin(0.5)), 0),
            Eigen::Vector3d(0.1 * (std::cos(0.5) + std::sin(0.5)), 0.1 * (std::cos(0.5) + std::sin(0.5)), 2), 1e-5,
            "rpy");
  // A quaternion pose: 90 degrees about z.
  expectBox(only("<model name='q'><pose rotation_format='quat_xyzw'>0 0 0 0 0 0.7071067811865476 "
                 "0.7071067811865476</pose><link name='l'><collision name='c'><geometry><box><size>2 1 1</size>"
                 "</box></geometry></collision></link></model>"),
            Eigen::Vector3d(-0.5, -1, -0.5), Eigen::Vector3d(0.5, 1, 0.5), 1e-5, "quaternion");
}

TEST(SdfWorld, GroundPlaneSkippedOrClipped) {
  TempDir d;
  const std::string dir = (fs::path(d.path())).string();
  const std::string xml =
      "<sdf version='1.6'><world name='w'>"
      "<include><uri>https://fuel.gazebosim.org/1.0/OpenRobotics/models/Ground Plane</uri></include>"
      "<model name='ground_plane'><static>true</static><link name='l'><collision name='c'><geometry>"
      "<plane><normal>0 0 1</normal><size>100 100</size></plane></geometry></collision></link></model>"
      "<model name='b'><pose>2 3 0.5 0 0 0</pose><link name='l'><collision name='c'><geometry><box>"
      "<size>1 1 1</size></box></geometry></collision></link></model></world></sdf>";
  const World skipped = loadSdfWorldFromString(xml, dir);
  EXPECT_EQ(skipped.mesh.size(), 12u);
  expectBox(skipped.bounds(), Eigen::Vector3d(1.5, 2.5, 0), Eigen::Vector3d(2.5, 3.5, 1), 1e-6, "skipped");
  WorldLoadOptions o;
  o.skip_ground_plane = false;
  const World kept = loadSdfWorldFromString(xml, dir, o);
  EXPECT_EQ(kept.mesh.size(), 36u);
  // Two slabs under z = 0, clipped to the box grown by 1 m; the region stays the box's footprint.
  expectBox(kept.bounds(), Eigen::Vector3d(0.5, 1.5, -0.02), Eigen::Vector3d(3.5, 4.5, 1), 1e-6, "kept");
  EXPECT_NEAR(kept.region.min().x(), 1.5, 1e-6);
  EXPECT_NEAR(kept.region.max().y(), 3.5, 1e-6);
  EXPECT_NEAR(kept.floor_z, 0.0, 1e-6);
}

TEST(SdfWorld, FloorSlabAndStartSearch) {
  // A 6 x 6 m floor slab with its top at 0.1 m and a pillar on the centre: the floor is the slab's top
  // and the start moves off the pillar.
  const std::string xml =
      "<sdf version='1.6'><world name='w'>"
      "<model name='floor'><pose>0 0 0 0 0 0</pose><link name='l'><collision name='c'><geometry><box>"
      "<size>6 6 0.2</size></box></geometry></collision></link></model>"
      "<model name='pillar'><pose>0 0 1 0 0 0</pose><link name='l'><collision name='c'><geometry><box>"
      "<size>1 1 2</size></box></geometry></collision></link></model></world></sdf>";
  const World w = loadSdfWorldFromString(xml, "/nonexistent");
  EXPECT_NEAR(w.floor_z, 0.1, 1e-6);
  EXPECT_TRUE(hasClearance(w.mesh, w.start, 0.4, w.floor_z + 0.05, w.floor_z + 1.5));
  EXPECT_NEAR(w.start.norm(), 0.9, 0.11);
}

void expectSdfError(const std::string& path, const std::vector<std::string>& words) {
  try {
    (void)loadWorld(path);
    ADD_FAILURE() << "no exception for " << path;
  } catch (const IoError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(fs::path(path).filename().string()), std::string::npos) << m;
    for (const std::string& w : words) EXPECT_NE(m.find(w), std::string::npos) << "'" << w << "' not in: " << m;
  }
}

std::string oneShape(const std::string& geometry) {
  return "<?xml version='1.0'?>\n<sdf version='1.6'><world name='w'>\n<model name='m'><link name='l'>\n"
         "<collision name='c'>\n<geometry>" + geometry + "</geometry></collision></link></model></world></sdf>\n";
}

TEST(SdfWorld, ErrorsNameFileAndElement) {
  TempDir d;
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'><model name='m'>", "bad_xml"),
                 {"bad XML"});
  expectSdfError(writeHandWorld(d, "<world/>", "not_sdf"), {"not an SDF file"});
  expectSdfError(writeHandWorld(d, oneShape("<mesh><uri>meshes/missing.obj</uri></mesh>"), "missing_mesh"),
                 {"<mesh> at line 5", "meshes/missing.obj", "file not found"});
  expectSdfError(writeHandWorld(d, oneShape("<mesh><uri>model://widget/meshes/nope.dae</uri></mesh>"), "missing_model_mesh"),
                 {"<mesh>", "model://widget/meshes/nope.dae", "file not found", "models paths"});
  expectSdfError(writeHandWorld(d, oneShape("<torus><radius>1</radius></torus>"), "unknown_geometry"),
                 {"<torus> at line 5", "unknown geometry"});
  expectSdfError(writeHandWorld(d, oneShape("<heightmap/>"), "heightmap"), {"<heightmap>", "unsupported geometry"});
  expectSdfError(writeHandWorld(d, oneShape("<box><size>1 x 1</size></box>"), "bad_number"),
                 {"<size> at line 5", "1 x 1"});
  expectSdfError(writeHandWorld(d, oneShape("<box><size>1 1</size></box>"), "short_size"),
                 {"<size>", "expected 3 numbers"});
  expectSdfError(writeHandWorld(d, oneShape("<sphere><radius>-1</radius></sphere>"), "negative"),
                 {"<radius>", "positive"});
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'><include><uri>model://nosuch</uri>"
                                   "</include></world></sdf>", "unresolved_include"),
                 {"<include> at line 1", "model://nosuch", "model not found"});
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'><include><uri>https://fuel.gazebosim.org/"
                                   "1.0/x/models/Robot Arm</uri></include></world></sdf>", "fuel"),
                 {"<include>", "Robot Arm", "not found"});
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'><model name='m'><link name='l'>"
                                   "<collision name='c'/></link></model></world></sdf>", "no_geometry"),
                 {"<collision 'c'>", "no <geometry>"});
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'/></sdf>", "empty"), {"no geometry"});
  expectSdfError((fs::path(d.path()) / "worlds" / "absent.world").string(), {"not found"});

  // A model that includes itself.
  const fs::path loop = fs::path(d.path()) / "models" / "loop";
  fs::create_directories(loop);
  test::writeBytes((loop / "model.sdf").string(),
                   "<sdf version='1.6'><model name='loop'><include><uri>model://loop</uri></include></model></sdf>");
  expectSdfError(writeHandWorld(d, "<sdf version='1.6'><world name='w'><include><uri>model://loop</uri>"
                                   "</include></world></sdf>", "cycle"),
                 {"include cycle", "cycle.world", "loop/model.sdf"});
}

// ---- the real worlds -------------------------------------------------------------------------------

World loadTimed(const std::string& path, const std::string& label) {
  const auto t0 = std::chrono::steady_clock::now();
  World w = loadWorld(path);
  const double ms = msSince(t0);
  const Eigen::Vector3d s = w.bounds().sizes();
  std::cout << label << ": " << s.x() << " x " << s.y() << " x " << s.z() << " m, bounds (" << w.bounds().min().transpose()
            << ") .. (" << w.bounds().max().transpose() << "), " << w.mesh.size() << " triangles, floor_z "
            << w.floor_z << ", start (" << w.start.transpose() << "), " << ms << " ms\n";
  return w;
}

TEST(SdfWorld, RealTurtlebot3House) {
  SURFRONT_DATA_OR_SKIP(path, "worlds/turtlebot3_house/worlds/turtlebot3_house.world");
  const World w = loadTimed(path, "turtlebot3_house");
  const Eigen::Vector3d s = w.bounds().sizes();
  EXPECT_NEAR(s.x(), 15.2, 0.3);
  EXPECT_NEAR(s.y(), 10.7, 0.3);
  EXPECT_NEAR(s.z(), 2.5, 0.1);
  EXPECT_NEAR(w.floor_z, 0.0, 0.05);
  expectStartClear(w, 0.4, 1.5);
}

TEST(SdfWorld, RealSmallWarehouse) {
  for (const std::string name : {"small_warehouse", "no_roof_small_warehouse"}) {
    SURFRONT_DATA_OR_SKIP(path, "worlds/aws_small_warehouse/worlds/" + name + ".world");
    const World w = loadTimed(path, name);
    const Eigen::Vector3d s = w.bounds().sizes();
    EXPECT_NEAR(s.x(), 14.0, 0.3) << name;
    EXPECT_NEAR(s.y(), 21.0, 0.3) << name;
    // Walls of about 9 m (the roof and the ceiling lamps end near 10 m).
    EXPECT_GT(w.bounds().max().z(), 9.0) << name;
    EXPECT_LT(w.bounds().max().z(), 10.5) << name;
    EXPECT_TRUE(hasClearance(w.mesh, w.start, 0.4, w.floor_z + 0.05, w.floor_z + 1.5)) << name;
  }
}

}  // namespace
}  // namespace surfront
