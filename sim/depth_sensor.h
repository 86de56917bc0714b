// The simulated RGB-D sensor (docs/design.md §7): a pinhole depth camera traced with Embree against a
// world's triangle mesh, one ray per pixel, rows in parallel. Range noise is Gaussian along the ray and
// drawn from a counter-based generator keyed by (seed, pixel), so a scan is the same at any thread
// count.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include <Eigen/Core>

#include <surfront/sim/world.h>

namespace surfront {

class EmbreeDevice;
class EmbreeScene;

// The simulated depth camera: full fields of view, range, image size in pixels and range noise.
struct DepthSensorSpec {
  double fov_h_rad = 58.0 * std::numbers::pi / 180.0;  // the paper's sensor
  double fov_v_rad = 45.0 * std::numbers::pi / 180.0;
  double range_m = 3.5;
  int width = 160;
  int height = 120;
  double noise_sigma_m = 0.0;  // standard deviation of the range noise along each ray

  // Throws ParameterError naming the field.
  void validate() const;
};

// An Embree scene over a world's triangles; thread-safe queries.
class WorldTracer {
 public:
  // Builds the scene over a copy of the mesh's triangles (the mesh need not outlive it). Throws
  // ParameterError for a triangle naming a missing vertex, EmbreeError when Embree fails.
  explicit WorldTracer(const TriangleMesh& mesh);
  ~WorldTracer();
  WorldTracer(const WorldTracer&) = delete;
  WorldTracer& operator=(const WorldTracer&) = delete;

  // Distance along the unit direction to the first surface within (0, max_m], or +infinity.
  [[nodiscard]] double cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& unit_dir,
                            double max_m) const;
  // The number of triangles in the scene.
  [[nodiscard]] std::size_t triangles() const { return triangles_; }

 private:
  std::unique_ptr<EmbreeDevice> device_;
  std::unique_ptr<EmbreeScene> scene_;
  std::size_t triangles_ = 0;
};

// One depth image: where it was taken from and, per pixel, its ray and range.
struct DepthScan {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  int width = 0, height = 0;
  // Per pixel, row-major from the top-left: the unit ray direction in the world frame and the measured
  // range (+infinity: no return within range).
  std::vector<Eigen::Vector3f> directions;
  std::vector<float> range;

  // The number of pixels with a return (a finite range).
  [[nodiscard]] std::size_t returns() const;
};

// The sensor at `origin` looking along yaw (about +z) and pitch (positive up). `seed` keys the noise.
// Rows in parallel when `threaded`; the same scan for any thread count. Throws ParameterError for a
// bad spec or a non-finite pose.
[[nodiscard]] DepthScan renderDepth(const WorldTracer& world, const DepthSensorSpec& spec,
                                    const Eigen::Vector3d& origin, double yaw_rad, double pitch_rad = 0.0,
                                    std::uint64_t seed = 0, bool threaded = true);

// A standard normal deviate from a 64-bit key (splitmix64 and Box-Muller), for noise that does not
// depend on the order of evaluation.
[[nodiscard]] double gaussianFromKey(std::uint64_t key);

}  // namespace surfront
