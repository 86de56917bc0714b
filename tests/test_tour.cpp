#include <surfront/planner/tour.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <surfront/core/error.h>
#include <surfront/planner/ground_map.h>
#include <surfront/planner/path_cost.h>

namespace surfront {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// A uniform double in [lo, hi) from the generator's bits (the same numbers with any standard library).
double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

// The (n + 1)^2 matrix of Euclidean distances between node 0 = `robot` and the sites.
std::vector<double> euclideanMatrix(const Eigen::Vector3d& robot, const std::vector<Eigen::Vector3d>& sites) {
  std::vector<Eigen::Vector3d> nodes{robot};
  nodes.insert(nodes.end(), sites.begin(), sites.end());
  const std::size_t m = nodes.size();
  std::vector<double> c(m * m);
  for (std::size_t i = 0; i < m; ++i)
    for (std::size_t j = 0; j < m; ++j) c[i * m + j] = (nodes[i] - nodes[j]).norm();
  return c;
}

// A random instance of n sites in a 10 m square: Euclidean, or (asymmetric) Euclidean plus a random
// penalty of up to 3 m on each directed leg, as a turn would add.
std::vector<double> randomMatrix(std::mt19937_64& rng, int n, bool asymmetric) {
  std::vector<Eigen::Vector3d> sites(n);
  for (auto& p : sites) p = Eigen::Vector3d(uniform(rng, 0, 10), uniform(rng, 0, 10), 0);
  std::vector<double> c = euclideanMatrix(Eigen::Vector3d(uniform(rng, 0, 10), uniform(rng, 0, 10), 0), sites);
  if (asymmetric)
    for (double& v : c) v += v > 0 ? uniform(rng, 0, 3) : 0;
  return c;
}

// The legs of an open tour from node 0 through `order` (site indices).
double tourCost(const std::vector<double>& c, int n, const std::vector<int>& order) {
  double sum = 0;
  int at = 0;
  for (int s : order) {
    sum += c[static_cast<std::size_t>(at) * (n + 1) + s + 1];
    at = s + 1;
  }
  return sum;
}

// The cheapest open tour over every order of the sites.
double bruteForceCost(const std::vector<double>& c, int n) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  double best = kInf;
  do {
    best = std::min(best, tourCost(c, n, order));
  } while (std::next_permutation(order.begin(), order.end()));
  return best;
}

// The greedy nearest-neighbour order over a matrix with every leg finite (ties to the lower index).
std::vector<int> referenceGreedy(const std::vector<double>& c, int n) {
  std::vector<int> order;
  std::vector<bool> used(n, false);
  int at = 0;
  for (int step = 0; step < n; ++step) {
    int best = -1;
    for (int s = 0; s < n; ++s)
      if (!used[s] && (best < 0 || c[at * (n + 1) + s + 1] < c[at * (n + 1) + best + 1])) best = s;
    used[best] = true;
    order.push_back(best);
    at = best + 1;
  }
  return order;
}

bool isPermutation(std::vector<int> order, int n) {
  std::sort(order.begin(), order.end());
  for (int i = 0; i < n; ++i)
    if (static_cast<int>(order.size()) != n || order[i] != i) return false;
  return static_cast<int>(order.size()) == n;
}

TEST(Tour, LineVisitedOutOfOrder) {
  // The robot at 0; sites at 1, 3, 5 and -1.1. Greedy goes right first and comes back for -1.1
  // (1 + 2 + 2 + 6.1); the best tour takes -1.1 first (1.1 + 2.1 + 2 + 2).
  const std::vector<Eigen::Vector3d> sites{{1, 0, 0}, {3, 0, 0}, {5, 0, 0}, {-1.1, 0, 0}};
  const std::vector<double> c = euclideanMatrix(Eigen::Vector3d::Zero(), sites);
  const TourResult r = solveOpenTour(c, 4);
  EXPECT_EQ(r.order, (std::vector<int>{3, 0, 1, 2}));
  EXPECT_NEAR(r.cost, 7.2, 1e-12);
  EXPECT_NEAR(r.greedy_cost, 11.1, 1e-12);
  EXPECT_EQ(r.reachable, 4);
  // Without improvement passes the greedy order stays.
  const TourResult g = solveOpenTour(c, 4, TourOptions{.max_passes = 0});
  EXPECT_EQ(g.order, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(g.cost, g.greedy_cost);
}

TEST(Tour, SquareGoesRound) {
  // The robot at the centre of a unit square, a site on each corner: the best open tour goes to a corner
  // and round the sides (sqrt(0.5) + 3), never across a diagonal.
  const std::vector<Eigen::Vector3d> sites{{0, 0, 0}, {1, 1, 0}, {1, 0, 0}, {0, 1, 0}};
  const std::vector<double> c = euclideanMatrix(Eigen::Vector3d(0.5, 0.5, 0), sites);
  const TourResult r = solveOpenTour(c, 4);
  EXPECT_NEAR(r.cost, std::sqrt(0.5) + 3.0, 1e-12);
  ASSERT_TRUE(isPermutation(r.order, 4));
  for (std::size_t k = 1; k < r.order.size(); ++k)
    EXPECT_NEAR((sites[r.order[k]] - sites[r.order[k - 1]]).norm(), 1.0, 1e-12);
  EXPECT_EQ(r.order.front(), 0);  // the four first legs tie: the lower index
}

TEST(Tour, AsymmetricReversalIsCostedInItsNewDirection) {
  // Greedy takes node 1 first (the cheapest leg), then 2 and 3 (1 + 5 + 5). Run backwards, 3 -> 2 -> 1
  // costs 1 + 1: reversing the whole order gains only when the reversed legs are costed in their new
  // direction (the end legs alone lose 1), and 0 -> 3 -> 2 -> 1 (4) is the optimum.
  const int n = 3;
  std::vector<double> c(16, 9.0);
  auto set = [&](int a, int b, double v) { c[a * 4 + b] = v; };
  set(0, 1, 1.0), set(0, 2, 3.0), set(0, 3, 2.0);
  set(1, 2, 5.0), set(2, 3, 5.0), set(1, 3, 6.0);
  set(3, 2, 1.0), set(2, 1, 1.0), set(3, 1, 6.0);
  const TourResult r = solveOpenTour(c, n);
  EXPECT_EQ(r.order, (std::vector<int>{2, 1, 0}));
  EXPECT_DOUBLE_EQ(r.cost, 4.0);
  EXPECT_DOUBLE_EQ(r.greedy_cost, 11.0);
  EXPECT_DOUBLE_EQ(r.cost, bruteForceCost(c, n));
}

TEST(Tour, MatchesBruteForceOnSmallInstances) {
  std::mt19937_64 rng(20240611);
  int instances = 0, optimal = 0;
  for (int trial = 0; trial < 240; ++trial) {
    const int n = 2 + trial % 7;  // 2..8
    const bool asymmetric = trial % 2 == 1;
    const std::vector<double> c = randomMatrix(rng, n, asymmetric);
    const TourResult r = solveOpenTour(c, n);
    ASSERT_TRUE(isPermutation(r.order, n)) << trial;
    EXPECT_EQ(r.reachable, n);
    EXPECT_NEAR(r.cost, tourCost(c, n, r.order), 1e-9) << trial;
    const double best = bruteForceCost(c, n);
    EXPECT_GE(r.cost, best - 1e-9) << trial;
    EXPECT_LE(r.cost, r.greedy_cost) << trial;
    ++instances;
    if (r.cost <= best * (1 + 1e-9)) ++optimal;
  }
  // 2-opt and Or-opt stop at local optima, so some instances miss (mostly asymmetric ones of 7 and 8
  // sites); the bound keeps a margin below the count this deterministic solver reaches on them.
  EXPECT_GE(optimal, 210) << optimal << " of " << instances << " optimal";
}

TEST(Tour, NeverWorseThanGreedy) {
  std::mt19937_64 rng(99);
  int better = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 5 + trial % 36;  // 5..40
    const bool asymmetric = trial % 3 == 2;
    const std::vector<double> c = randomMatrix(rng, n, asymmetric);
    const TourResult r = solveOpenTour(c, n);
    ASSERT_TRUE(isPermutation(r.order, n)) << trial;
    const std::vector<int> greedy = referenceGreedy(c, n);
    EXPECT_DOUBLE_EQ(r.greedy_cost, tourCost(c, n, greedy)) << trial;
    EXPECT_EQ(solveOpenTour(c, n, TourOptions{.max_passes = 0}).order, greedy) << trial;
    EXPECT_NEAR(r.cost, tourCost(c, n, r.order), 1e-9 * r.cost) << trial;
    EXPECT_LE(r.cost, r.greedy_cost) << trial;
    if (r.cost < r.greedy_cost * (1 - 1e-9)) ++better;
    // Deterministic: the same order again.
    EXPECT_EQ(solveOpenTour(c, n).order, r.order) << trial;
  }
  EXPECT_GE(better, 170) << better << " of 200 improved on greedy";
}

TEST(Tour, UnreachableSitesGoLast) {
  // Five sites on a line; sites 1 and 3 have no finite leg in or out.
  const std::vector<Eigen::Vector3d> sites{{4, 0, 0}, {1, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  std::vector<double> c = euclideanMatrix(Eigen::Vector3d::Zero(), sites);
  for (int s : {1, 3})
    for (int k = 0; k <= 5; ++k)
      if (k != s + 1) c[k * 6 + s + 1] = c[(s + 1) * 6 + k] = kInf;
  const TourResult r = solveOpenTour(c, 5);
  EXPECT_EQ(r.order, (std::vector<int>{2, 4, 0, 1, 3}));
  EXPECT_EQ(r.reachable, 3);
  EXPECT_DOUBLE_EQ(r.cost, 4.0);  // the legs into the unreachable tail are not counted
  EXPECT_DOUBLE_EQ(r.greedy_cost, 4.0);

  // Nothing reachable: every site in index order, cost 0.
  std::vector<double> none(9, kInf);
  const TourResult z = solveOpenTour(none, 2);
  EXPECT_EQ(z.order, (std::vector<int>{0, 1}));
  EXPECT_EQ(z.reachable, 0);
  EXPECT_EQ(z.cost, 0.0);
}

TEST(Tour, SitesReachedOnlyThroughOthers) {
  // 0 -> site 1 is +infinity but 0 -> site 0 -> site 1 is not: site 1 is reachable, after site 0.
  std::vector<double> c{0, 1, kInf,   //
                        1, 0, 2,      //
                        kInf, 2, 0};
  const TourResult r = solveOpenTour(c, 2);
  EXPECT_EQ(r.order, (std::vector<int>{0, 1}));
  EXPECT_EQ(r.reachable, 2);
  EXPECT_DOUBLE_EQ(r.cost, 3.0);

  // Two branches from the robot with no leg between them: every order takes an infinite leg, so the
  // cost is +infinity (not NaN) and the search still ends.
  std::vector<double> forked{0, 1, 2,      //
                             1, 0, kInf,   //
                             2, kInf, 0};
  const TourResult f = solveOpenTour(forked, 2);
  EXPECT_EQ(f.order, (std::vector<int>{0, 1}));
  EXPECT_EQ(f.reachable, 2);
  EXPECT_EQ(f.cost, kInf);
  EXPECT_EQ(f.greedy_cost, kInf);

  // A greedy order with an infinite leg that the search removes: greedy takes site 0 (1), from which
  // every leg is +infinity (site 1, the lower index, then site 2); sites 1, 2, 0 cost 5 + 1 + 1.
  std::vector<double> c3{0, 1, 5, 6,         //
                         1, 0, kInf, kInf,   //
                         5, kInf, 0, 1,      //
                         6, 1, 1, 0};
  const TourResult t = solveOpenTour(c3, 3);
  EXPECT_EQ(t.greedy_cost, kInf);
  EXPECT_EQ(t.order, (std::vector<int>{1, 2, 0}));
  EXPECT_DOUBLE_EQ(t.cost, 7.0);
}

TEST(Tour, EmptyAndSingleSite) {
  const std::vector<double> zero{0.0};
  const TourResult e = solveOpenTour(zero, 0);
  EXPECT_TRUE(e.order.empty());
  EXPECT_EQ(e.cost, 0.0);
  EXPECT_EQ(e.greedy_cost, 0.0);
  EXPECT_EQ(e.reachable, 0);

  const std::vector<double> one{0.0, 2.5, 2.5, 0.0};
  const TourResult o = solveOpenTour(one, 1);
  EXPECT_EQ(o.order, (std::vector<int>{0}));
  EXPECT_EQ(o.cost, 2.5);
  EXPECT_EQ(o.greedy_cost, 2.5);

  const std::vector<double> lost{0.0, kInf, kInf, 0.0};
  const TourResult l = solveOpenTour(lost, 1);
  EXPECT_EQ(l.order, (std::vector<int>{0}));
  EXPECT_EQ(l.reachable, 0);
  EXPECT_EQ(l.cost, 0.0);
}

// The message of the ParameterError `f` throws ("" when it throws none).
template <class F>
std::string parameterError(F f) {
  try {
    f();
  } catch (const ParameterError& e) {
    return e.what();
  }
  return "";
}

TEST(Tour, RejectsBadArguments) {
  const std::vector<double> ok(9, 1.0);
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(ok, -1); }).find("n must be >= 0"), std::string::npos);
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(ok, 3); }).find("cost must hold"), std::string::npos);
  EXPECT_NE(parameterError([&] { (void)solveOpenTour({}, 0); }).find("cost must hold"), std::string::npos);
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(ok, 2, TourOptions{.max_passes = -1}); }).find("max_passes"),
            std::string::npos);
  std::vector<double> bad = ok;
  bad[5] = std::nan("");
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(bad, 2); }).find("cost[1 * (n + 1) + 2]"), std::string::npos);
  bad[5] = -0.5;
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(bad, 2); }).find("cost[1 * (n + 1) + 2]"), std::string::npos);
  bad[5] = -kInf;
  EXPECT_NE(parameterError([&] { (void)solveOpenTour(bad, 2); }).find("cost["), std::string::npos);
}

TEST(ClusterPoints, KnownLayout) {
  // Radius 1: point 0 takes 1 and 3, point 2 takes 4 (point 3 was taken before 2 could), 5 is alone.
  // Point 6 is at exactly the radius from point 5 and joins it.
  const std::vector<Eigen::Vector3d> p{{0, 0, 0}, {0.5, 0, 0}, {2, 0, 0}, {0.875, 0, 0},
                                       {2.75, 0, 0}, {5, 5, 5}, {5, 5, 4}};
  EXPECT_EQ(clusterPoints(p, 1.0), (std::vector<int>{0, 0, 1, 0, 1, 2, 2}));
  // Greedy, not transitive: a chain 0.75 apart with radius 1 pairs up.
  const std::vector<Eigen::Vector3d> chain{{0, 0, 0}, {0.75, 0, 0}, {1.5, 0, 0}, {2.25, 0, 0}};
  EXPECT_EQ(clusterPoints(chain, 1.0), (std::vector<int>{0, 0, 1, 1}));
  EXPECT_EQ(clusterPoints(chain, 0.5), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(clusterPoints(chain, kInf), (std::vector<int>{0, 0, 0, 0}));
  EXPECT_TRUE(clusterPoints({}, 1.0).empty());
}

// The serial O(n^2) greedy.
std::vector<int> referenceClusters(const std::vector<Eigen::Vector3d>& p, double r) {
  std::vector<int> id(p.size(), -1);
  int k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (id[i] >= 0) continue;
    for (std::size_t j = i; j < p.size(); ++j)
      if (id[j] < 0 && (p[j] - p[i]).squaredNorm() <= r * r) id[j] = k;
    ++k;
  }
  return id;
}

TEST(ClusterPoints, EqualsSerialReference) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 12; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 3000);
    std::vector<Eigen::Vector3d> p(n);
    for (auto& q : p) {
      q = Eigen::Vector3d(uniform(rng, -10, 10), uniform(rng, -10, 10), uniform(rng, 0, 3));
      // A third of them on a 0.25 m lattice: distances of exactly the radius and duplicates.
      if (trial % 3 == 0) q = (q * 4).array().round().matrix() / 4;
    }
    for (double r : {0.05, 0.25, 0.5, 1.5, 6.0})
      EXPECT_EQ(clusterPoints(p, r), referenceClusters(p, r)) << trial << " " << r;
  }
}

TEST(ClusterPoints, RejectsBadArguments) {
  const std::vector<Eigen::Vector3d> p{{0, 0, 0}, {1, 0, 0}};
  EXPECT_NE(parameterError([&] { (void)clusterPoints(p, 0.0); }).find("radius_m"), std::string::npos);
  EXPECT_NE(parameterError([&] { (void)clusterPoints(p, -1.0); }).find("radius_m"), std::string::npos);
  EXPECT_NE(parameterError([&] { (void)clusterPoints(p, std::nan("")); }).find("radius_m"), std::string::npos);
  const std::vector<Eigen::Vector3d> nan{{0, 0, 0}, {1, std::nan(""), 0}};
  EXPECT_NE(parameterError([&] { (void)clusterPoints(nan, 1.0); }).find("points[1]"), std::string::npos);
  const std::vector<Eigen::Vector3d> inf{{kInf, 0, 0}};
  EXPECT_NE(parameterError([&] { (void)clusterPoints(inf, 1.0); }).find("points[0]"), std::string::npos);
}

// A 40 x 30 cell floor with Free space above it, split by a wall at x = 20 with a door at y in
// [12, 15], and 2 x 2 crates at random places.
VoxelStore dividedRoom(std::uint64_t seed) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(39, 29, 0), VoxelState::kOccupied);
  s.fillBox(Index3(0, 0, 1), Index3(39, 29, 7), VoxelState::kFree);
  s.fillBox(Index3(20, 0, 1), Index3(20, 11, 7), VoxelState::kOccupied);
  s.fillBox(Index3(20, 16, 1), Index3(20, 29, 7), VoxelState::kOccupied);
  std::mt19937_64 rng(seed);
  for (int k = 0; k < 25; ++k) {
    const int x = static_cast<int>(rng() % 38), y = static_cast<int>(rng() % 28);
    s.fillBox(Index3(x, y, 1), Index3(x + 1, y + 1, 5), VoxelState::kOccupied);
  }
  s.refreshExposed();
  return s;
}

TEST(PathCostMatrix, EqualsFieldLookups) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const VoxelStore s = dividedRoom(seed);
    const GroundMap g(s, GroundMapParams{});
    std::mt19937_64 rng(seed + 100);
    std::vector<Eigen::Vector2i> cells;
    for (int k = 0; k < 30; ++k)
      cells.emplace_back(static_cast<int>(rng() % g.width()), static_cast<int>(rng() % g.height()));
    cells.emplace_back(-2, 4);  // off the grid
    const Eigen::Vector2i duplicate = cells[3];
    cells.push_back(duplicate);
    cells.emplace_back(0, 0);  // the Unknown margin
    const std::size_t n = cells.size();
    for (double radius : {0.0, 0.1}) {
      std::vector<double> m;
      {
        const tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
        m = pathCostMatrix(g, cells, radius, true);
      }
      ASSERT_EQ(m.size(), n * n);
      int finite = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const PathCostField field(g, cells[i], radius);
        for (std::size_t j = 0; j < n; ++j) {
          const double want = i == j ? 0.0 : field.cost(cells[j].x(), cells[j].y());
          EXPECT_EQ(m[i * n + j], want) << seed << " " << i << " " << j;
          finite += i != j && std::isfinite(want);
        }
      }
      EXPECT_GT(finite, 100) << seed;  // the scene leaves most pairs connected
      EXPECT_EQ(m[3 * n + (n - 2)], 0.0);  // the duplicate
      EXPECT_EQ(pathCostMatrix(g, cells, radius, false), m) << seed;
      const tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
      EXPECT_EQ(pathCostMatrix(g, cells, radius, true), m) << seed;
    }
  }
  const GroundMap g(dividedRoom(1), GroundMapParams{});
  EXPECT_TRUE(pathCostMatrix(g, {}, 0.1).empty());
}

TEST(PathCostMatrix, TourOverThePathCosts) {
  // The robot beside the wall; sites on both sides of it, those beyond reached through the door. The
  // tour over the path costs is the brute-force optimum over the reachable sites, and a site in an
  // obstacle cell (which no path enters) goes last.
  const VoxelStore s = dividedRoom(4);
  const GroundMap g(s, GroundMapParams{});
  const double radius = 0.1;
  const Eigen::Vector2i robot = g.cellOf(1.85, 0.55);
  ASSERT_TRUE(g.inCFree(robot.x(), robot.y(), radius));
  std::vector<Eigen::Vector2i> cells{robot};
  for (const auto& [x, y] : std::vector<std::pair<double, double>>{
           {2.25, 0.55}, {0.5, 0.5}, {3.5, 2.5}, {1.0, 2.5}, {2.05, 0.35}, {2.5, 1.35}, {0.8, 1.4}})
    cells.push_back(g.cellOf(x, y));
  const int n = static_cast<int>(cells.size()) - 1;
  const std::vector<double> m = pathCostMatrix(g, cells, radius);
  const TourResult r = solveOpenTour(m, n);
  ASSERT_TRUE(isPermutation(r.order, n));
  int reachable = 0;
  for (int k = 1; k <= n; ++k) reachable += std::isfinite(m[k]);
  EXPECT_EQ(r.reachable, reachable);
  EXPECT_LT(reachable, n);  // (2.05, 0.35) lies in the wall
  for (int k = r.reachable; k < n; ++k) EXPECT_FALSE(std::isfinite(m[r.order[k] + 1]));
  // Brute force over the reachable sites.
  std::vector<int> sites(r.order.begin(), r.order.begin() + r.reachable);
  std::sort(sites.begin(), sites.end());
  double best = kInf;
  do {
    best = std::min(best, tourCost(m, n, sites));
  } while (std::next_permutation(sites.begin(), sites.end()));
  EXPECT_NEAR(r.cost, best, 1e-9);
  EXPECT_NEAR(r.cost, tourCost(m, n, std::vector<int>(r.order.begin(), r.order.begin() + r.reachable)), 1e-12);
}

}  // namespace
}  // namespace surfront
