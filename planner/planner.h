// Next best view for a ground robot (paper §IV; docs/design.md §6): ground map, path cost from the
// robot, Alg. 1's view samples around the frontiers, their utility, and the path to the best.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <surfront/core/param_table.h>
#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/voxel_store.h>
#include <surfront/planner/ground_map.h>
#include <surfront/planner/view_gain.h>
#include <surfront/planner/view_sampler.h>
#include <surfront/planner/view_utility.h>

namespace surfront {

// The robot's pose: the position of its sensor (z is used for the distance order of Alg. 1 only; the
// views are sampled at the floor plus sensor_height_m) and its heading.
using RobotPose = SensorPose;

// How the surface frontier method measures a view's information gain I. kPaper: the length of the
// frontier representatives it sees (the paper's Eq. 1). kProbes: the Unknown cells beyond the frontiers,
// where their surfaces continue, that its rays reach (view_gain.h). The free-space baseline always
// counts the Unknown voxels its rays reach (rayCastGain).
enum class NbvGain { kPaper, kProbes };

// How the next view is chosen among the valid ones. kGreedy: the best utility U (the paper's). kTour:
// the first stop of a short open tour from the robot over the clusters of targets, each visited at
// its cluster's best view (planner/tour.h), so no cluster near the robot is left behind for later.
enum class NbvMode { kGreedy, kTour };

// Every sensor, robot, sampling and utility parameter. Defaults and the reasons for them are in
// nbvParamInfo() (and `surfront nbv --list-params`).
struct NbvParams {
  // The sensor model, the sensor's height, the robot's radius and Alg. 1's sampling parameters, as
  // the view sampler takes them.
  GroundSamplerParams sampler;
  double robot_height_m = 0.6;
  double step_height_m = 0.1;
  double floor_z_m = 0.0;
  bool estimate_floor = true;
  double unknown_clearance_m = 0.2;
  bool seen_floor_traversable = true;
  double gamma = 0.35;
  double ray_spacing_rad = 2.0 * std::numbers::pi / 180.0;
  NbvGain gain = NbvGain::kProbes;
  ProbeGainParams probe;
  // A view is valid only when its predicted gain reaches this: probe cells (kProbes), Unknown voxels
  // (the baseline's gain); 0 keeps every view that sees a target (kPaper always does).
  double min_gain = 3.0;
  // ... and at least this much per metre of its path: a view that reveals a few cells across the map
  // is not worth the trip (0: no limit).
  double min_gain_per_m = 0.5;
  NbvMode mode = NbvMode::kTour;
  // kTour: targets within this distance of a cluster's first target join it.
  double tour_cluster_radius_m = 1.0;
  // The robot's speeds (docs/design.md §6, Pioneer-like). The planner does not use them; a mission loop
  // turns paths and turns into time with them.
  double linear_speed_mps = 0.5;
  double angular_speed_radps = 1.0;
  // The exploration region (x, y, metres): ground cells whose centre lies outside this closed box are
  // never in C_free, so no view is chosen and no path runs outside it. Empty (the default) is
  // unbounded. `--set ground.region_min_x_m=...` (and _min_y_m, _max_x_m, _max_y_m) bounds one side
  // each; the sides not set stay at +-kRegionUnbounded.
  Eigen::AlignedBox2d region;
  static constexpr double kRegionUnbounded = 1e9;

  // Throws ParameterError naming the first parameter out of its range or inconsistent with another.
  void validate() const;
  // The ground map's parameters: the floor, the robot's height and step, the clearance and region.
  [[nodiscard]] GroundMapParams ground() const;
};

// One NBV parameter as `--set` names it (core/param_table.h).
using NbvParamInfo = ParamSpec<NbvParams>;

// Every planner parameter, in the order --list-params and the outputs' params list them.
[[nodiscard]] const std::vector<NbvParamInfo>& nbvParamInfo();
// Applies "name=value"; throws ParameterError naming the parameter (unknown, unparsable, out of range).
void setNbvParam(NbvParams& params, const std::string& assignment);

// One candidate view of a plan, scored.
struct NbvView {
  SensorPose pose;               // sensor position (x, y, floor + sensor height) and yaw
  std::uint32_t target_id = 0;   // the representative or patch it was sampled for
  double info = 0.0, cost = 0.0, utility = 0.0;  // normalised I, C and U
  double info_raw = 0.0;         // visible frontier length (sf, m) or Unknown voxel count (ff)
  double cost_m = 0.0;           // path length
  std::vector<std::uint32_t> visible;  // ids of the representatives (patches) it sees
  // kProbes: the probe cells it is predicted to see (view_gain.h), ascending by probe id.
  std::vector<Index3> seen_cells;
};

// Wall time of each part of a plan.
struct NbvTimings {
  double visibility_ms = 0.0;  // Embree scene build (the chunks the rays can reach)
  double ground_ms = 0.0;      // ground map and distance transform
  double path_ms = 0.0;        // Dijkstra
  double sampling_ms = 0.0;    // Alg. 1
  double utility_ms = 0.0;     // I, C, U and the ranking
  double tour_ms = 0.0;        // kTour: the clusters, their path costs and the tour
  double total_ms = 0.0;       // the plan's wall time, its setup's included
};

// The outcome of a plan: the ranked views, the path to the best, and what the plan was made on.
struct NbvResult {
  std::vector<NbvView> views;         // best first; empty with a reason when there is none
  std::vector<Eigen::Vector2d> path;  // cell centres from the robot to the best view
  std::string reason;                 // why `views` is empty; "" otherwise
  GroundMap ground;                   // the ground map the plan was made on
  NbvTimings timings;
  std::size_t targets = 0;            // representatives or patches considered
  std::size_t scene_quads = 0;        // faces in the visibility scene
  std::size_t scene_chunks = 0;       // of the map's chunks, those built into the scene
  std::size_t low_gain_views = 0;     // sampled views left out for a gain below min_gain
  // Ids of the targets no valid view was found for (none sampled in reachable C_free, or all below
  // min_gain), ascending.
  std::vector<std::uint32_t> viewless;
  // kTour: the tour's stops (the best view first), each its cluster's best view, and its length in
  // path metres plus turning (NbvParams::linear_speed_mps / angular_speed_radps metres per radian).
  std::vector<SensorPose> tour;
  double tour_cost_m = 0.0;
  // When no view is valid: for each target without a view, the reachable cell of C_free nearest to it
  // (in x, y) and a pose there facing it, cheapest path first. Driving there and looking around maps
  // the ground between the robot's known free space and the target, which is what keeps the target's
  // views out of reach (a gap between shelves, a floor seen only from afar).
  struct Approach {
    std::uint32_t target_id = 0;
    Eigen::Vector3d target_p = Eigen::Vector3d::Zero();
    SensorPose pose;
    double cost_m = 0.0;      // path length to the pose
    double distance_m = 0.0;  // from the pose to the target, in x, y
    std::vector<Eigen::Vector2d> path;  // cell centres from the robot to the pose
  };
  std::vector<Approach> approaches;
};

// Surface frontier method: targets are the representatives (view_dir -s, weight `length`; seen when
// the voxel beside the representative along n is, see representativeTargets), I is the visible
// length. The pose must be finite, on the ground map, not in an obstacle cell and not in an occupied
// voxel (ParameterError otherwise). Deterministic for a seed at any thread count. When `samples` is
// given it receives every workspace sample Alg. 1 drew (the views are the same either way; without it
// the rays are cast only where a view can still be accepted, and the visibility scene holds only the
// chunks within sensor range of the cells reachable from the pose, and of their faces only those that
// a ray from a view at the sensor's height can meet first).
//
// `scene`: a visibility scene over `store` that the caller keeps (built from it without
// VisibilityOptions::include_chunk, ray_origins or the rays_from_z_m cut, and brought up to date with
// Visibility::update after each change of the store, as a mission loop can), used instead of building
// one; the same views.
[[nodiscard]] NbvResult planNextBestView(const VoxelStore& store, const FrontierResult& frontiers,
                                         const RobotPose& pose, const NbvParams& params = {},
                                         std::uint64_t seed = 1, std::vector<ViewSample>* samples = nullptr,
                                         bool threaded = true, const Visibility* scene = nullptr);
// Free-space baseline: targets are the patches (view_dir -n, weight the voxel count), I the ray-cast
// Unknown count (rayCastGain) of each view.
[[nodiscard]] NbvResult planNextBestView(const VoxelStore& store, const std::vector<FrontierPatch>& patches,
                                         const RobotPose& pose, const NbvParams& params = {},
                                         std::uint64_t seed = 1, std::vector<ViewSample>* samples = nullptr,
                                         bool threaded = true, const Visibility* scene = nullptr);

// The part of a decision that needs no frontier: the checks of the pose, the ground map, the path
// costs from the robot's cell and the visibility scene. None of it depends on the targets, so it can
// be made while the detection runs (decideNextBestView does), then handed to planNextBestView below,
// which gives the same views as the planNextBestView above that makes its own.
//
// `target_offset_m`: an upper bound on the distance between each target's point p and the centre of
// its voxel, for the targets the plan will get (representativeTargetOffset, patchTargetOffset). The
// scene then holds the chunks within sensor range plus that bound of the cells reachable from the
// pose; more chunks than the targets need, never fewer, so the same rays see the same faces. Negative:
// no scene is built here, and the plan builds it for its targets (as the planNextBestView above).
// A plan whose targets break the bound, or that records `samples` (it needs every chunk), builds its
// own scene instead. `scene`: one the caller keeps, as above; then none is built.
// Throws ParameterError for bad parameters and a bad pose, as planNextBestView does.
class NbvSetup {
 public:
  // Checks the parameters and the pose and builds the parts. `store` (and `scene`) must outlive the
  // setup and stay unchanged until it is planned on.
  NbvSetup(const VoxelStore& store, const RobotPose& pose, const NbvParams& params, double target_offset_m,
           bool threaded = true, const Visibility* scene = nullptr);
  ~NbvSetup();
  // Movable, not copyable; planning on a moved-from setup throws ParameterError.
  NbvSetup(NbvSetup&&) noexcept;
  NbvSetup& operator=(NbvSetup&&) noexcept;

  // Both throw ParameterError once the setup was planned on (or moved from).
  [[nodiscard]] const GroundMap& ground() const;
  // ground_ms, path_ms and visibility_ms (0 when no scene was built); total_ms their wall time.
  [[nodiscard]] const NbvTimings& timings() const;

  struct State;  // planner.cpp's

 private:
  friend NbvResult planNextBestView(NbvSetup&&, const FrontierResult&, std::uint64_t, std::vector<ViewSample>*);
  friend NbvResult planNextBestView(NbvSetup&&, const std::vector<FrontierPatch>&, std::uint64_t,
                                    std::vector<ViewSample>*);
  std::unique_ptr<State> state_;  // on the heap: the path costs point at the ground map
};

// The plans on a setup (consumed: its ground map moves into the result). The store, pose, parameters,
// thread use and kept scene are the setup's; total_ms counts the setup's time and the plan's.
[[nodiscard]] NbvResult planNextBestView(NbvSetup&& setup, const FrontierResult& frontiers, std::uint64_t seed = 1,
                                         std::vector<ViewSample>* samples = nullptr);
[[nodiscard]] NbvResult planNextBestView(NbvSetup&& setup, const std::vector<FrontierPatch>& patches,
                                         std::uint64_t seed = 1, std::vector<ViewSample>* samples = nullptr);

// Bounds on |centre(voxel) - p| of the targets representativeTargets and patchTargets make, for
// NbvSetup: p lies in the voxel of its cell, and the target voxel is that voxel or one of its 26
// neighbours ((sqrt(3) / 2 + sqrt(3)) res); a patch's centroid lies within the cluster radius of its
// seed voxel's centre, the target voxel.
[[nodiscard]] double representativeTargetOffset(double resolution_m);
[[nodiscard]] double patchTargetOffset(const ClusterParams& cluster);

enum class NbvMethod { kSurface, kFreeSpace };

// One decision of decideNextBestView: the detector's result and the plan on it.
struct NbvDecision {
  NbvMethod method = NbvMethod::kSurface;
  FrontierResult frontiers;    // kSurface: the surface frontier pipeline's result
  FreeSpaceResult free_space;  // kFreeSpace: the baseline's
  NbvResult plan;
  double detection_ms = 0.0;   // the detector's own total
  double total_ms = 0.0;       // wall time of the whole decision
};

// One decision from scratch: detection, then the plan. The setup (ground map, path costs, scene; see
// NbvSetup) runs while the detection does, on the same threads, when `threaded`. The same views as
// the detector followed by planNextBestView, at any thread count. `scene`: as for planNextBestView.
[[nodiscard]] NbvDecision decideNextBestView(const VoxelStore& store, const RobotPose& pose, NbvMethod method,
                                             const NbvParams& params = {}, std::uint64_t seed = 1,
                                             bool threaded = true, const PipelineParams& pipeline = {},
                                             const FreeSpaceParams& free_space = {},
                                             const Visibility* scene = nullptr);

// The targets each method samples around, as the planner builds them.
[[nodiscard]] std::vector<ViewTarget> representativeTargets(const VoxelStore& store,
                                                            const std::vector<Representative>& reps);
[[nodiscard]] std::vector<ViewTarget> patchTargets(const std::vector<FrontierPatch>& patches);

}  // namespace surfront
