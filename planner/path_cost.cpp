#include <surfront/planner/path_cost.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <queue>
#include <utility>

namespace surfront {

PathCostField::PathCostField(const GroundMap& ground, const Eigen::Vector2i& start, double radius_m)
    : ground_(&ground), start_(start) {
  const int w = ground.width(), h = ground.height();
  cost_.assign(static_cast<std::size_t>(w) * h, std::numeric_limits<double>::infinity());
  parent_.assign(cost_.size(), -1);
  if (!ground.inside(start.x(), start.y())) return;
  std::vector<std::uint8_t> free(cost_.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) free[ground.linear(x, y)] = ground.inCFree(x, y, radius_m) ? 1 : 0;
  const double res = ground.resolution(), diag = std::sqrt(2.0) * res;
  using Entry = std::pair<double, std::int32_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
  const std::int32_t s = ground.linear(start.x(), start.y());
  cost_[s] = 0;
  queue.emplace(0.0, s);
  while (!queue.empty()) {
    const auto [c, i] = queue.top();
    queue.pop();
    if (c > cost_[i]) continue;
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
        if (nc < cost_[j]) {
          cost_[j] = nc;
          parent_[j] = i;
          queue.emplace(nc, j);
        }
      }
    }
  }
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

}  // namespace surfront
