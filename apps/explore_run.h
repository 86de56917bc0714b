// The mission runner shared by `surfront explore` and `surfront demo`.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>

namespace surfront::cli {

struct ExploreOutputs {
  MissionResult result;
  nlohmann::json summary;
};

// A built-in world by name, or a world file (models paths for model://); `start` is "x,y[,yaw]";
// `add_floor` adds a floor slab to a world file that has none. Throws IoError naming the file when it
// has no floor and add_floor is false: the sensor would map no ground for the robot to drive on.
[[nodiscard]] World resolveWorld(const std::string& name, const std::vector<std::string>& models_paths,
                                 const std::optional<std::string>& start, bool add_floor = false);
// Runs the mission and writes summary.json, steps.csv, trajectory.csv, final_map.bt and the images
// into out_dir (created).
ExploreOutputs runExploreToDir(const World& world, const MissionParams& params, const std::string& out_dir,
                               const std::string& cache_dir, bool show_progress, bool quiet);
// map.png, coverage_distance.png, coverage_time.png.
void writeMissionImages(const MissionResult& r, const Mapper& final_map, const World& world,
                        const std::string& out_dir);
void printMissionSummary(const nlohmann::json& summary);

}  // namespace surfront::cli
