// A top-down picture of a next-best-view decision, like the paper's Fig. 12.
#pragma once

#include <vector>

#include <surfront/planner/planner.h>
#include <surfront/render/png_writer.h>

namespace surfront {

// Top-down render: ground map (obstacle dark, traversable light, unknown grey), targets (red dots),
// candidate views (small blue arrows), the best view (large green arrow), the path (orange), the tour's
// stops in order (thin purple lines) and the robot (black). About 1200 pixels on the long side, at most 8 pixels per cell.
[[nodiscard]] RgbCanvas renderNbv(const NbvResult& result, const std::vector<ViewTarget>& targets,
                                  const RobotPose& pose);

}  // namespace surfront
