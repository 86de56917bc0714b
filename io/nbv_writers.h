// The next-best-view planner's result as JSON (schema in docs/cli.md).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <surfront/planner/planner.h>

namespace surfront {

// The planner's result as `surfront nbv` writes it, for the decision from `pose` with `params`:
// {method, seed, pose, floor_z_m, floor_estimated, reason, views (best first: position [x, y, z], yaw,
// I, C, U, I_raw, cost_m, target, visible ids; the best also has path: [[x, y], ...]),
// representatives ({id, p}), timings_ms, counts, params}.
[[nodiscard]] nlohmann::json nbvResultJson(const NbvResult& result, const std::vector<ViewTarget>& targets,
                                           const RobotPose& pose, const NbvParams& params,
                                           const std::string& method, std::uint64_t seed);

}  // namespace surfront
