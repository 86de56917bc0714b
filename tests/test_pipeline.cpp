// The whole surface frontier pipeline end to end on scenes with known answers, its parameters, its
// outputs (JSON, PLY), and the real maps.
#include <cmath>
#include <optional>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "surface_scenes.h"
#include <surfront/core/error.h>
#include <surfront/io/frontier_writers.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

FrontierResult runPipeline(const VoxelStore& s, const PipelineParams& p = {}) { return Pipeline(p).run(s); }

bool hasUnknownFaceNeighbour(const VoxelStore& s, const Index3& v) {
  for (int i = 0; i < 6; ++i) {
    const auto& o = kNeighborOffsets[i];
    if (s.state(v + Index3(o[0], o[1], o[2])) == VoxelState::kUnknown) return true;
  }
  return false;
}

void expectInvariants(const VoxelStore& s, const FrontierResult& r) {
  for (const Index3& v : r.frontier.voxels) {
    ASSERT_EQ(s.state(v), VoxelState::kOccupied);
    ASSERT_TRUE(hasUnknownFaceNeighbour(s, v));
  }
  for (std::size_t i = 0; i < r.normals.normals.size(); ++i) {
    if (r.normals.valid[i]) {
      ASSERT_NEAR(r.normals.normals[i].norm(), 1.0f, 1e-4f);
    }
  }
  for (const Representative& rep : r.representatives) {
    ASSERT_NEAR(rep.s.norm(), 1.0, 1e-6);
    ASSERT_NEAR(rep.n.norm(), 1.0, 1e-6);
    ASSERT_NEAR(rep.f_grad.norm(), 1.0, 1e-6);
    ASSERT_NEAR(rep.s.dot(rep.n), 0.0, 1e-6);
    ASSERT_NEAR(rep.s.dot(rep.f_grad), 0.0, 1e-6);
    ASSERT_LE(rep.length, 0.5 + 1e-9);
  }
  ASSERT_EQ(r.stages.size(), 7u);
  const char* names[] = {"normals", "edges", "boundary", "thinning", "contours", "segmentation", "representatives"};
  for (int i = 0; i < 7; ++i) EXPECT_EQ(r.stages[i].name, names[i]);
  EXPECT_EQ(r.stages[2].count, r.frontier.voxels.size());
  EXPECT_EQ(r.stages[6].count, r.representatives.size());
}

TEST(Pipeline, HalfUnknownFloorGivesOneRimContourWithRepresentatives) {
  for (int thickness : {1, 3}) {
    SCOPED_TRACE(thickness);
    const VoxelStore s = test::floorScene(thickness);
    const FrontierResult r = runPipeline(s);
    expectInvariants(s, r);
    for (const Index3& v : r.frontier.voxels) EXPECT_EQ(v.x(), test::kRimX);
    ASSERT_EQ(r.contours.size(), 1u);
    ASSERT_FALSE(r.representatives.empty());
    const double rim_m = (test::kFloorY + 1) * test::kSceneRes;
    EXPECT_GE(r.representatives.size(), static_cast<std::size_t>(std::floor(r.contours[0].length_m / 0.5)));
    double sum = 0;
    for (const Representative& rep : r.representatives) {
      sum += rep.length;
      if (thickness == 1) {
        EXPECT_GT(rep.s.x(), 0.9) << "s points into the unknown half (+x)";
        EXPECT_GT(rep.n.z(), 0.9) << "n points up";
        EXPECT_TRUE(rep.is_floor);
      } else {
        // The thick slab's rim is its side face: thinning keeps its middle row, whose normal faces the
        // unknown half (+x), so s is vertical. It must never point back into the mapped half.
        EXPECT_GE(rep.s.x(), -1e-6);
        EXPECT_GT(rep.n.x(), 0.9);
      }
    }
    EXPECT_NEAR(sum, r.contours[0].length_m, 1e-6);
    EXPECT_GT(r.contours[0].length_m, 0.6 * rim_m);
  }
}

TEST(Pipeline, ClosedRoomHasNoFrontier) {
  for (int thickness : {1, 3}) {
    SCOPED_TRACE(thickness);
    const VoxelStore s = test::roomScene(thickness);
    const FrontierResult r = runPipeline(s);
    EXPECT_TRUE(r.frontier.voxels.empty());
    EXPECT_TRUE(r.representatives.empty());
  }
}

TEST(Pipeline, WallOnFloorSplitsIntoWallAndFloorSegments) {
  const VoxelStore s = test::wallOnFloorScene();
  const FrontierResult r = runPipeline(s);
  expectInvariants(s, r);
  bool wall = false, floor = false;
  for (const Representative& rep : r.representatives) {
    if (rep.is_floor) floor = true;
    if (std::abs(rep.n.z()) < 0.5) wall = true;
  }
  EXPECT_TRUE(wall);
  EXPECT_TRUE(floor);
  EXPECT_GE(r.segments.size(), 2u);
}

TEST(Pipeline, IdenticalForOneAndTwoThreads) {
  const VoxelStore s = test::wallOnFloorScene();
  std::optional<FrontierResult> a, b;
  tbb::task_arena(1).execute([&] { a.emplace(runPipeline(s)); });
  tbb::task_arena(2).execute([&] { b.emplace(runPipeline(s)); });
  PipelineParams p;
  auto strip = [](nlohmann::json j) {
    j.erase("stages");
    j.erase("total_ms");
    return j;
  };
  EXPECT_EQ(strip(frontierResultJson(*a, s, p)), strip(frontierResultJson(*b, s, p)));
}

TEST(PipelineParams, SetChecksNameValueAndRange) {
  PipelineParams p;
  setPipelineParam(p, "edges.kappa=0.4");
  EXPECT_DOUBLE_EQ(p.edges.kappa, 0.4);
  setPipelineParam(p, "normals.radius_vox=2");
  EXPECT_EQ(p.normals.radius_vox, 2);
  setPipelineParam(p, "thinning.remove_stacked=false");
  EXPECT_FALSE(p.thinning.remove_stacked);
  auto expectError = [&](const std::string& a, const std::string& names) {
    try {
      setPipelineParam(p, a);
      FAIL() << a;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
    }
  };
  expectError("edges.kappa=1.5", "edges.kappa");
  expectError("edges.kappa=-1", "edges.kappa");
  expectError("edges.kappa=abc", "edges.kappa");
  expectError("edges.kappa=nan", "edges.kappa");
  expectError("normals.radius_vox=1.5", "normals.radius_vox");
  expectError("normals.radius_vox=7", "normals.radius_vox");
  expectError("boundary.d_thickness_m=0", "boundary.d_thickness_m");
  expectError("representatives.interval_m=-0.5", "representatives.interval_m");
  expectError("no.such=1", "no.such");
  expectError("kappa", "name=value");
  // The message reads like --list-params: no "1" unit after a dimensionless value, the same range.
  expectError("edges.kappa=2", "edges.kappa: 2 is out of range [1e-09, 1]");
  expectError("boundary.d_thickness_m=0", "boundary.d_thickness_m: 0 m is out of range");
  // Out-of-range values set directly in the struct are refused by the Pipeline, not clamped.
  PipelineParams bad;
  bad.edges.kappa = 2.0;
  EXPECT_THROW(Pipeline{bad}, ParameterError);
  for (const ParamInfo& info : pipelineParamInfo()) {
    EXPECT_FALSE(info.reason.empty()) << info.name;
    EXPECT_FALSE(info.unit.empty()) << info.name;
    const double def = info.get(PipelineParams{});
    EXPECT_GE(def, info.min) << info.name;
    EXPECT_LE(def, info.max) << info.name;
  }
}

TEST(FrontierWriters, JsonSchemaAndPly) {
  const VoxelStore s = test::floorScene(1);
  const FrontierResult r = runPipeline(s);
  const nlohmann::json j = frontierResultJson(r, s, PipelineParams{});
  for (const char* key : {"representatives", "contours", "segments", "stages", "total_ms", "counts", "params"})
    EXPECT_TRUE(j.contains(key)) << key;
  ASSERT_FALSE(j["representatives"].empty());
  const auto& rep = j["representatives"][0];
  for (const char* key : {"id", "p", "length", "parent_length", "corner_1", "corner_2", "parent_corner_1",
                          "parent_corner_2", "f_grad", "n", "s", "is_floor"}) {
    EXPECT_TRUE(rep.contains(key)) << key;
  }
  EXPECT_EQ(rep["p"].size(), 3u);
  EXPECT_EQ(j["stages"].size(), 7u);
  const std::string ply = encodeFrontierPly(r, s);
  const std::size_t end = ply.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  const std::size_t nv = r.normals.voxels.size() + 2 * r.representatives.size();
  EXPECT_NE(ply.find("element vertex " + std::to_string(nv) + "\n"), std::string::npos);
  EXPECT_EQ(ply.size() - end - 11, nv * 15 + r.representatives.size() * 11);
}

class RealMapPipeline : public ::testing::TestWithParam<std::string> {};

TEST_P(RealMapPipeline, RunsAndKeepsInvariants) {
  SURFRONT_SKIP_UNSELECTED_MAP(GetParam());
  SURFRONT_DATA_OR_SKIP(path, "maps/" + GetParam());
  const LoadedMap m = loadMap(path);
  const FrontierResult r = runPipeline(m.store);
  expectInvariants(m.store, r);
  EXPECT_FALSE(r.frontier.voxels.empty());
  EXPECT_FALSE(r.contours.empty());
  EXPECT_FALSE(r.representatives.empty());
}

INSTANTIATE_TEST_SUITE_P(Maps, RealMapPipeline, ::testing::ValuesIn(test::realMapNames()),
                         [](const auto& info) { return info.param.substr(0, info.param.find('.')); });

}  // namespace
}  // namespace surfront
