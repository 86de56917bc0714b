// Ground truth of a world for missions (docs/design.md §7): where the robot's body fits (a fine 2D grid
// of the world's geometry in the robot's height band, with exact clearance), and the observable
// surface: the voxels the sensor can see from some pose of the robot's free, reachable space, found
// once per world by dense ray casting and cached on disk. Coverage is the fraction of those voxels
// occupied in a map.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>
#include <surfront/sim/depth_sensor.h>
#include <surfront/sim/world.h>

namespace surfront {

// What the ground truth is computed for: the map resolution, the robot's body and band, the sensor,
// and how densely the observable surface is sampled.
struct GroundTruthParams {
  double resolution_m = 0.1;       // of the map whose coverage is measured
  double collision_cell_m = 0.02;  // the body grid
  double robot_radius_m = 0.3;     // the body, for collision checks
  // The clearance the robot keeps when it plans (its radius plus the mission's safety margin): the
  // observable surface is cast from, and reachability taken over, the spots with this clearance.
  double pose_clearance_m = 0.4;
  double sensor_height_m = 0.5;    // above the floor
  double step_height_m = 0.1;      // the robot's band is [floor + step, floor + robot height]
  double robot_height_m = 0.6;
  double sensor_range_m = 3.5;
  double fov_v_rad = 45.0 * 3.14159265358979323846 / 180.0;
  double pose_spacing_m = 0.4;     // grid of the sensor positions the observable set is cast from
  double ray_step_rad = 0.5 * 3.14159265358979323846 / 180.0;  // azimuth and elevation spacing
  std::string cache_dir;           // "" = no file cache

  // Throws ParameterError naming the field for a value out of range or inconsistent with another.
  void validate() const;
  // A key of everything the observable set depends on (with the world's geometry).
  [[nodiscard]] std::uint64_t hash() const;
};

// Where the observable-surface ground truth is cached by default: $SURFRONT_CACHE_DIR, else
// $XDG_CACHE_HOME/surfront, else ~/.cache/surfront ("" when none is set).
[[nodiscard]] std::string defaultCacheDir();

// The ground truth of one world (see the top of this file). Immutable once computed, so any number of
// threads (missions) may share it.
class GroundTruth {
 public:
  // Nothing computed: no observable voxel, no clearance.
  GroundTruth() = default;
  // Computes everything; reads/writes the observable set from/to params.cache_dir when set. The same
  // for any thread count. Throws ParameterError for bad parameters, a world without geometry or a
  // start without clearance, LimitError for a world too large for the body grid, IoError when the
  // cache cannot be written.
  GroundTruth(const World& world, const WorldTracer& tracer, const GroundTruthParams& params,
              bool threaded = true);

  // The parameters it was computed with.
  [[nodiscard]] const GroundTruthParams& params() const { return params_; }
  // Clearance of the robot's centre at (x, y): the distance to the nearest world geometry in its band,
  // metres (0 inside geometry or outside the grid; +infinity when the band is empty).
  [[nodiscard]] double clearance(const Eigen::Vector2d& xy) const;
  // Whether a robot of the given radius at xy overlaps geometry, allowing `tolerance_m`.
  [[nodiscard]] bool collides(const Eigen::Vector2d& xy, double tolerance_m = 0.0) const {
    return clearance(xy) < params_.robot_radius_m - tolerance_m;
  }
  // Reachable from the start with clearance >= pose_clearance_m.
  [[nodiscard]] bool reachable(const Eigen::Vector2d& xy) const;

  // The observable voxels, sorted (lexLess) and distinct.
  [[nodiscard]] const std::vector<Index3>& observable() const { return observable_; }
  // Diagnostics: the sensor positions cast from, whether the observable set came from the cache, and
  // the wall time of the constructor.
  [[nodiscard]] std::size_t sensorPoses() const { return sensor_poses_; }
  [[nodiscard]] bool fromCache() const { return from_cache_; }
  [[nodiscard]] double computeMs() const { return compute_ms_; }
  // Fraction of the observable voxels that are occupied in the store (0 when there are none).
  [[nodiscard]] double coverage(const VoxelStore& store) const;
  // Per side of a box (the observable voxels whose centre lies within one voxel of it, split into
  // four quadrants by their bearing from the box's vertical axis: +x, +y, -x, -y), the covered fraction
  // (-1 for a side with no observable voxel); `total` receives the fraction over the whole box.
  [[nodiscard]] std::array<double, 4> coverageBySide(const VoxelStore& store, const Eigen::AlignedBox3d& box,
                                                     double* total = nullptr) const;
  // Count instead of fraction.
  [[nodiscard]] std::size_t coveredCount(const VoxelStore& store) const;

 private:
  [[nodiscard]] Eigen::Vector2i cellOf(const Eigen::Vector2d& xy) const;

  GroundTruthParams params_;
  double floor_z_ = 0.0;
  Eigen::Vector2d grid_origin_ = Eigen::Vector2d::Zero();
  int width_ = 0, height_ = 0;
  std::vector<std::int64_t> dist2_;     // squared cells to the nearest band geometry; -1: none
  std::vector<std::uint8_t> reachable_;
  std::vector<Index3> observable_;      // sorted
  std::size_t sensor_poses_ = 0;
  bool from_cache_ = false;
  double compute_ms_ = 0.0;
};

// A 64-bit hash of a mesh's geometry (vertices and triangles), for cache keys.
[[nodiscard]] std::uint64_t meshHash(const TriangleMesh& mesh);

}  // namespace surfront
