// Outputs of a mission (schemas in docs/cli.md): summary.json, steps.csv (one row per decision step),
// trajectory.csv (one row per scan).
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include <surfront/sim/mission.h>

namespace surfront {

// The summary: coverage (fraction of the observable surface), distance_m, time_s, compute_s, steps,
// termination and its detail, collisions, scans, and the parameters that shaped the run.
[[nodiscard]] nlohmann::json missionSummaryJson(const MissionResult& r, const MissionParams& p);
// The steps CSV: one header line, then one line per decision step. Detection stage times are columns
// named `<method>_<stage>_ms`; with compare_detectors the other method's columns follow.
[[nodiscard]] std::string missionStepsCsv(const MissionResult& r, const MissionParams& p);
// The trajectory CSV: a header line, then time_s, x, y, yaw, distance_m, coverage per scan.
[[nodiscard]] std::string missionTrajectoryCsv(const MissionResult& r);

}  // namespace surfront
