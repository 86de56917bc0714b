#include <surfront/planner/view_utility.h>

#include <algorithm>

namespace surfront {

std::vector<std::uint32_t> visibleTargets(const SensorPose& pose, const std::vector<ViewTarget>& targets,
                                          const SensorModel& sensor, const Visibility& visibility) {
  std::vector<std::uint32_t> out;
  // The cheap frustum tests first: only targets inside it cost a ray.
  for (std::uint32_t i = 0; i < targets.size(); ++i) {
    const Eigen::Vector3d& p = targets[i].p;
    if (inRange(pose.position_m, p, sensor) && inVerticalFov(pose.position_m, p, sensor) &&
        inHorizontalFov(pose, p, sensor) && visibility.visible(pose.position_m.cast<float>(), targets[i].voxel)) {
      out.push_back(i);
    }
  }
  return out;
}

std::vector<std::uint32_t> visibleTargets(const SensorPose& pose, const std::vector<ViewTarget>& targets,
                                          const TargetGrid& grid, const SensorModel& sensor,
                                          const Visibility& visibility) {
  std::vector<std::uint32_t> out;
  // inRange's test, exactly: (p - sensor).squaredNorm() <= range^2.
  grid.within(pose.position_m, sensor.range_m * sensor.range_m, &out);
  std::erase_if(out, [&](std::uint32_t i) {
    const Eigen::Vector3d& p = targets[i].p;
    return !(inVerticalFov(pose.position_m, p, sensor) && inHorizontalFov(pose, p, sensor) &&
             visibility.visible(pose.position_m.cast<float>(), targets[i].voxel));
  });
  return out;
}

double visibleLength(const std::vector<std::uint32_t>& visible, const std::vector<ViewTarget>& targets) {
  double sum = 0;
  for (std::uint32_t i : visible) sum += targets[i].length_m;
  return sum;
}

void rankViews(std::vector<ScoredView>& views, double gamma) {
  double max_i = 0, max_c = 0;
  for (const auto& v : views) {
    max_i = std::max(max_i, v.info_raw);
    max_c = std::max(max_c, v.cost_m);
  }
  for (auto& v : views) {
    v.info = max_i > 0 ? v.info_raw / max_i : 0.0;
    v.cost = max_c > 0 ? v.cost_m / max_c : 0.0;
    v.utility = gamma * v.info - (1.0 - gamma) * v.cost;
  }
  std::stable_sort(views.begin(), views.end(),
                   [](const ScoredView& a, const ScoredView& b) { return a.utility > b.utility; });
}

}  // namespace surfront
