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
#include <surfront/planner/target_lifecycle.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/mapper.h>
#include <surfront/sim/oracle.h>
#include <surfront/sim/world.h>

namespace surfront {

// How the robot chooses where to go: surface frontiers (the paper's method), free-space frontiers (its
// baseline), or the clairvoyant oracle (sim/oracle.h), which is not an exploration method but the
// reference the methods' distances are divided by.
enum class ExploreMethod { kSurface, kFreeSpace, kOracle };

// The method's short name as the command line and the outputs write it: "sf", "ff" or "oracle".
[[nodiscard]] const char* methodName(ExploreMethod m);
// "sf", "ff" or "oracle"; throws ParameterError otherwise.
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
  bool record_scans = false;      // keep every inserted scan (Mapper::recordedScans; explore --scans-graph)
  double scan_interval_s = 1.0;   // simulated seconds between scans while moving
  // The planner's C_free uses robot_radius + safety_margin, so that voxelisation and unseen space
  // beside a path do not bring the real body into contact with the world.
  double safety_margin_m = 0.1;
  // The robot's band within this radius of the start is marked free before the first scan (never
  // farther than the world's true clearance there): a sensor at 0.5 m with a 45 deg vertical FOV
  // cannot see the band below it within about a metre, so without it no path could leave the start.
  double start_clear_radius_m = 1.0;
  // When no view is valid, the robot turns once in place (scanning) and plans again before the mission
  // completes, unless it already did so within this distance.
  double lookaround_distance_m = 1.0;
  // Then, still without a valid view, it drives to the reachable spot nearest to a target it has no
  // view of and looks around there (once per lookaround_distance_m), before the mission completes.
  bool approach_targets = false;
  // Safety limits: a mission ends by itself (termination "complete") long before them.
  int max_steps = 1000;           // decision steps
  double max_time_s = 14400.0;    // simulated time
  // Stop when this many consecutive steps changed fewer than min_change voxels of the map.
  int no_progress_steps = 8;
  std::size_t min_change = 20;
  // When a target that views were chosen for, and that stayed a frontier, is given up.
  LifecycleParams lifecycle;
  // --method oracle: how the clairvoyant reference chooses its views.
  OracleParams oracle;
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
  // The targets at the decision: given to the planner, and left out (out of the sensor's reach in
  // height, at an unresolvable site), and those no valid view was found for.
  std::size_t active_targets = 0, out_of_reach = 0, unresolvable = 0, viewless = 0;
  std::vector<std::uint32_t> newly_unresolvable;  // ids of the sites given up at this decision
  // The chosen view: what it was for, what it was predicted to reveal, and what it did.
  std::uint32_t target = 0;                   // the detector's id of the target it was sampled for
  std::vector<std::uint32_t> seen_targets;    // the detector's ids of the targets it was predicted to see
  double predicted_gain = 0.0;                // its I: probe cells, Unknown voxels, or frontier metres
  std::size_t predicted_cells = 0;            // planner.gain=probes: the cells it was predicted to see
  std::size_t realised_cells = 0;             // of those, the ones known after the step
  std::size_t new_covered = 0;                // observable voxels newly covered while executing it
  double tour_cost_m = 0.0;                   // planner.mode=tour: the tour it was the first stop of
  bool lookaround = false;                    // no view was valid: the robot turned once in place instead
  bool approach = false;                      // no view was valid: the robot drove toward `target` instead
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
  // "complete" (no resolvable target has a valid reachable view), or a safety limit: "max_steps",
  // "max_time", "no_progress".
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
  std::size_t lookarounds = 0;      // steps that found no valid view and turned in place instead
  std::size_t approaches = 0;       // steps that found no valid view and drove toward a target instead
  std::size_t observable = 0;
  double sensor_height_m = 0.5;  // above the floor, for drawing the trajectory at the sensor
  std::vector<LandmarkCoverage> landmarks;  // the world's landmarks at the end
  // How well the predicted gain ranked the steps: Spearman's rank correlation between the chosen
  // views' predicted gain and the observable voxels each step newly covered (NaN for fewer than 3
  // steps, or no variation).
  double gain_rank_correlation = 0.0;
  // The longest stretch of travel over which coverage rose by less than one percentage point, before
  // coverage reached 95%; and the distance travelled after it reached 95% (NaN when it never did).
  double longest_no_gain_m = 0.0;
  double distance_after_95_m = 0.0;
  // The targets of the last decision, and why none of them was visited: "out_of_reach" (beyond the
  // sensor's reach in height), "unresolvable" (site `site`), "no_valid_view".
  struct Remaining {
    std::uint32_t id = 0;
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    std::string reason;
    std::int64_t site = -1;
  };
  std::vector<Remaining> remaining;
  // Every site given up during the mission, and why.
  std::size_t unresolvable_count = 0;  // sites given up so far (kept up to date while the mission runs)
  std::vector<TargetSite> unresolvable_sites;
  std::vector<std::string> unresolvable_reasons;
};

// Called after each decision step with the step and the result so far (e.g. to print progress).
using MissionProgress = std::function<void(const StepRecord&, const MissionResult&)>;

// Runs one mission. `truth` must have been computed for this world with params.groundTruth();
// `final_map` receives the final map when given. The same result for the same parameters at any
// thread count, but for the wall times. Throws ParameterError for bad parameters (params.validate()).
[[nodiscard]] MissionResult runMission(const World& world, const WorldTracer& tracer, const GroundTruth& truth,
                                       const MissionParams& params, const MissionProgress& progress = {},
                                       Mapper* final_map = nullptr);

// Spearman's rank correlation of two series of the same length (ties at their mean rank); NaN for
// fewer than 3 values or a series without variation.
[[nodiscard]] double spearman(const std::vector<double>& x, const std::vector<double>& y);
// The longest stretch of travel (TrajectoryPoint::distance_m) over which coverage rose by less than
// `rise`, among the scans before coverage first reaches `until`.
[[nodiscard]] double longestNoGain(const std::vector<TrajectoryPoint>& trajectory, double rise, double until);

// Shortens a path of cell centres by line of sight through C_free of `ground` (radius `radius_m`),
// starting from the robot's actual position. The result starts at `from`, ends at the path's last point.
[[nodiscard]] std::vector<Eigen::Vector2d> shortcutPath(const GroundMap& ground, const Eigen::Vector2d& from,
                                                        const std::vector<Eigen::Vector2d>& path, double radius_m);

}  // namespace surfront
