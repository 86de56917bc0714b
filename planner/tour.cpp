#include <surfront/planner/tour.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>

#include <surfront/core/error.h>
#include <surfront/core/param_table.h>
#include <surfront/planner/view_sampler.h>

namespace surfront {

namespace {

// A move is taken only when it lowers the tour's cost by more than this fraction of it: the rounding
// of a move's few sums is far below it, so no pair of moves can undo each other for ever.
constexpr double kTourRelativeEpsilon = 1e-9;

// A tour's cost or a move's change of it, infinite legs counted apart from the finite sum, so that
// sums with infinite legs compare without inf - inf; an infinite leg outweighs any finite sum.
struct TourCost {
  int infinite = 0;
  double finite = 0.0;

  void add(double leg) {
    if (std::isinf(leg)) ++infinite;
    else finite += leg;
  }
  void remove(double leg) {
    if (std::isinf(leg)) --infinite;
    else finite -= leg;
  }
  // Lexicographic: fewer infinite legs, then the lower finite sum.
  [[nodiscard]] bool lessThan(const TourCost& o) const {
    return infinite != o.infinite ? infinite < o.infinite : finite < o.finite;
  }
  // As a change: removes an infinite leg, or lowers the finite sum by more than `threshold`.
  [[nodiscard]] bool improves(double threshold) const {
    return infinite < 0 || (infinite == 0 && finite < -threshold);
  }
  // As a total: +infinity with an infinite leg, else the finite sum.
  [[nodiscard]] double value() const { return infinite > 0 ? std::numeric_limits<double>::infinity() : finite; }
};

// The local search over the reachable sites of one matrix. Nodes are the matrix's: 0 the robot, site s
// node s + 1; `tour_` holds the visited nodes in order, the robot before them implied.
class OpenTourSearch {
 public:
  OpenTourSearch(std::span<const double> cost, int n) : cost_(cost), stride_(static_cast<std::size_t>(n) + 1) {}

  // The matrix entry from node a to node b.
  [[nodiscard]] double leg(int a, int b) const { return cost_[static_cast<std::size_t>(a) * stride_ + b]; }

  // Greedy nearest neighbour over `nodes` (ascending) from node 0, into tour_.
  void greedy(const std::vector<int>& nodes) {
    std::vector<int> left = nodes;
    tour_.clear();
    tour_.reserve(nodes.size());
    int at = 0;
    while (!left.empty()) {
      std::size_t best = 0;
      for (std::size_t k = 1; k < left.size(); ++k)
        if (leg(at, left[k]) < leg(at, left[best])) best = k;
      at = left[best];
      tour_.push_back(at);
      left.erase(left.begin() + static_cast<std::ptrdiff_t>(best));
    }
  }

  // The legs of tour_ from node 0 on.
  [[nodiscard]] TourCost total() const {
    TourCost c;
    int at = 0;
    for (int node : tour_) {
      c.add(leg(at, node));
      at = node;
    }
    return c;
  }

  // Up to max_passes passes of a 2-opt sweep then an Or-opt sweep; stops after a pass that moved
  // nothing.
  void improve(int max_passes) {
    for (int pass = 0; pass < max_passes; ++pass) {
      const double threshold = kTourRelativeEpsilon * total().finite;
      const bool reversed = twoOptSweep(threshold);
      const bool moved = orOptSweep(threshold);
      if (!reversed && !moved) break;
    }
  }

  [[nodiscard]] const std::vector<int>& tour() const { return tour_; }
  void setTour(std::vector<int> tour) { tour_ = std::move(tour); }

 private:
  static constexpr int kNone = -1;

  // The node at position p of tour_: the robot before the first, kNone past the last.
  [[nodiscard]] int at(int p) const {
    if (p < 0) return 0;
    return p < static_cast<int>(tour_.size()) ? tour_[p] : kNone;
  }

  // For each start i in order, the best improving reversal of a run [i, j], j > i, applied at once.
  // The run's inner legs change direction: their change is accumulated as j grows (exactly 0 for a
  // symmetric matrix).
  bool twoOptSweep(double threshold) {
    const int m = static_cast<int>(tour_.size());
    bool improved = false;
    for (int i = 0; i + 1 < m; ++i) {
      const int before = at(i - 1);
      TourCost inner, best;
      int best_j = kNone;
      for (int j = i + 1; j < m; ++j) {
        inner.add(leg(tour_[j], tour_[j - 1]));
        inner.remove(leg(tour_[j - 1], tour_[j]));
        TourCost d = inner;
        d.remove(leg(before, tour_[i]));
        d.add(leg(before, tour_[j]));
        if (j + 1 < m) {
          d.remove(leg(tour_[j], tour_[j + 1]));
          d.add(leg(tour_[i], tour_[j + 1]));
        }
        if (d.improves(threshold) && (best_j == kNone || d.lessThan(best))) {
          best = d;
          best_j = j;
        }
      }
      if (best_j != kNone) {
        std::reverse(tour_.begin() + i, tour_.begin() + best_j + 1);
        improved = true;
      }
    }
    return improved;
  }

  // For each start i in order and run length 1 to 3, the best improving place (and direction) to
  // move the run [i, i + len) to; the first length with one is applied at once.
  bool orOptSweep(double threshold) {
    const int m = static_cast<int>(tour_.size());
    bool improved = false;
    for (int i = 0; i < m; ++i) {
      for (int len = 1; len <= 3 && i + len <= m; ++len) {
        const int first = tour_[i], last = tour_[i + len - 1];
        const int before = at(i - 1), after = at(i + len);
        // Taking the run out joins `before` to `after`.
        TourCost out;
        out.remove(leg(before, first));
        if (after != kNone) {
          out.remove(leg(last, after));
          out.add(leg(before, after));
        }
        // The run's inner legs when it is turned round.
        TourCost turned;
        for (int k = i; k + 1 < i + len; ++k) {
          turned.add(leg(tour_[k + 1], tour_[k]));
          turned.remove(leg(tour_[k], tour_[k + 1]));
        }
        // Positions of the path without the run: r(k) is tour_[k] before the run, tour_[k + len] after.
        const int rest = m - len;
        auto remaining = [&](int k) { return k < 0 ? 0 : (k < i ? tour_[k] : tour_[k + len]); };
        TourCost best;
        bool found = false;
        int best_k = 0, best_dir = 0;
        for (int k = -1; k < rest; ++k) {
          const int a = remaining(k), b = k + 1 < rest ? remaining(k + 1) : kNone;
          for (int dir = 0; dir < (len > 1 ? 2 : 1); ++dir) {
            if (dir == 0 && k == i - 1) continue;  // where it is
            const int head = dir == 0 ? first : last, tail = dir == 0 ? last : first;
            TourCost d = out;
            if (dir == 1) {
              d.infinite += turned.infinite;
              d.finite += turned.finite;
            }
            d.add(leg(a, head));
            if (b != kNone) {
              d.remove(leg(a, b));
              d.add(leg(tail, b));
            }
            if (d.improves(threshold) && (!found || d.lessThan(best))) {
              found = true;
              best = d;
              best_k = k;
              best_dir = dir;
            }
          }
        }
        if (!found) continue;
        std::vector<int> run(tour_.begin() + i, tour_.begin() + i + len);
        if (best_dir == 1) std::reverse(run.begin(), run.end());
        tour_.erase(tour_.begin() + i, tour_.begin() + i + len);
        tour_.insert(tour_.begin() + (best_k + 1), run.begin(), run.end());
        improved = true;
        break;
      }
    }
    return improved;
  }

  std::span<const double> cost_;
  std::size_t stride_;
  std::vector<int> tour_;
};

void validateTourInput(std::span<const double> cost, int n, const TourOptions& options) {
  if (n < 0) throw ParameterError("solveOpenTour: n must be >= 0, got " + std::to_string(n));
  if (options.max_passes < 0)
    throw ParameterError("solveOpenTour: options.max_passes must be >= 0, got " + std::to_string(options.max_passes));
  const std::size_t side = static_cast<std::size_t>(n) + 1;
  if (cost.size() != side * side)
    throw ParameterError("solveOpenTour: cost must hold (n + 1)^2 = " + std::to_string(side * side) +
                         " entries for n = " + std::to_string(n) + ", got " + std::to_string(cost.size()));
  for (std::size_t k = 0; k < cost.size(); ++k) {
    if (!(cost[k] >= 0.0))
      throw ParameterError("solveOpenTour: cost[" + std::to_string(k / side) + " * (n + 1) + " +
                           std::to_string(k % side) + "] is " + formatValue(cost[k]) +
                           ", must be >= 0 (or +infinity)");
  }
}

}  // namespace

TourResult solveOpenTour(std::span<const double> cost, int n, const TourOptions& options) {
  validateTourInput(cost, n, options);
  OpenTourSearch search(cost, n);
  // The nodes some chain of finite legs reaches from the robot.
  std::vector<std::uint8_t> reached(static_cast<std::size_t>(n) + 1, 0);
  std::vector<int> stack{0};
  reached[0] = 1;
  while (!stack.empty()) {
    const int a = stack.back();
    stack.pop_back();
    for (int b = 1; b <= n; ++b) {
      if (!reached[b] && std::isfinite(search.leg(a, b))) {
        reached[b] = 1;
        stack.push_back(b);
      }
    }
  }
  std::vector<int> nodes;
  for (int b = 1; b <= n; ++b)
    if (reached[b]) nodes.push_back(b);

  search.greedy(nodes);
  const std::vector<int> greedy = search.tour();
  const TourCost greedy_cost = search.total();
  search.improve(options.max_passes);
  // Every move lowered the cost by far more than its rounding; the check keeps the promise exact.
  if (greedy_cost.lessThan(search.total())) search.setTour(greedy);

  TourResult result;
  result.reachable = static_cast<int>(nodes.size());
  result.cost = search.total().value();
  result.greedy_cost = greedy_cost.value();
  result.order.reserve(static_cast<std::size_t>(n));
  for (int node : search.tour()) result.order.push_back(node - 1);
  for (int b = 1; b <= n; ++b)
    if (!reached[b]) result.order.push_back(b - 1);
  return result;
}

std::vector<int> clusterPoints(std::span<const Eigen::Vector3d> points, double radius_m) {
  if (!(radius_m > 0.0))
    throw ParameterError("clusterPoints: radius_m must be > 0, got " + formatValue(radius_m));
  std::vector<ViewTarget> targets(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite())
      throw ParameterError("clusterPoints: points[" + std::to_string(i) + "] = (" + formatValue(points[i].x()) + ", " +
                           formatValue(points[i].y()) + ", " + formatValue(points[i].z()) +
                           ") must be finite");
    targets[i].p = points[i];
  }
  if (std::isinf(radius_m)) return std::vector<int>(points.size(), 0);
  const TargetGrid grid(targets, radius_m);
  constexpr int kUnassigned = -1;
  std::vector<int> cluster(points.size(), kUnassigned);
  std::vector<std::uint32_t> near;
  const double r2 = radius_m * radius_m;
  int clusters = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (cluster[i] != kUnassigned) continue;
    near.clear();
    grid.within(points[i], r2, &near);  // i itself included (distance 0)
    for (std::uint32_t j : near)
      if (cluster[j] == kUnassigned) cluster[j] = clusters;
    ++clusters;
  }
  return cluster;
}

}  // namespace surfront
