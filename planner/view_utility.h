// Utility of candidate views (paper §IV-B; docs/design.md §6): U = gamma I - (1 - gamma) C with I the
// information gain and C the path cost, each normalised by its maximum over the candidates.
#pragma once

#include <cstdint>
#include <vector>

#include <surfront/planner/view_sampler.h>

namespace surfront {

// Indices (into `targets`) of the targets `pose` sees: range, both FOV angles, unoccluded.
[[nodiscard]] std::vector<std::uint32_t> visibleTargets(const SensorPose& pose,
                                                        const std::vector<ViewTarget>& targets,
                                                        const SensorModel& sensor, const Visibility& visibility);
// The same, looking only at the targets `grid` (built over `targets` with a radius of at least
// sensor.range_m) finds in range.
[[nodiscard]] std::vector<std::uint32_t> visibleTargets(const SensorPose& pose,
                                                        const std::vector<ViewTarget>& targets,
                                                        const TargetGrid& grid, const SensorModel& sensor,
                                                        const Visibility& visibility);

// Eq. 1's numerator: the frontier length of the visible targets.
[[nodiscard]] double visibleLength(const std::vector<std::uint32_t>& visible, const std::vector<ViewTarget>& targets);

// A candidate view with its information gain and cost, raw and normalised, and its utility.
struct ScoredView {
  SensorPose pose;
  std::uint32_t target = 0;            // index of the target it was sampled for
  double info_raw = 0.0;               // visible length (m) or Unknown voxel count (ray-cast gain)
  double cost_m = 0.0;                 // path length from the robot
  double info = 0.0, cost = 0.0;       // normalised by the maxima over the candidates
  double utility = 0.0;                // gamma info - (1 - gamma) cost
  std::vector<std::uint32_t> visible;  // target indices
};

// Normalises I and C (a maximum of 0 leaves them 0), computes U and sorts best first; equal U keeps
// the input order, so the ranking is deterministic.
void rankViews(std::vector<ScoredView>& views, double gamma);

}  // namespace surfront
