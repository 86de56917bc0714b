// Exploration missions in a simulated world (docs/design.md §7): the robot starts with a full turn, then
// repeats detect -> plan the next best view -> rotate and drive there along the planned path, scanning
// at a fixed interval of simulated time, until no valid view remains or a budget runs out. The surface
// frontier method and the free-space baseline share the sensor, robot, mapping, utility and
// termination; only the detector and the information gain differ.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/planner/planner.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/mapper.h>
#include <surfront/sim/world.h>

namespace surfront {

enum class ExploreMethod { kSurface, kFreeSpace };

// The method's short name as the command line and the outputs write it: "sf" or "ff".
[[nodiscard]] const char* methodName(ExploreMethod m);
// "sf" or "ff"; throws ParameterError otherwise.
[[nodiscard]] ExploreMethod parseMethod(const std::string& name);

// Everything a mission depends on: the method, the planner's, pipeline's and baseline's parameters,
// the simulated sensor and map, the budgets and the seed.
struct MissionParams {
  ExploreMethod method = ExploreMethod::kSurface;
  // Sensor FOV and range, robot radius, heights and speeds, sampling and utility. The depth sensor
  // takes its FOV and range from here, so the planner and the sensor always agree.
  NbvParams nbv;
  PipelineParams pipeline;
  FreeSpaceParams free_space;
  int sensor_width = 160;
  int sensor_height = 120;
  double range_noise_m = 0.0;
  double resolution_m = 0.1;      // the paper's map resolution
  bool clear_max_range = false;   // OctoMap's default: no-return rays clear nothing
  double scan_interval_s = 1.0;   // simulated seconds between scans while moving
  // The planner's C_free uses robot_radius + safety_margin, so that voxelisation and unseen space
  // beside a path do not bring the real body into contact with the world.
  double safety_margin_m = 0.1;
  // The robot's band within this radius of the start is marked free before the first scan (never
  // farther than the world's true clearance there): a sensor at 0.5 m with a 45 deg vertical FOV
  // cannot see the band below it within about a metre, so without it no path could leave the start.
  double start_clear_radius_m = 1.0;
  int max_steps = 200;            // decision steps
  double max_time_s = 3600.0;     // simulated time
  // Stop when this many consecutive steps changed fewer than min_change voxels of the map.
  int no_progress_steps = 8;
  std::size_t min_change = 20;
  // A step whose scans change fewer than min_change voxels marks the targets its view was to see as
  // exhausted; targets within this radius of an exhausted one are not planned for again.
  double exhausted_radius_m = 0.2;
  // Run the other method's detector on every step's map too (paper Fig. 6/7: both on the same maps).
  bool compare_detectors = false;
  std::uint64_t seed = 1;
  bool threaded = true;

  // Throws ParameterError naming the parameter.
  void validate() const;
  // The depth sensor these parameters describe (FOV and range from nbv, size and noise from here).
  [[nodiscard]] DepthSensorSpec sensor() const;
  // The ground truth a mission with these parameters needs (the robot and sensor from nbv).
  [[nodiscard]] GroundTruthParams groundTruth() const;
};

// One mission parameter as `explore --set` names it: the mission's own (mission.*, sensor.width, ...),
// every planner parameter (sensor.*, robot.*, sampling.*, ...) and every surface pipeline parameter,
// plus the free-space baseline's patch radius (ff.radius_m).
using MissionParamInfo = ParamSpec<MissionParams>;
// Every mission parameter, in the order `explore --list-params` lists them.
[[nodiscard]] const std::vector<MissionParamInfo>& missionParamInfo();
// Applies "name=value"; throws ParameterError naming the parameter.
void setMissionParam(MissionParams& params, const std::string& assignment);

// One detector's run on a step's map: its times, frontier size and the targets it gave the planner.
struct DetectorRecord {
  double total_ms = 0.0;
  std::vector<StageRecord> stages;
  std::size_t frontier_voxels = 0;
  std::size_t targets = 0;  // representatives (sf) or patches (ff) the planner was given (resolvable ones)
};

// One decision step of a mission: the map and detection at the decision, the plan, and what executing
// it changed.
struct StepRecord {
  int step = 0;
  double time_s = 0.0;       // simulated, at the decision
  double distance_m = 0.0;   // travelled before the decision
  double coverage = 0.0;     // at the decision
  std::size_t occupied = 0, free = 0, exposed = 0;  // map counts at the decision
  DetectorRecord detect;     // the mission's own method
  DetectorRecord other;      // the other method, when compare_detectors
  NbvTimings plan;
  std::size_t views = 0;
  double utility = 0.0, info = 0.0, cost_m = 0.0;  // of the chosen view
  Eigen::Vector3d goal = Eigen::Vector3d::Zero();  // chosen view: x, y, yaw
  std::size_t changed = 0;   // map voxels changed while executing this step
  double map_ms = 0.0;       // sensor, insertion, store sync of this step
};

// One scan of the mission: where and when it was taken.
struct TrajectoryPoint {
  double time_s = 0.0;
  Eigen::Vector3d pose = Eigen::Vector3d::Zero();  // x, y, yaw
  double distance_m = 0.0;
  double coverage = 0.0;   // after the scan taken here
};

// The coverage of one of the world's landmarks at the end of a mission.
struct LandmarkCoverage {
  std::string name;
  double coverage = 0.0;              // of the landmark's observable voxels
  std::array<double, 4> sides{};      // per side (+x, +y, -x, -y); -1: nothing observable there
};

// The whole record of a mission: its steps and scans, why it ended, and its totals.
struct MissionResult {
  std::string world;
  ExploreMethod method = ExploreMethod::kSurface;
  std::uint64_t seed = 0;
  std::vector<StepRecord> steps;
  std::vector<TrajectoryPoint> trajectory;
  // "no_valid_view", "max_steps", "max_time", "no_progress".
  std::string termination;
  std::string termination_detail;
  double coverage = 0.0;
  double distance_m = 0.0;
  double time_s = 0.0;      // simulated
  double compute_s = 0.0;   // wall time of detection, planning and mapping
  std::size_t scans = 0;
  std::size_t collisions = 0;  // body overlapped world geometry (a bug if ever non-zero)
  std::string first_collision;
  std::size_t aborted_paths = 0;  // paths cut short because a scan found them blocked
  std::size_t exhausted_views = 0;  // steps whose scans changed fewer than min_change voxels
  std::size_t observable = 0;
  double sensor_height_m = 0.5;  // above the floor, for drawing the trajectory at the sensor
  std::vector<LandmarkCoverage> landmarks;  // the world's landmarks at the end
};

// Called after each decision step with the step and the result so far (e.g. to print progress).
using MissionProgress = std::function<void(const StepRecord&, const MissionResult&)>;

// Runs one mission. `truth` must have been computed for this world with params.groundTruth();
// `final_map` receives the final map when given. The same result for the same parameters at any
// thread count, but for the wall times. Throws ParameterError for bad parameters (params.validate()).
[[nodiscard]] MissionResult runMission(const World& world, const WorldTracer& tracer, const GroundTruth& truth,
                                       const MissionParams& params, const MissionProgress& progress = {},
                                       Mapper* final_map = nullptr);

// Shortens a path of cell centres by line of sight through C_free of `ground` (radius `radius_m`),
// starting from the robot's actual position. The result starts at `from`, ends at the path's last point.
[[nodiscard]] std::vector<Eigen::Vector2d> shortcutPath(const GroundMap& ground, const Eigen::Vector2d& from,
                                                        const std::vector<Eigen::Vector2d>& path, double radius_m);

}  // namespace surfront
