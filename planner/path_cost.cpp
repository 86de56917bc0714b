#include <surfront/planner/path_cost.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <queue>
#include <utility>

#include <surfront/core/parallel.h>

namespace surfront {

namespace {

// The cells of C_free, by GroundMap::linear().
std::vector<std::uint8_t> cFreeMask(const GroundMap& ground, double radius_m) {
  std::vector<std::uint8_t> free(ground.cellCount());
  for (int y = 0; y < ground.height(); ++y)
    for (int x = 0; x < ground.width(); ++x) free[ground.linear(x, y)] = ground.inCFree(x, y, radius_m) ? 1 : 0;
  return free;
}

// PathCostField's Dijkstra from the cell of linear index s over the cells with free[i] != 0: `cost`
// (+infinity everywhere on entry) receives the costs, `parent` (-1 everywhere; null when not wanted)
// the predecessors. With `wanted` (per cell, nonzero for the cells whose costs are needed, `n_wanted`
// of them) it stops once all of those are settled: their costs are final, other cells' may be too high.
void costsFrom(const GroundMap& ground, const std::vector<std::uint8_t>& free, std::int32_t s,
               std::vector<double>& cost, std::int32_t* parent, const std::vector<std::uint8_t>* wanted = nullptr,
               std::size_t n_wanted = 0) {
  const int w = ground.width(), h = ground.height();
  const double res = ground.resolution(), diag = std::sqrt(2.0) * res;
  using Entry = std::pair<double, std::int32_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
  cost[s] = 0;
  queue.emplace(0.0, s);
  while (!queue.empty()) {
    const auto [c, i] = queue.top();
    queue.pop();
    if (c > cost[i]) continue;
    if (wanted != nullptr && (*wanted)[i] && --n_wanted == 0) return;
    const int x = i % w, y = i / w;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const int nx = x + dx, ny = y + dy;
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const std::int32_t j = ground.linear(nx, ny);
        if (!free[j]) continue;
        if (dx != 0 && dy != 0 && (!free[ground.linear(x + dx, y)] || !free[ground.linear(x, y + dy)])) continue;
        const double nc = c + (dx != 0 && dy != 0 ? diag : res);
        if (nc < cost[j]) {
          cost[j] = nc;
          if (parent != nullptr) parent[j] = i;
          queue.emplace(nc, j);
        }
      }
    }
  }
}

}  // namespace

PathCostField::PathCostField(const GroundMap& ground, const Eigen::Vector2i& start, double radius_m)
    : ground_(&ground), start_(start) {
  cost_.assign(ground.cellCount(), std::numeric_limits<double>::infinity());
  parent_.assign(cost_.size(), -1);
  if (!ground.inside(start.x(), start.y())) return;
  costsFrom(ground, cFreeMask(ground, radius_m), ground.linear(start.x(), start.y()), cost_, parent_.data());
}

bool PathCostField::reachable(int cx, int cy) const { return std::isfinite(cost(cx, cy)); }

double PathCostField::cost(int cx, int cy) const {
  if (ground_ == nullptr || !ground_->inside(cx, cy)) return std::numeric_limits<double>::infinity();
  return cost_[ground_->linear(cx, cy)];
}

std::vector<Eigen::Vector2d> PathCostField::path(int cx, int cy) const {
  std::vector<Eigen::Vector2d> out;
  if (!reachable(cx, cy)) return out;
  const int w = ground_->width();
  for (std::int32_t i = ground_->linear(cx, cy); i >= 0; i = parent_[i]) out.push_back(ground_->cellCentre(i % w, i / w));
  std::reverse(out.begin(), out.end());
  return out;
}

std::vector<double> pathCostMatrix(const GroundMap& ground, std::span<const Eigen::Vector2i> cells, double radius_m,
                                   bool threaded) {
  // The rows share one C_free mask: building it is a large part of a field's time where C_free is a
  // small part of the grid.
  const std::size_t n = cells.size();
  std::vector<double> matrix(n * n, std::numeric_limits<double>::infinity());
  if (n == 0) return matrix;
  const std::vector<std::uint8_t> free = cFreeMask(ground, radius_m);
  // Each row's Dijkstra stops once every reachable cell of the list is settled.
  std::vector<std::uint8_t> wanted(ground.cellCount(), 0);
  std::size_t n_wanted = 0;
  for (const Eigen::Vector2i& c : cells) {
    if (!ground.inside(c.x(), c.y())) continue;
    std::uint8_t& w = wanted[ground.linear(c.x(), c.y())];
    n_wanted += w == 0 ? 1 : 0;
    w = 1;
  }
  auto row = [&](std::size_t i) {
    double* out = matrix.data() + i * n;
    out[i] = 0.0;
    if (!ground.inside(cells[i].x(), cells[i].y())) return;
    std::vector<double> cost(ground.cellCount(), std::numeric_limits<double>::infinity());
    costsFrom(ground, free, ground.linear(cells[i].x(), cells[i].y()), cost, nullptr, &wanted, n_wanted);
    for (std::size_t j = 0; j < n; ++j) {
      const Eigen::Vector2i& c = cells[j];
      if (j != i && ground.inside(c.x(), c.y())) out[j] = cost[ground.linear(c.x(), c.y())];
    }
  };
  if (threaded) {
    parallelFor(std::size_t{0}, n, row);
  } else {
    for (std::size_t i = 0; i < n; ++i) row(i);
  }
  return matrix;
}

}  // namespace surfront
