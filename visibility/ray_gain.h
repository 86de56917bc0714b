// Information gain of a sensor pose by sparse ray casting (docs/design.md §4): the free-space explorer's
// utility (paper §V-B, "computes the information gain using sparse ray-casting").
#pragma once

#include <cstddef>
#include <cstdint>
#include <numbers>
#include <vector>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>

namespace surfront {

// Sensor position and heading; the sensor looks horizontally (pitch 0, no roll). Yaw is measured
// counter-clockwise about +z from +x.
struct SensorPose {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
};

struct RayGainParams {
  // The paper's sensor (docs/design.md §6): 58 x 45 degrees, 3.5 m.
  double fov_h_rad = 58.0 * std::numbers::pi / 180.0;
  double fov_v_rad = 45.0 * std::numbers::pi / 180.0;
  double range_m = 3.5;
  // Largest angle between neighbouring rays of the grid. 2 degrees puts neighbouring rays 0.12 m apart
  // at the 3.5 m range, about one 0.1 m voxel: sparse, yet every far voxel is still likely sampled.
  double ray_spacing_rad = 2.0 * std::numbers::pi / 180.0;
};

// Throws ParameterError naming the parameter: both fields of view in (0, pi) (horizontal up to 2 pi),
// range_m finite and positive, ray_spacing_rad finite and positive and giving at most kMaxGainRays.
void validateRayGainParams(const RayGainParams& params);
inline constexpr std::size_t kMaxGainRays = std::size_t{1} << 20;

// The ray grid: ceil(fov / spacing) + 1 angles per axis, evenly spaced from -fov/2 to +fov/2 (both
// edges included, so the actual spacing is at most ray_spacing_rad), azimuth about the yaw and
// elevation above the horizontal. Unit directions, elevation-major order.
[[nodiscard]] std::vector<Eigen::Vector3d> gainRayDirections(double yaw_rad, const RayGainParams& params);

// The number of distinct Unknown voxels the ray grid reaches. Each ray visits the cells of OctoMap's
// castRay(position, direction, end, ignoreUnknownCells = true, range_m) (map/voxel_traversal.h):
// the position's cell, then each cell it steps into while that cell's centre lies within range_m of
// the position, stopping before the first Occupied cell. Unknown cells do not stop a ray (the sensor
// may see through what is unmapped). A voxel reached by several rays counts once: overlapping rays
// near the sensor would otherwise make the gain grow with the ray density, not with what is unknown.
// Throws ParameterError for bad params or a position that is not finite.
[[nodiscard]] std::uint64_t rayCastGain(const VoxelStore& store, const SensorPose& pose,
                                        const RayGainParams& params = {});

// rayCastGain for each pose, in parallel over poses when `threaded`; gains[i] belongs to poses[i].
[[nodiscard]] std::vector<std::uint64_t> rayCastGains(const VoxelStore& store,
                                                      const std::vector<SensorPose>& poses,
                                                      const RayGainParams& params = {},
                                                      bool threaded = true);

}  // namespace surfront
