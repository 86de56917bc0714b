// Outputs of the next-best-view planner: the views JSON (schema in the README) and a top-down PNG like
// the paper's Fig. 12.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../engine/planner.h"
#include "png_writer.h"

namespace surfront {

// {method, seed, pose, floor_z_m, floor_estimated, reason, views (best first: position [x, y, z], yaw,
// I, C, U, I_raw, cost_m, target, visible ids; the best also has path: [[x, y], ...]),
// representatives ({id, p}), timings_ms, counts, params}.
[[nodiscard]] nlohmann::json nbvResultJson(const NbvResult& result, const std::vector<ViewTarget>& targets,
                                           const RobotPose& pose, const NbvParams& params,
                                           const std::string& method, std::uint64_t seed);

// Top-down render: ground map (obstacle dark, traversable light, unknown grey), targets (red dots),
// candidate views (small blue arrows), the best view (large green arrow), the path (orange) and the
// robot (black). About 1200 pixels on the long side, at most 8 pixels per cell.
[[nodiscard]] RgbCanvas renderNbv(const NbvResult& result, const std::vector<ViewTarget>& targets,
                                  const RobotPose& pose);

}  // namespace surfront
