#include <surfront/planner/view_sampler.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <optional>

#include <surfront/core/mt19937_64.h>
#include <surfront/core/parallel.h>

namespace surfront {

namespace {

// Below this the projected viewing direction is noise (a vertical s on a wall's top rim).
constexpr double kMinDirXy = 1e-3;
// Targets evaluated per parallel batch: fixed, so that which targets get evaluated does not depend on
// the thread count (only results up to the n_q-th accepted view are used either way).
constexpr std::size_t kBatch = 32;

[[nodiscard]] double wrapAngle(double a) { return std::remainder(a, 2.0 * std::numbers::pi); }

// 53 random bits to [0, 1): written out, not std::uniform_real_distribution, whose algorithm the
// standard leaves to the library, so the views are the same with any standard library.
[[nodiscard]] double unitDraw(Mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

struct Draw {
  double l = 0, theta = 0;
};

struct TargetOutcome {
  std::optional<SampledView> view;
  std::vector<ViewSample> samples;
};

// Counts over rectangles of a width x height grid (a summed-area table) of the cells where
// acceptable(cx, cy) holds: for the sampler, the cells where a sample can be accepted. A target with
// no such cell within reach of its samples gets no view whatever its draws, so it need not be
// evaluated: on a real map most targets are skipped this way.
class AcceptableCells {
 public:
  template <class Acceptable>
  AcceptableCells(int width, int height, Acceptable&& acceptable)
      : width_(width),
        height_(height),
        sum_(static_cast<std::size_t>(width_ + 1) * static_cast<std::size_t>(height_ + 1), 0) {
    for (int cy = 0; cy < height_; ++cy) {
      std::int32_t row = 0;
      for (int cx = 0; cx < width_; ++cx) {
        row += acceptable(cx, cy) ? 1 : 0;
        at(cx + 1, cy + 1) = at(cx + 1, cy) + row;
      }
    }
  }

  // Whether any such cell has cx in [x0, x1] and cy in [y0, y1] (clipped to the grid).
  [[nodiscard]] bool any(int x0, int y0, int x1, int y1) const {
    x0 = std::max(x0, 0), y0 = std::max(y0, 0);
    x1 = std::min(x1, width_ - 1), y1 = std::min(y1, height_ - 1);
    if (x0 > x1 || y0 > y1) return false;
    return at(x1 + 1, y1 + 1) - at(x0, y1 + 1) - at(x1 + 1, y0) + at(x0, y0) > 0;
  }

 private:
  [[nodiscard]] std::int32_t& at(int x, int y) { return sum_[static_cast<std::size_t>(y) * (width_ + 1) + x]; }
  [[nodiscard]] std::int32_t at(int x, int y) const { return sum_[static_cast<std::size_t>(y) * (width_ + 1) + x]; }

  int width_, height_;
  std::vector<std::int32_t> sum_;  // (width + 1) x (height + 1), zero first row and column
};

}  // namespace

bool inRange(const Eigen::Vector3d& sensor, const Eigen::Vector3d& p, const SensorModel& m) {
  return (p - sensor).squaredNorm() <= m.range_m * m.range_m;
}

bool inVerticalFov(const Eigen::Vector3d& sensor, const Eigen::Vector3d& p, const SensorModel& m) {
  const Eigen::Vector3d d = p - sensor;
  return std::abs(std::atan2(d.z(), d.head<2>().norm())) <= 0.5 * m.fov_v_rad;
}

bool inHorizontalFov(const SensorPose& pose, const Eigen::Vector3d& p, const SensorModel& m) {
  const Eigen::Vector3d d = p - pose.position_m;
  if (d.head<2>().squaredNorm() == 0) return true;  // straight above or below: the vertical test decides
  return std::abs(wrapAngle(std::atan2(d.y(), d.x()) - pose.yaw_rad)) <= 0.5 * m.fov_h_rad + 1e-9;
}

bool seesTarget(const SensorPose& pose, const ViewTarget& t, const SensorModel& m, const Visibility& visibility) {
  return inRange(pose.position_m, t.p, m) && inVerticalFov(pose.position_m, t.p, m) &&
         inHorizontalFov(pose, t.p, m) && visibility.visible(pose.position_m.cast<float>(), t.voxel);
}

TargetGrid::TargetGrid(const std::vector<ViewTarget>& targets, double max_radius_m) {
  // 0.1 % above the radius: two points at most max_radius_m apart then lie in neighbouring cells
  // whatever the rounding of p / cell.
  inv_cell_ = 1.0 / (std::max(max_radius_m, 1e-6) * 1.001);
  points_.reserve(targets.size());
  for (const ViewTarget& t : targets) points_.push_back(t.p);
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(targets.size());
  for (std::uint32_t i = 0; i < targets.size(); ++i) keyed[i] = {packBlockIndex(cellOf(points_[i])), i};
  std::sort(keyed.begin(), keyed.end());
  order_.resize(keyed.size());
  for (std::size_t i = 0; i < keyed.size(); ++i) order_[i] = keyed[i].second;
  for (std::size_t begin = 0; begin < keyed.size();) {
    std::size_t end = begin + 1;
    while (end < keyed.size() && keyed[end].first == keyed[begin].first) ++end;
    cells_.emplace(keyed[begin].first, std::make_pair(static_cast<std::uint32_t>(begin), static_cast<std::uint32_t>(end)));
    begin = end;
  }
}

Index3 TargetGrid::cellOf(const Eigen::Vector3d& p) const {
  // Clamped to packBlockIndex's range (a target 10^6 cells away is never within a query's radius
  // of a real one, and non-finite coordinates land in a corner cell).
  constexpr double kLim = (1 << 20) - 2;
  Index3 c;
  for (int a = 0; a < 3; ++a) {
    const double v = std::floor(p[a] * inv_cell_);
    c[a] = static_cast<int>(v >= -kLim && v <= kLim ? v : (v > 0 ? kLim : -kLim));
  }
  return c;
}

void TargetGrid::within(const Eigen::Vector3d& q, double r2, std::vector<std::uint32_t>* out) const {
  const std::size_t first = out->size();
  const Index3 c = cellOf(q);
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        auto it = cells_.find(packBlockIndex(c + Index3(dx, dy, dz)));
        if (it == cells_.end()) continue;
        for (std::uint32_t k = it->second.first; k < it->second.second; ++k) {
          const std::uint32_t i = order_[k];
          if ((points_[i] - q).squaredNorm() <= r2) out->push_back(i);
        }
      }
    }
  }
  std::sort(out->begin() + static_cast<std::ptrdiff_t>(first), out->end());
}

GroundViewSampler::GroundViewSampler(const GroundMap& ground, const PathCostField& paths,
                                     const Visibility& visibility, const GroundSamplerParams& params,
                                     bool threaded)
    : ground_(&ground), paths_(&paths), visibility_(&visibility), params_(params), threaded_(threaded) {}

std::vector<std::uint32_t> GroundViewSampler::order(const std::vector<ViewTarget>& targets,
                                                    const Eigen::Vector3d& sensor) {
  std::vector<std::uint32_t> idx(targets.size());
  std::iota(idx.begin(), idx.end(), 0U);
  std::vector<double> d2(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) d2[i] = (targets[i].p - sensor).squaredNorm();
  std::stable_sort(idx.begin(), idx.end(), [&](std::uint32_t a, std::uint32_t b) { return d2[a] < d2[b]; });
  return idx;
}

std::vector<SampledView> GroundViewSampler::sample(const std::vector<ViewTarget>& targets,
                                                   const Eigen::Vector3d& sensor, std::uint64_t seed,
                                                   std::vector<ViewSample>* samples) const {
  const GroundSamplerParams& P = params_;
  const std::vector<std::uint32_t> sorted = order(targets, sensor);
  const double z = sensorZ();
  const Eigen::Vector3d sensor_xy0(sensor.x(), sensor.y(), 0.0);
  const double neighbour_r2 = 9.0 * P.sigma_m * P.sigma_m;
  const double half_h = 0.5 * P.sensor.fov_h_rad;
  const std::size_t n_w = static_cast<std::size_t>(P.n_w);

  const double two_sigma2 = 2.0 * P.sigma_m * P.sigma_m;
  // The unit floor direction the samples of f spread around (+-theta_b): its view direction, else
  // the direction from f to the sensor.
  auto baseDirection = [&](const ViewTarget& f) {
    Eigen::Vector2d dir = f.view_dir.head<2>();
    if (dir.norm() < kMinDirXy) dir = (sensor_xy0 - Eigen::Vector3d(f.p.x(), f.p.y(), 0)).head<2>();
    if (dir.norm() < kMinDirXy) dir = Eigen::Vector2d(1, 0);  // the sensor stands on f: any side
    dir.normalize();
    return dir;
  };
  // Neighbours of f for the yaw: within 3 sigma of f (f excluded), ascending index, so the weighted
  // sum below adds them in the same order as a scan over every target would.
  const TargetGrid grid(targets, 3.0 * P.sigma_m);
  const bool diagnostics = samples != nullptr;
  // The checks of a sample's cell: room for the robot (only then is one of the n_w_test visibility
  // tests spent on it), and a view there in C_free and reachable.
  auto roomy = [&](int cx, int cy) {
    return ground_->inside(cx, cy) && ground_->clearance(cx, cy) >= P.robot_radius_m;
  };
  auto freeAndReachable = [&](int cx, int cy) {
    return ground_->inCFree(cx, cy, P.robot_radius_m) && paths_->reachable(cx, cy);
  };

  // Everything that depends on the target and its pre-drawn numbers only.
  //
  // Which samples spend one of the n_w_test visibility tests depends on the clearance alone, and a
  // tested sample is accepted only when it is visible, its cell is in C_free and reachable, and f is
  // in the horizontal FOV of the weighted yaw. Without diagnostics the cheap C_free and reachability
  // lookups therefore come first and the rays (the visibility test, the yaw's neighbour rays) are
  // cast for the samples that can still be accepted only: the same views as the checks in the
  // order of Alg. 1, which `samples` records (outcomes and yaws) when it is given.
  auto evaluate = [&](std::uint32_t ti, const Draw* draws) {
    TargetOutcome out;
    const ViewTarget& f = targets[ti];
    const Eigen::Vector2d dir = baseDirection(f);
    const double base = std::atan2(dir.y(), dir.x());
    std::vector<std::uint32_t> near;
    std::vector<double> omega;
    bool have_near = false;
    auto weightedYaw = [&](const Eigen::Vector3d& w) {
      if (!have_near) {
        grid.within(f.p, neighbour_r2, &near);
        std::erase(near, ti);
        omega.reserve(near.size());
        for (std::uint32_t j : near) omega.push_back(std::exp(-(targets[j].p - f.p).squaredNorm() / two_sigma2));
        have_near = true;
      }
      // N_{f,w,visible}: f and its visible neighbours, each weighted by closeness to f.
      const Eigen::Vector2d to_f = (f.p - w).head<2>();
      const double az_f = std::atan2(to_f.y(), to_f.x());
      Eigen::Vector2d sum = to_f.normalized();  // omega(f) = 1
      for (std::size_t k = 0; k < near.size(); ++k) {
        const ViewTarget& g = targets[near[k]];
        const Eigen::Vector2d to_g = (g.p - w).head<2>();
        if (to_g.squaredNorm() == 0) continue;
        if (std::abs(wrapAngle(std::atan2(to_g.y(), to_g.x()) - az_f)) > half_h) continue;
        if (!inRange(w, g.p, P.sensor) || !inVerticalFov(w, g.p, P.sensor)) continue;
        if (!visibility_->visible(w.cast<float>(), g.voxel)) continue;
        sum += omega[k] * to_g.normalized();
      }
      // The mean of unit vectors within +-fov_h/2 of to_f stays within it; the sum's scale is irrelevant.
      return sum.squaredNorm() > 0 ? std::atan2(sum.y(), sum.x()) : az_f;
    };
    // The horizontal distances at which f is in range and in the vertical field of view: with
    // feasible_distance, the draws' l in [r_min, r_max] is mapped onto them, so that no test is spent
    // where f cannot be seen (a floor target nearer than about 1.3 m, the top of a wall farther than
    // the range allows).
    double l_lo = P.r_min_m, l_hi = P.r_max_m;
    if (P.feasible_distance) {
      const double dz = std::abs(f.p.z() - z);
      const double range2 = P.sensor.range_m * P.sensor.range_m - dz * dz;
      l_lo = std::max(P.r_min_m, dz / std::tan(0.5 * P.sensor.fov_v_rad));
      l_hi = std::min(P.r_max_m, range2 > 0 ? std::sqrt(range2) : -1.0);
      if (!(l_lo <= l_hi)) return out;  // f cannot be in view from the floor at any distance
    }
    const double l_scale = P.r_max_m > P.r_min_m ? (l_hi - l_lo) / (P.r_max_m - P.r_min_m) : 0.0;
    int tests = 0;
    for (std::size_t k = 0; k < n_w && tests < P.n_w_test; ++k) {
      const double a = base + draws[k].theta;
      const double l = l_lo + (draws[k].l - P.r_min_m) * l_scale;
      ViewSample s;
      s.target = ti;
      s.w = Eigen::Vector3d(f.p.x() + l * std::cos(a), f.p.y() + l * std::sin(a), z);
      const Eigen::Vector2i c = ground_->cellOf(s.w.x(), s.w.y());
      if (!roomy(c.x(), c.y())) {
        s.outcome = ViewSample::Outcome::kTooClose;
        if (diagnostics) out.samples.push_back(s);
        continue;
      }
      ++tests;
      const bool free = freeAndReachable(c.x(), c.y());
      if (!diagnostics && !free) continue;  // rejected whether visible or not
      if (!inRange(s.w, f.p, P.sensor) || !inVerticalFov(s.w, f.p, P.sensor) ||
          !visibility_->visible(s.w.cast<float>(), f.voxel)) {
        s.outcome = ViewSample::Outcome::kNotVisible;
        if (diagnostics) out.samples.push_back(s);
        continue;
      }
      s.yaw_rad = weightedYaw(s.w);
      const SensorPose pose{s.w, s.yaw_rad};
      if (!free || !inHorizontalFov(pose, f.p, P.sensor)) {
        s.outcome = ViewSample::Outcome::kNotFree;
        if (diagnostics) out.samples.push_back(s);
        continue;
      }
      s.outcome = ViewSample::Outcome::kAccepted;
      if (diagnostics) out.samples.push_back(s);
      out.view = SampledView{pose, ti};
      break;  // Alg. 1 line 21: next f
    }
    return out;
  };

  // Without diagnostics, targets none of whose samples can land on an acceptable cell are skipped. A
  // sample lies in the annular sector l in [r_min, r_max], directions within theta_b of the base
  // direction; its bounding box is that of the sector's four corners and of its points along the axis
  // directions it contains, plus one cell for rounding.
  std::optional<AcceptableCells> acceptable;
  if (!diagnostics) {
    acceptable.emplace(ground_->width(), ground_->height(),
                       [&](int cx, int cy) { return roomy(cx, cy) && freeAndReachable(cx, cy); });
  }
  const double cos_b = std::cos(P.theta_b_rad), sin_b = std::sin(P.theta_b_rad);
  auto canGetView = [&](const ViewTarget& f) {
    const Eigen::Vector2d d = baseDirection(f);
    Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    auto include = [&](const Eigen::Vector2d& u) {  // a unit direction of the sector
      lo = lo.cwiseMin(P.r_min_m * u).cwiseMin(P.r_max_m * u);
      hi = hi.cwiseMax(P.r_min_m * u).cwiseMax(P.r_max_m * u);
    };
    include(Eigen::Vector2d(d.x() * cos_b - d.y() * sin_b, d.x() * sin_b + d.y() * cos_b));
    include(Eigen::Vector2d(d.x() * cos_b + d.y() * sin_b, d.y() * cos_b - d.x() * sin_b));
    for (const Eigen::Vector2d& axis : {Eigen::Vector2d(1, 0), Eigen::Vector2d(0, 1), Eigen::Vector2d(-1, 0),
                                        Eigen::Vector2d(0, -1)}) {
      if (axis.dot(d) >= cos_b || P.theta_b_rad >= std::numbers::pi) include(axis);
    }
    const Eigen::Vector2i c0 = ground_->cellOf(f.p.x() + lo.x(), f.p.y() + lo.y());
    const Eigen::Vector2i c1 = ground_->cellOf(f.p.x() + hi.x(), f.p.y() + hi.y());
    return acceptable->any(c0.x() - 1, c0.y() - 1, c1.x() + 1, c1.y() + 1);
  };

  Mt19937_64 rng(seed);
  std::vector<SampledView> views;
  std::vector<Draw> draws;
  std::vector<std::uint32_t> batch;  // the targets evaluated together
  std::vector<TargetOutcome> outcomes;
  for (std::size_t next = 0; next < sorted.size() && views.size() < static_cast<std::size_t>(P.n_q);) {
    batch.clear();
    draws.clear();
    for (; next < sorted.size() && batch.size() < kBatch; ++next) {
      if (acceptable && !canGetView(targets[sorted[next]])) {
        rng.discard(2 * n_w);  // its draws, unused, so the next target's are the same
        continue;
      }
      batch.push_back(sorted[next]);
      for (std::size_t k = 0; k < n_w; ++k) {
        Draw d;
        d.l = P.r_min_m + (P.r_max_m - P.r_min_m) * unitDraw(rng);
        d.theta = P.theta_b_rad * (2.0 * unitDraw(rng) - 1.0);
        draws.push_back(d);
      }
    }
    outcomes.assign(batch.size(), {});
    auto run = [&](std::size_t i) { outcomes[i] = evaluate(batch[i], draws.data() + i * n_w); };
    if (threaded_) {
      parallelFor(std::size_t{0}, batch.size(), run);
    } else {
      for (std::size_t i = 0; i < batch.size(); ++i) run(i);
    }
    for (auto& o : outcomes) {
      if (views.size() >= static_cast<std::size_t>(P.n_q)) break;
      if (samples) samples->insert(samples->end(), o.samples.begin(), o.samples.end());
      if (o.view) views.push_back(*o.view);
    }
  }
  return views;
}

}  // namespace surfront
