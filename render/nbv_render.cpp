#include <surfront/render/nbv_render.h>

#include <algorithm>
#include <cmath>

namespace surfront {

RgbCanvas renderNbv(const NbvResult& r, const std::vector<ViewTarget>& targets, const RobotPose& pose) {
  const GroundMap& g = r.ground;
  const int longest = std::max({1, g.width(), g.height()});
  const int s = std::clamp(1200 / longest, 1, 8);
  RgbCanvas c(std::max(1, g.width()) * s, std::max(1, g.height()) * s, {160, 160, 160});
  for (int cy = 0; cy < g.height(); ++cy) {
    for (int cx = 0; cx < g.width(); ++cx) {
      const GroundCell k = g.cell(cx, cy);
      if (k == GroundCell::kUnknown) continue;
      const Rgb col = k == GroundCell::kObstacle ? Rgb{40, 40, 40} : Rgb{235, 235, 235};
      const int py = (g.height() - 1 - cy) * s;
      c.fillRect(cx * s, py, cx * s + s - 1, py + s - 1, col);
    }
  }
  // World metres to pixels (north up).
  const double res = g.resolution();
  const Eigen::Vector2d o = g.cellCentre(0, 0) - Eigen::Vector2d::Constant(0.5 * res);
  auto px = [&](double x) { return (x - o.x()) / res * s; };
  auto py = [&](double y) { return (g.height() - (y - o.y()) / res) * s; };
  const double pix_per_m = s / res;
  auto arrow = [&](const SensorPose& p, double len_m, Rgb col, double thick, double head) {
    const double x0 = px(p.position_m.x()), y0 = py(p.position_m.y());
    c.arrow(x0, y0, x0 + len_m * pix_per_m * std::cos(p.yaw_rad), y0 - len_m * pix_per_m * std::sin(p.yaw_rad), col,
            thick, head);
  };
  for (std::size_t i = 1; i < r.path.size(); ++i) {
    c.line(px(r.path[i - 1].x()), py(r.path[i - 1].y()), px(r.path[i].x()), py(r.path[i].y()), {255, 140, 0},
           std::max(2.0, 0.5 * s));
  }
  for (const ViewTarget& t : targets) c.disc(px(t.p.x()), py(t.p.y()), std::max(2.0, 0.8 * s), {220, 30, 30});
  // The tour (planner.mode=tour): its stops in order, joined by thin purple lines from the robot.
  for (std::size_t i = 0; i < r.tour.size(); ++i) {
    const Eigen::Vector3d& a = i == 0 ? pose.position_m : r.tour[i - 1].position_m;
    const Eigen::Vector3d& b = r.tour[i].position_m;
    c.line(px(a.x()), py(a.y()), px(b.x()), py(b.y()), {150, 60, 190}, std::max(1.0, 0.25 * s));
  }
  for (std::size_t i = 1; i < r.views.size(); ++i) arrow(r.views[i].pose, 0.4, {40, 90, 220}, std::max(1.0, 0.3 * s), std::max(4.0, 1.5 * s));
  if (!r.views.empty()) arrow(r.views[0].pose, 0.9, {20, 170, 40}, std::max(2.0, 0.8 * s), std::max(8.0, 3.0 * s));
  c.disc(px(pose.position_m.x()), py(pose.position_m.y()), std::max(3.0, 1.5 * s), {0, 0, 0});
  arrow(pose, 0.5, {0, 0, 0}, std::max(1.0, 0.4 * s), std::max(5.0, 2.0 * s));
  return c;
}

}  // namespace surfront
