// Sampling of candidate view configurations (paper §IV-A, Alg. 1; docs/design.md §6).
//
// The interface (ViewTarget in, SensorPose out) holds no 2D assumption: a target is a 3D point with a
// preferred viewing direction, a view a 3D sensor position with a heading, so a sampler for an aerial
// robot can implement ViewSampler beside the ground robot's GroundViewSampler.
#pragma once

#include <cstdint>
#include <numbers>
#include <vector>

#include <Eigen/Core>
#include <tsl/robin_map.h>

#include <surfront/planner/ground_map.h>
#include <surfront/planner/path_cost.h>
#include <surfront/visibility/ray_gain.h>
#include <surfront/visibility/visibility.h>

namespace surfront {

// What the sensor sees: a horizontal pinhole frustum cut at a range (the paper's RGB-D sensor).
struct SensorModel {
  double fov_h_rad = 58.0 * std::numbers::pi / 180.0;
  double fov_v_rad = 45.0 * std::numbers::pi / 180.0;
  double range_m = 3.5;
};

// Something to look at: a surface frontier representative or a free-space frontier patch.
struct ViewTarget {
  std::uint32_t id = 0;                            // the representative's or patch's id
  Eigen::Vector3d p = Eigen::Vector3d::Zero();     // metres
  Index3 voxel = Index3::Zero();                   // the voxel that must be seen (never occludes itself):
                                                   // for a representative its open-side neighbour
  Eigen::Vector3d view_dir = Eigen::Vector3d::Zero();  // unit, from the target toward where to view it
                                                       // from (-s, or the patch's -n); zero: any side
  double length_m = 0.0;                           // frontier length it stands for (info gain weight)
  // The surface it lies on, for the probe gain (view_gain.h): its unit normal toward the open side
  // (a representative's n, a patch's n toward the unknown) and, for a representative, the unit contour
  // tangent f_grad. Zero where unknown.
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  Eigen::Vector3d tangent = Eigen::Vector3d::Zero();
};

// The checks of a target from a sensor position, each one of the utility's "visible" conditions.
[[nodiscard]] bool inRange(const Eigen::Vector3d& sensor, const Eigen::Vector3d& p, const SensorModel& m);
// Elevation of p seen from the sensor within +-fov_v/2 (the sensor looks horizontally).
[[nodiscard]] bool inVerticalFov(const Eigen::Vector3d& sensor, const Eigen::Vector3d& p, const SensorModel& m);
// Azimuth of p within +-fov_h/2 of the yaw (1e-9 rad of slack for a yaw built to put p on the edge).
[[nodiscard]] bool inHorizontalFov(const SensorPose& pose, const Eigen::Vector3d& p, const SensorModel& m);
// All three, then the occlusion test through the Embree scene.
[[nodiscard]] bool seesTarget(const SensorPose& pose, const ViewTarget& t, const SensorModel& m,
                              const Visibility& visibility);

// A uniform hash grid over the targets' positions p, for the neighbour and range queries of the
// sampler and the utility (instead of a scan over every target).
class TargetGrid {
 public:
  // A grid over no target: within() finds nothing.
  TargetGrid() = default;
  // Cells of edge cell_m (> 0); a query of radius up to max_radius_m looks at the 3^3 cells around
  // the query point's, so cell_m is taken slightly above max_radius_m.
  TargetGrid(const std::vector<ViewTarget>& targets, double max_radius_m);

  // Appends to `out` the indices i, ascending, of the targets with (p_i - q).squaredNorm() <= r2,
  // for any r2 <= max_radius_m^2 (the same test a scan over every target would make).
  void within(const Eigen::Vector3d& q, double r2, std::vector<std::uint32_t>* out) const;
  // The number of targets.
  [[nodiscard]] std::size_t size() const { return points_.size(); }

 private:
  [[nodiscard]] Index3 cellOf(const Eigen::Vector3d& p) const;
  double inv_cell_ = 1.0;
  std::vector<Eigen::Vector3d> points_;
  std::vector<std::uint32_t> order_;  // target indices grouped by cell, ascending within a cell
  tsl::robin_map<std::uint64_t, std::pair<std::uint32_t, std::uint32_t>, BlockKeyHash> cells_;  // [begin, end)
};

// One workspace sample of Alg. 1 and how far it got, for diagnostics and tests.
struct ViewSample {
  enum class Outcome : std::uint8_t {
    kTooClose,     // clearance below the robot radius (or off the grid): no visibility test spent
    kNotVisible,   // failed range, vertical FOV or occlusion
    kNotFree,      // visible, but the view is not in C_free or not reachable
    kAccepted,
  };
  std::uint32_t target = 0;  // index into the caller's target list
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;  // set for kNotFree and kAccepted
  Outcome outcome = Outcome::kTooClose;
};

// A view Alg. 1 kept: the sensor pose and the target it was sampled for.
struct SampledView {
  SensorPose pose;
  std::uint32_t target = 0;  // index into the caller's target list of the f it was sampled for
};

// A sampler of candidate views around targets (Alg. 1), whatever the robot.
class ViewSampler {
 public:
  virtual ~ViewSampler() = default;
  // Alg. 1: up to n_q views, targets taken in ascending distance from `sensor`. Deterministic for a
  // given seed, whatever the thread count. When `samples` is given it receives every workspace sample
  // drawn for the targets that were processed, in processing order.
  [[nodiscard]] virtual std::vector<SampledView> sample(const std::vector<ViewTarget>& targets,
                                                        const Eigen::Vector3d& sensor, std::uint64_t seed,
                                                        std::vector<ViewSample>* samples = nullptr) const = 0;
};

// Parameters of GroundViewSampler (Alg. 1's, with the paper's values as defaults; the reasons are in
// nbvParamInfo()).
struct GroundSamplerParams {
  SensorModel sensor;
  double sensor_height_m = 0.5;  // above the ground map's floor
  double robot_radius_m = 0.3;   // a view's cell needs this clearance (and C_free for it)
  int n_q = 50;                  // most views returned
  int n_w = 100;                 // samples drawn per target
  int n_w_test = 10;             // visibility tests per target
  double theta_b_rad = std::numbers::pi / 3;  // samples within +-theta_b of the target's direction
  double sigma_m = 0.5;          // the yaw's neighbour weights: exp(-d^2 / (2 sigma^2)), d <= 3 sigma
  double r_min_m = 0.5;          // samples at distances in [r_min, r_max] from the target
  double r_max_m = 3.5;
  // Draw l only from the part of [r_min, r_max] at which the target is in range and in the vertical
  // field of view from the sensor's height (the paper draws from all of it).
  bool feasible_distance = true;
};

// Alg. 1 for a robot on the ground map's floor: w = f_xy + l R(theta) unit(dir_xy) at the sensor's
// height, l ~ U[r_min, r_max], theta ~ U(-theta_b, theta_b), where dir_xy is the target's view_dir
// projected on the floor (when that is too short to point anywhere, the direction from the target to
// the sensor). Per target up to n_w samples and n_w_test visibility tests (range, vertical FOV,
// occlusion); the yaw is the omega-weighted mean of the unit floor vectors from w to f and to each
// target within 3 sigma of f that is visible from w and within +-fov_h/2 of the direction to f (so f
// stays in view); the view is kept when its cell is in C_free and reachable. At most one view per f.
//
// The random numbers are drawn serially (MT19937-64 seeded with `seed`, the sequence of
// std::mt19937_64), n_w pairs per target in processing order whether or not they are used; targets
// are then evaluated in parallel in batches of fixed size and their results taken in order, so the
// views do not depend on the thread count. Without `samples`, a target with no cell in C_free,
// reachable and with clearance in the bounding box of its samples' annular sector is not evaluated:
// its draws are skipped, and it could not have given a view.
// Without `samples`, a tested sample's C_free and reachability lookups come before its rays (the
// visibility test, the yaw's neighbour rays), which are then cast only where the view can still be
// accepted: the same views, far fewer rays (the ray budget n_w_test is spent by clearance alone).
class GroundViewSampler : public ViewSampler {
 public:
  // The referenced objects must outlive the sampler.
  GroundViewSampler(const GroundMap& ground, const PathCostField& paths, const Visibility& visibility,
                    const GroundSamplerParams& params, bool threaded = true);

  // Alg. 1 as described above; it changes neither the sampler nor the objects it refers to.
  [[nodiscard]] std::vector<SampledView> sample(const std::vector<ViewTarget>& targets,
                                                const Eigen::Vector3d& sensor, std::uint64_t seed,
                                                std::vector<ViewSample>* samples = nullptr) const override;

  // Target indices in ascending distance from `sensor` (ties by index): Alg. 1's order.
  [[nodiscard]] static std::vector<std::uint32_t> order(const std::vector<ViewTarget>& targets,
                                                        const Eigen::Vector3d& sensor);
  // The height of every sampled view: the ground map's floor plus the sensor's height.
  [[nodiscard]] double sensorZ() const { return ground_->floorZ() + params_.sensor_height_m; }

 private:
  const GroundMap* ground_;
  const PathCostField* paths_;
  const Visibility* visibility_;
  GroundSamplerParams params_;
  bool threaded_;
};

}  // namespace surfront
