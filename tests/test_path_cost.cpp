#include <surfront/planner/path_cost.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace surfront {
namespace {

// A floor with Free space above it and random pillars; the grid is the floor's 26 x 18 cells plus the
// one-cell margin.
VoxelStore pillarScene(std::uint32_t seed) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(25, 17, 0), VoxelState::kOccupied);
  s.fillBox(Index3(0, 0, 1), Index3(25, 17, 8), VoxelState::kFree);
  std::mt19937 rng(seed);
  for (int i = 0; i < 60; ++i) {
    const int x = static_cast<int>(rng() % 26), y = static_cast<int>(rng() % 18);
    s.fillBox(Index3(x, y, 1), Index3(x, y, 6), VoxelState::kOccupied);
  }
  s.refreshExposed();
  return s;
}

// Bellman-Ford style relaxation to a fixed point: the same graph (8-connected C_free, no corner
// cutting), no priority queue.
std::vector<double> referenceCosts(const GroundMap& g, const Eigen::Vector2i& start, double radius) {
  const int w = g.width(), h = g.height();
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> c(static_cast<std::size_t>(w) * h, inf);
  c[g.linear(start.x(), start.y())] = 0;
  auto free = [&](int x, int y) { return g.inCFree(x, y, radius); };
  for (bool changed = true; changed;) {
    changed = false;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double cx = c[g.linear(x, y)];
        if (!std::isfinite(cx)) continue;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (!dx && !dy) continue;
            const int nx = x + dx, ny = y + dy;
            if (!g.inside(nx, ny) || !free(nx, ny)) continue;
            if (dx && dy && (!free(x + dx, y) || !free(x, y + dy))) continue;
            const double nc = cx + (dx && dy ? std::sqrt(2.0) : 1.0) * g.resolution();
            if (nc < c[g.linear(nx, ny)] - 1e-12) {
              c[g.linear(nx, ny)] = nc;
              changed = true;
            }
          }
      }
  }
  return c;
}

TEST(PathCost, DijkstraEqualsReference) {
  for (std::uint32_t seed = 1; seed <= 6; ++seed) {
    const VoxelStore s = pillarScene(seed);
    const GroundMap g(s, GroundMapParams{});
    for (double radius : {0.0, 0.1, 0.2}) {
      Eigen::Vector2i start(5, 5);
      const PathCostField field(g, start, radius);
      const auto ref = referenceCosts(g, start, radius);
      for (int y = 0; y < g.height(); ++y)
        for (int x = 0; x < g.width(); ++x) {
          const double a = field.cost(x, y), b = ref[g.linear(x, y)];
          if (std::isinf(b)) EXPECT_TRUE(std::isinf(a)) << seed << " " << x << "," << y;
          else EXPECT_NEAR(a, b, 1e-9) << seed << " " << x << "," << y;
        }
    }
  }
}

TEST(PathCost, PathsAreConsistentWithCosts) {
  const VoxelStore s = pillarScene(3);
  const GroundMap g(s, GroundMapParams{});
  const Eigen::Vector2i start(5, 5);
  const PathCostField field(g, start, 0.1);
  int reached = 0;
  for (int y = 0; y < g.height(); ++y)
    for (int x = 0; x < g.width(); ++x) {
      const auto path = field.path(x, y);
      if (!field.reachable(x, y)) {
        EXPECT_TRUE(path.empty());
        continue;
      }
      ++reached;
      ASSERT_FALSE(path.empty());
      EXPECT_TRUE(path.front().isApprox(g.cellCentre(start.x(), start.y())));
      EXPECT_TRUE(path.back().isApprox(g.cellCentre(x, y)));
      double len = 0;
      for (std::size_t i = 1; i < path.size(); ++i) {
        const double step = (path[i] - path[i - 1]).norm();
        EXPECT_LE(step, std::sqrt(2.0) * 0.1 + 1e-9);
        len += step;
        const Eigen::Vector2i c = g.cellOf(path[i].x(), path[i].y());
        EXPECT_TRUE(g.inCFree(c.x(), c.y(), 0.1));
      }
      EXPECT_NEAR(len, field.cost(x, y), 1e-9);
    }
  EXPECT_GT(reached, 50);
  EXPECT_TRUE(field.path(0, 0).empty());  // the Unknown margin
}

TEST(PathCost, StartOutsideTheGridReachesNothing) {
  const VoxelStore s = pillarScene(1);
  const GroundMap g(s, GroundMapParams{});
  const PathCostField field(g, Eigen::Vector2i(-3, 2), 0.1);
  EXPECT_FALSE(field.reachable(5, 5));
  EXPECT_TRUE(std::isinf(field.cost(-3, 2)));
}

}  // namespace
}  // namespace surfront
