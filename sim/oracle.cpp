#include <surfront/sim/oracle.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <functional>
#include <limits>
#include <numbers>
#include <queue>
#include <string>
#include <unordered_set>
#include <utility>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/map/voxel_store.h>
#include <surfront/planner/tour.h>

namespace surfront {
namespace {

// More candidate poses than this would hold too many voxel lists in memory.
constexpr double kMaxCandidatePoses = 1e6;
// A hit is binned a little behind the surface along its ray, as the ground truth bins it.
constexpr double kHitNudgeM = 1e-4;
// The grid's cell-to-cell moves: the four faces first, then the diagonals.
constexpr std::array<std::array<int, 2>, 8> kMoves = {
    {{-1, 0}, {1, 0}, {0, -1}, {0, 1}, {-1, -1}, {1, -1}, {-1, 1}, {1, 1}}};

Eigen::Vector2i cellOf(const Eigen::Vector2d& xy, double res) {
  return {static_cast<int>(std::floor(xy.x() / res)), static_cast<int>(std::floor(xy.y() / res))};
}

Eigen::Vector2d centreOf(const Eigen::Vector2i& cell, double res) {
  return (cell.cast<double>() + Eigen::Vector2d::Constant(0.5)) * res;
}

bool freeCell(const GroundTruth& truth, const Eigen::Vector2i& cell) {
  return truth.reachable(centreOf(cell, truth.params().resolution_m));
}

// The free cell a point joins the grid at (see oraclePath); false when none of the five is free.
bool joinCell(const GroundTruth& truth, const Eigen::Vector2d& xy, Eigen::Vector2i* out) {
  const double res = truth.params().resolution_m;
  const Eigen::Vector2i own = cellOf(xy, res);
  double best = std::numeric_limits<double>::infinity();
  for (int k = -1; k < 4; ++k) {
    const Eigen::Vector2i c = k < 0 ? own : Eigen::Vector2i(own.x() + kMoves[k][0], own.y() + kMoves[k][1]);
    if (!freeCell(truth, c)) continue;
    const double d = (centreOf(c, res) - xy).norm();
    if (d < best) {
      best = d;
      *out = c;
    }
  }
  return std::isfinite(best);
}

// Shortest path costs from one cell of a grid, and each reached cell's predecessor.
struct CostField {
  std::vector<double> cost;           // metres; +infinity: not reached
  std::vector<std::int32_t> parent;   // -1 at the source and where not reached
};

// The free cells connected to one free seed cell, over their bounding box: the graph of oraclePath.
class OracleGrid {
 public:
  // Flood fill from `seed` (a free cell) with the moves the paths take.
  OracleGrid(const GroundTruth& truth, const Eigen::Vector2i& seed) : res_(truth.params().resolution_m) {
    auto key = [](const Eigen::Vector2i& c) {
      return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.x())) << 32) |
             static_cast<std::uint32_t>(c.y());
    };
    std::unordered_set<std::uint64_t> seen{key(seed)};
    std::vector<Eigen::Vector2i> cells{seed};
    std::deque<Eigen::Vector2i> queue{seed};
    Eigen::Vector2i lo = seed, hi = seed;
    while (!queue.empty()) {
      const Eigen::Vector2i c = queue.front();
      queue.pop_front();
      for (const auto& m : kMoves) {
        const Eigen::Vector2i n(c.x() + m[0], c.y() + m[1]);
        if (seen.contains(key(n)) || !freeCell(truth, n)) continue;
        if (m[0] != 0 && m[1] != 0 &&
            (!freeCell(truth, Eigen::Vector2i(n.x(), c.y())) || !freeCell(truth, Eigen::Vector2i(c.x(), n.y())))) {
          continue;
        }
        seen.insert(key(n));
        cells.push_back(n);
        queue.push_back(n);
        lo = lo.cwiseMin(n);
        hi = hi.cwiseMax(n);
      }
    }
    origin_ = lo;
    width_ = hi.x() - lo.x() + 1;
    height_ = hi.y() - lo.y() + 1;
    free_.assign(static_cast<std::size_t>(width_) * height_, 0);
    for (const Eigen::Vector2i& c : cells) free_[linearOf(c)] = 1;
  }

  // The linear index of a cell of the connected set; -1 for any other cell.
  [[nodiscard]] int linear(const Eigen::Vector2i& cell) const {
    const Eigen::Vector2i q = cell - origin_;
    if (q.x() < 0 || q.y() < 0 || q.x() >= width_ || q.y() >= height_) return -1;
    const int i = linearOf(cell);
    return free_[i] != 0 ? i : -1;
  }
  // The world x, y of a cell's centre, by linear index.
  [[nodiscard]] Eigen::Vector2d centre(int i) const {
    return centreOf(Eigen::Vector2i(origin_.x() + i % width_, origin_.y() + i / width_), res_);
  }
  // World x, y of the bounding box's corners (the outer edges of its cells).
  [[nodiscard]] Eigen::Vector2d minCorner() const { return origin_.cast<double>() * res_; }
  [[nodiscard]] Eigen::Vector2d maxCorner() const {
    return (origin_ + Eigen::Vector2i(width_, height_)).cast<double>() * res_;
  }

  // Dijkstra from cell `source` (8-connected, edge costs res and sqrt(2) res, a diagonal only between
  // two free side cells; ties in the queue to the lower index), stopping once `stop` is settled (-1:
  // never).
  [[nodiscard]] CostField dijkstra(int source, int stop = -1) const {
    CostField f;
    f.cost.assign(free_.size(), std::numeric_limits<double>::infinity());
    f.parent.assign(free_.size(), -1);
    const double diag = std::sqrt(2.0) * res_;
    using Entry = std::pair<double, std::int32_t>;
    std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
    f.cost[source] = 0;
    queue.emplace(0.0, source);
    while (!queue.empty()) {
      const auto [c, i] = queue.top();
      queue.pop();
      if (c > f.cost[i]) continue;
      if (i == stop) break;
      const int x = i % width_, y = i / width_;
      for (const auto& m : kMoves) {
        const int nx = x + m[0], ny = y + m[1];
        if (nx < 0 || ny < 0 || nx >= width_ || ny >= height_) continue;
        const std::int32_t j = ny * width_ + nx;
        if (free_[j] == 0) continue;
        const bool diagonal = m[0] != 0 && m[1] != 0;
        if (diagonal && (free_[y * width_ + nx] == 0 || free_[ny * width_ + x] == 0)) continue;
        const double nc = c + (diagonal ? diag : res_);
        if (nc < f.cost[j]) {
          f.cost[j] = nc;
          f.parent[j] = i;
          queue.emplace(nc, j);
        }
      }
    }
    return f;
  }

 private:
  [[nodiscard]] int linearOf(const Eigen::Vector2i& cell) const {
    return (cell.y() - origin_.y()) * width_ + (cell.x() - origin_.x());
  }

  double res_;
  Eigen::Vector2i origin_ = Eigen::Vector2i::Zero();  // cell index of linear index 0
  int width_ = 0, height_ = 0;
  std::vector<std::uint8_t> free_;  // 1: in the connected set
};

// A position the robot can take, joined to the grid.
struct Site {
  Eigen::Vector2d xy;
  int cell = 0;  // OracleGrid linear index of its join cell
};

// The path length between two sites through their join cells (oraclePath's length).
double siteCost(const OracleGrid& grid, const Site& a, const CostField& from_a, const Site& b) {
  if (a.xy == b.xy) return 0.0;
  return (a.xy - grid.centre(a.cell)).norm() + from_a.cost[b.cell] + (grid.centre(b.cell) - b.xy).norm();
}

// The ray directions of one strided image in the world frame, at yaw 0 (renderDepth's pinhole model).
std::vector<Eigen::Vector3d> sensorRays(const DepthSensorSpec& spec, int stride) {
  const double fx = (spec.width / 2.0) / std::tan(spec.fov_h_rad / 2.0);
  const double fy = (spec.height / 2.0) / std::tan(spec.fov_v_rad / 2.0);
  std::vector<Eigen::Vector3d> rays;
  for (int v = (stride - 1) / 2; v < spec.height; v += stride) {
    for (int u = (stride - 1) / 2; u < spec.width; u += stride) {
      rays.push_back(Eigen::Vector3d(1.0, -((u + 0.5) - spec.width / 2.0) / fx, -((v + 0.5) - spec.height / 2.0) / fy)
                         .normalized());
    }
  }
  return rays;
}

// Lazy greedy set cover: the chosen candidates in order, each with the voxels it added.
std::vector<std::pair<std::size_t, std::size_t>> greedyCover(const std::vector<std::vector<std::uint32_t>>& sees,
                                                             std::size_t universe, double goal) {
  struct Entry {
    std::size_t gain, index, round;  // round: how many choices had been made when gain was counted
  };
  // Max-heap on the gain, ties to the lower index.
  auto below = [](const Entry& a, const Entry& b) { return a.gain != b.gain ? a.gain < b.gain : a.index > b.index; };
  std::priority_queue<Entry, std::vector<Entry>, decltype(below)> heap(below);
  for (std::size_t i = 0; i < sees.size(); ++i) {
    if (!sees[i].empty()) heap.push({sees[i].size(), i, 0});
  }
  std::vector<std::uint8_t> covered(universe, 0);
  std::size_t count = 0;
  std::vector<std::pair<std::size_t, std::size_t>> chosen;
  // A stale gain only overestimates (the covered set only grows), so a fresh gain on top is the best.
  while (static_cast<double>(count) / static_cast<double>(universe) < goal && !heap.empty()) {
    const Entry e = heap.top();
    heap.pop();
    if (e.round != chosen.size()) {
      std::size_t gain = 0;
      for (std::uint32_t v : sees[e.index]) gain += covered[v] == 0 ? 1 : 0;
      if (gain > 0) heap.push({gain, e.index, chosen.size()});
      continue;
    }
    for (std::uint32_t v : sees[e.index]) covered[v] = 1;
    count += e.gain;
    chosen.emplace_back(e.index, e.gain);
  }
  return chosen;
}

}  // namespace

void OracleParams::validate() const {
  auto bad = [](const std::string& what) { throw ParameterError("oracle: " + what); };
  if (!(coverage_goal > 0.0 && coverage_goal <= 1.0)) bad("coverage_goal must be in (0, 1]");
  if (!(position_spacing_m > 0.0 && std::isfinite(position_spacing_m))) {
    bad("position_spacing_m must be positive and finite");
  }
  if (yaws < 1 || yaws > 360) bad("yaws must be in [1, 360]");
  if (pixel_stride < 1 || pixel_stride > 4096) bad("pixel_stride must be in [1, 4096]");
}

std::vector<Eigen::Vector2d> oraclePath(const GroundTruth& truth, const Eigen::Vector2d& from,
                                        const Eigen::Vector2d& to) {
  if (!truth.reachable(from) || !truth.reachable(to)) return {};
  if (from == to) return {from};
  Eigen::Vector2i cf, ct;
  if (!joinCell(truth, from, &cf) || !joinCell(truth, to, &ct)) return {};
  const OracleGrid grid(truth, cf);
  const int s = grid.linear(cf), t = grid.linear(ct);
  if (t < 0) return {};
  const CostField field = grid.dijkstra(s, t);
  if (!std::isfinite(field.cost[t])) return {};
  std::vector<int> cells;
  for (int i = t; i >= 0; i = field.parent[i]) cells.push_back(i);
  std::vector<Eigen::Vector2d> path{from};
  auto add = [&path](const Eigen::Vector2d& p) {
    if (p != path.back()) path.push_back(p);
  };
  for (auto it = cells.rbegin(); it != cells.rend(); ++it) add(grid.centre(*it));
  add(to);
  return path;
}

OraclePlan planOracle(const World& world, const WorldTracer& tracer, const GroundTruth& truth,
                      const DepthSensorSpec& sensor, double sensor_height_m, const OracleParams& params,
                      bool threaded) {
  params.validate();
  sensor.validate();
  if (!(sensor_height_m > 0.0 && std::isfinite(sensor_height_m))) {
    throw ParameterError("oracle: sensor_height_m must be positive and finite");
  }
  OraclePlan plan;
  const std::vector<Index3>& observable = truth.observable();
  Eigen::Vector2i start_cell;
  if (observable.empty() || !truth.reachable(world.start) || !joinCell(truth, world.start, &start_cell)) return plan;
  const OracleGrid grid(truth, start_cell);

  // 1. Candidate positions: multiples of the spacing over the start's connected free space.
  const double s = params.position_spacing_m;
  const Eigen::Vector2d lo = grid.minCorner(), hi = grid.maxCorner();
  const double fx0 = std::ceil(lo.x() / s), fx1 = std::floor(hi.x() / s);
  const double fy0 = std::ceil(lo.y() / s), fy1 = std::floor(hi.y() / s);
  const double grid_poses = std::max(0.0, fx1 - fx0 + 1) * std::max(0.0, fy1 - fy0 + 1) * params.yaws;
  if (!(std::isfinite(fx0) && std::isfinite(fx1) && std::isfinite(fy0) && std::isfinite(fy1)) ||
      grid_poses > kMaxCandidatePoses) {
    throw LimitError("oracle: the candidate grid would exceed " +
                     std::to_string(static_cast<long long>(kMaxCandidatePoses)) +
                     " poses; raise position_spacing_m or lower yaws");
  }
  const long long ix0 = std::llround(fx0), ix1 = std::llround(fx1);
  const long long iy0 = std::llround(fy0), iy1 = std::llround(fy1);
  std::vector<Site> positions;
  for (long long iy = iy0; iy <= iy1; ++iy) {
    for (long long ix = ix0; ix <= ix1; ++ix) {
      const Eigen::Vector2d p(static_cast<double>(ix) * s, static_cast<double>(iy) * s);
      Eigen::Vector2i c;
      if (!truth.reachable(p) || !joinCell(truth, p, &c) || grid.linear(c) < 0) continue;
      positions.push_back({p, grid.linear(c)});
    }
  }
  const std::size_t yaws = static_cast<std::size_t>(params.yaws);
  plan.candidates = positions.size() * yaws;
  if (plan.candidates == 0) return plan;

  // 2. The observable voxels each pose sees, as sorted indices into `observable`.
  const std::vector<Eigen::Vector3d> rays = sensorRays(sensor, params.pixel_stride);
  const double res = truth.params().resolution_m;
  const double z = world.floor_z + sensor_height_m;
  auto yawOf = [&](std::size_t k) { return static_cast<double>(k) * 2.0 * std::numbers::pi / static_cast<double>(yaws); };
  std::vector<std::vector<std::uint32_t>> sees(plan.candidates);
  forRanges(plan.candidates, 4, threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t pose = begin; pose < end; ++pose) {
      const Eigen::Vector3d origin(positions[pose / yaws].xy.x(), positions[pose / yaws].xy.y(), z);
      const double yaw = yawOf(pose % yaws), c = std::cos(yaw), sn = std::sin(yaw);
      std::vector<std::uint32_t>& out = sees[pose];
      Index3 last(std::numeric_limits<int>::min(), 0, 0);
      for (const Eigen::Vector3d& r : rays) {
        const Eigen::Vector3d d(c * r.x() - sn * r.y(), sn * r.x() + c * r.y(), r.z());
        const double t = tracer.cast(origin, d, sensor.range_m);
        if (!std::isfinite(t)) continue;
        const Eigen::Vector3d p = origin + d * (t + kHitNudgeM);
        const Index3 v(static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
                       static_cast<int>(std::floor(p.z() / res)));
        if (v == last) continue;
        last = v;
        const auto it = std::lower_bound(observable.begin(), observable.end(), v, lexLess);
        if (it != observable.end() && *it == v) out.push_back(static_cast<std::uint32_t>(it - observable.begin()));
      }
      std::sort(out.begin(), out.end());
      out.erase(std::unique(out.begin(), out.end()), out.end());
      out.shrink_to_fit();
    }
  });

  // 3. Greedy cover.
  const auto chosen = greedyCover(sees, observable.size(), params.coverage_goal);
  std::size_t covered = 0;
  for (const auto& [pose, gain] : chosen) covered += gain;
  plan.predicted_coverage = static_cast<double>(covered) / static_cast<double>(observable.size());
  if (chosen.empty()) return plan;

  // 4. The open tour from the start: node 0 the start, node k + 1 the k-th chosen view.
  std::vector<Site> nodes{{world.start, grid.linear(start_cell)}};
  for (const auto& [pose, gain] : chosen) nodes.push_back(positions[pose / yaws]);
  const std::size_t m = nodes.size();
  std::vector<double> cost(m * m, 0.0);
  // Row i is costed from node i's field for the nodes after it and mirrored, so the matrix is symmetric.
  forRanges(m - 1, 1, threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const CostField field = grid.dijkstra(nodes[i].cell);
      for (std::size_t j = i + 1; j < m; ++j) {
        cost[i * m + j] = cost[j * m + i] = siteCost(grid, nodes[i], field, nodes[j]);
      }
    }
  });
  const TourResult tour = solveOpenTour(cost, static_cast<int>(chosen.size()));
  plan.tour_length_m = tour.cost;
  plan.greedy_order.assign(chosen.size(), 0);
  for (std::size_t k = 0; k < tour.order.size(); ++k) {
    const std::size_t g = static_cast<std::size_t>(tour.order[k]);
    const std::size_t pose = chosen[g].first;
    plan.views.push_back({positions[pose / yaws].xy, yawOf(pose % yaws), chosen[g].second});
    plan.greedy_order[g] = k;
  }
  return plan;
}

}  // namespace surfront
