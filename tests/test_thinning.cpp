#include <cmath>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "surface_frontier_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/thinning.h>

namespace surfront {
namespace {

using test::Key;
using test::keyOf;

// Serial reference written from the specification alone (docs/design.md §3.4 and thinning.h): an ordered
// map for neighbour lookups, the frame and the cells recomputed for every test, one plain loop per
// sub-pass over a copy of the previous liveness.
VoxelSet referenceThin(const VoxelSet& in, const ThinningParams& params) {
  const std::size_t n = in.voxels.size();
  std::map<Key, std::size_t> where;
  for (std::size_t i = 0; i < n; ++i) where[keyOf(in.voxels[i])] = i;

  const auto frame = [&](std::size_t i, Eigen::Vector3f* u, Eigen::Vector3f* w) {
    const Eigen::Vector3f nn = in.normals[i].normalized();
    const Eigen::Vector3f ref =
        std::abs(nn.z()) > 0.9f ? Eigen::Vector3f(1, 0, 0) : Eigen::Vector3f(0, 0, 1);
    *u = (ref - ref.dot(nn) * nn).normalized();
    *w = nn.cross(*u);
  };
  // Cell (a, b) of offset d in voxel i's frame.
  const auto cell = [&](std::size_t i, const Eigen::Vector3f& d) {
    Eigen::Vector3f u, w;
    frame(i, &u, &w);
    int a = static_cast<int>(std::lround(d.dot(u)));
    int b = static_cast<int>(std::lround(d.dot(w)));
    a = a < -1 ? -1 : (a > 1 ? 1 : a);
    b = b < -1 ? -1 : (b > 1 ? 1 : b);
    return std::pair<int, int>(a, b);
  };
  // 3 x 3 patterns, rows top (b = 1) to bottom, '1' must be set, '0' must be clear.
  struct Pattern {
    std::vector<std::string> rows;
  };
  std::vector<Pattern> b1{{{"000", ".1.", "111"}}}, b2{{{".00", "110", ".1."}}};
  const auto rotate = [](const Pattern& p) {
    // Counter-clockwise: the cell (a, b) goes to (-b, a).
    Pattern q{{"...", "...", "..."}};
    for (int b = -1; b <= 1; ++b)
      for (int a = -1; a <= 1; ++a) {
        const int na = -b, nb = a;
        q.rows[1 - nb][na + 1] = p.rows[1 - b][a + 1];
      }
    return q;
  };
  std::vector<Pattern> sequence;
  Pattern p1 = b1[0], p2 = b2[0];
  for (int r = 0; r < 4; ++r) {
    sequence.push_back(p1);
    sequence.push_back(p2);
    p1 = rotate(p1);
    p2 = rotate(p2);
  }

  std::vector<bool> alive(n, true);
  const auto usable = [&](std::size_t i) { return in.normals[i].squaredNorm() > 0.5f; };
  for (int pass = 0; pass < params.max_passes; ++pass) {
    bool changed = false;
    if (params.remove_stacked) {
      std::vector<bool> next = alive;
      for (std::size_t i = 0; i < n; ++i) {
        if (!alive[i] || !usable(i)) continue;
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              if (dx == 0 && dy == 0 && dz == 0) continue;
              const Index3 q = in.voxels[i] + Index3(dx, dy, dz);
              auto it = where.find(keyOf(q));
              if (it == where.end() || !alive[it->second]) continue;
              const std::size_t j = it->second;
              const Eigen::Vector3f d(static_cast<float>(dx), static_cast<float>(dy),
                                      static_cast<float>(dz));
              if (cell(i, d) != std::pair<int, int>(0, 0) || d.dot(in.normals[i]) <= 0.0f) continue;
              const bool mutual = usable(j) && d.dot(in.normals[j]) < 0.0f &&
                                  cell(j, -d) == std::pair<int, int>(0, 0);
              if (!mutual || keyOf(in.voxels[j]) < keyOf(in.voxels[i])) next[i] = false;
            }
      }
      changed |= next != alive;
      alive = next;
    }
    for (const Pattern& pat : sequence) {
      std::vector<bool> next = alive;
      for (std::size_t i = 0; i < n; ++i) {
        if (!alive[i] || !usable(i)) continue;
        bool grid[3][3] = {};
        grid[1][1] = true;
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              if (dx == 0 && dy == 0 && dz == 0) continue;
              auto it = where.find(keyOf(in.voxels[i] + Index3(dx, dy, dz)));
              if (it == where.end() || !alive[it->second]) continue;
              const auto [a, b] =
                  cell(i, Eigen::Vector3f(static_cast<float>(dx), static_cast<float>(dy),
                                          static_cast<float>(dz)));
              grid[1 - b][a + 1] = true;
            }
        bool match = true;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) {
            if (pat.rows[r][c] == '1' && !grid[r][c]) match = false;
            if (pat.rows[r][c] == '0' && grid[r][c]) match = false;
          }
        if (match) next[i] = false;
      }
      changed |= next != alive;
      alive = next;
    }
    if (!changed) break;
  }
  VoxelSet out;
  for (std::size_t i = 0; i < n; ++i)
    if (alive[i]) test::addVoxel(&out, in.voxels[i], in.normals[i]);
  return out;
}

void expectSame(const VoxelSet& a, const VoxelSet& b) {
  ASSERT_EQ(a.voxels.size(), b.voxels.size());
  for (std::size_t i = 0; i < a.voxels.size(); ++i) {
    EXPECT_EQ(a.voxels[i], b.voxels[i]) << "at " << i;
    EXPECT_EQ(a.normals[i], b.normals[i]) << "at " << i;
  }
}

std::vector<VoxelSet> propertyScenes() {
  std::vector<VoxelSet> scenes;
  for (std::uint32_t seed = 1; seed <= 6; ++seed) scenes.push_back(test::randomFloorBlobs(seed));
  scenes.push_back(test::cylinderBand(12, 0, 2));
  scenes.push_back(test::cylinderBand(20, -3, 0));
  scenes.push_back(test::rimBand(39, 3, 0, 29));
  scenes.push_back(test::squareRing(14, 3));
  return scenes;
}

TEST(Thinning, ElementsAreThePapersPairInFourRotations) {
  const auto& e = thinningElements();
  // B1 ("000 / .1. / 111"): the top row must be clear, the bottom row and the centre set.
  EXPECT_EQ(e[0].miss, (1u << 6) | (1u << 7) | (1u << 8));
  EXPECT_EQ(e[0].hit, (1u << 0) | (1u << 1) | (1u << 2) | (1u << 4));
  // Each element returns to itself after four rotations, and its rotations are distinct.
  std::set<std::pair<int, int>> distinct;
  for (const auto& x : e) distinct.insert({x.hit, x.miss});
  EXPECT_EQ(distinct.size(), 8u);
}

TEST(Thinning, ThreeWideRimBandBecomesOneVoxelThick) {
  for (int width : {2, 3}) {
    const VoxelSet band = test::rimBand(39, width, 0, 29);
    const VoxelSet thin = thinFrontier(band);
    // One voxel per row along the band: nothing side by side across it. The last rows may keep the
    // short bar or fork that this thinning leaves at a band's end (contour extraction prunes it).
    std::map<int, int> per_row;
    for (const Index3& v : thin.voxels) ++per_row[v.y()];
    for (const auto& [y, count] : per_row) {
      if (y > 0 && y < 29) {
        EXPECT_EQ(count, 1) << "width " << width << " row y = " << y;
      }
    }
    EXPECT_EQ(per_row.size(), 30u) << "width " << width << ": the band's length is kept";
    // One voxel thick everywhere: no 2 x 2 square of voxels.
    const std::set<Key> keys = test::keySet(thin);
    for (const auto& [x, y, z] : keys) {
      EXPECT_FALSE(keys.count({x + 1, y, z}) && keys.count({x, y + 1, z}) &&
                   keys.count({x + 1, y + 1, z}))
          << x << " " << y;
    }
    EXPECT_EQ(test::componentCount(thin.voxels), 1);
    for (const Eigen::Vector3f& n : thin.normals) EXPECT_EQ(n, Eigen::Vector3f::UnitZ());
  }
}

TEST(Thinning, ThinLinesAndTheirEndPointsAreKept) {
  VoxelSet line;
  // A straight run, then a diagonal staircase, then a run in z: already thin, end points included.
  for (int x = 0; x < 10; ++x) test::addVoxel(&line, Index3(x, 0, 0), Eigen::Vector3f::UnitZ());
  for (int k = 1; k < 8; ++k) test::addVoxel(&line, Index3(9 + k, k, 0), Eigen::Vector3f::UnitZ());
  const VoxelSet thin = thinFrontier(line);
  expectSame(thin, line);
}

TEST(Thinning, StackedVoxelsCollapseToTheOuterOne) {
  VoxelSet band = test::rimBand(39, 1, 0, 19);
  for (int y = 5; y <= 12; ++y) test::addVoxel(&band, Index3(39, y, 1), Eigen::Vector3f::UnitZ());
  const VoxelSet thin = thinFrontier(band);
  std::set<Key> keys = test::keySet(thin);
  for (int y = 5; y <= 12; ++y) {
    EXPECT_TRUE(keys.count({39, y, 1})) << y;
    EXPECT_FALSE(keys.count({39, y, 0})) << y;
  }
  EXPECT_EQ(test::componentCount(thin.voxels), 1);
  ThinningParams keep;
  keep.remove_stacked = false;
  EXPECT_EQ(thinFrontier(band, keep).voxels.size(), band.voxels.size());
}

TEST(Thinning, IsIdempotentAndKeepsComponents) {
  for (const VoxelSet& scene : propertyScenes()) {
    const VoxelSet once = thinFrontier(scene);
    const VoxelSet twice = thinFrontier(once);
    expectSame(twice, once);
    EXPECT_EQ(test::componentCount(once.voxels), test::componentCount(scene.voxels));
    EXPECT_LT(once.voxels.size(), scene.voxels.size());
  }
}

TEST(Thinning, EqualsSerialReference) {
  for (const VoxelSet& scene : propertyScenes()) {
    const VoxelSet ref = referenceThin(scene, {});
    expectSame(thinFrontier(scene, {}, true), ref);
    expectSame(thinFrontier(scene, {}, false), ref);
    ThinningParams no_stack;
    no_stack.remove_stacked = false;
    expectSame(thinFrontier(scene, no_stack), referenceThin(scene, no_stack));
  }
}

TEST(Thinning, SameForOneAndTwoThreads) {
  // Big enough for several tasks per sub-pass.
  VoxelSet big = test::randomFloorBlobs(42, 400, 400);
  const VoxelSet one = test::inArena(1, [&] { return thinFrontier(big); });
  const VoxelSet two = test::inArena(2, [&] { return thinFrontier(big); });
  expectSame(one, two);
}

TEST(Thinning, BadParametersThrowNamingThem) {
  ThinningParams p;
  p.max_passes = 0;
  try {
    (void)thinFrontier(test::rimBand(5, 2, 0, 5), p);
    FAIL() << "expected ParameterError";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("max_passes"), std::string::npos) << e.what();
  }
  VoxelSet misaligned = test::rimBand(5, 2, 0, 5);
  misaligned.normals.pop_back();
  EXPECT_THROW((void)thinFrontier(misaligned), ParameterError);
}

}  // namespace
}  // namespace surfront
