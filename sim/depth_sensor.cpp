#include <surfront/sim/depth_sensor.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/visibility/visibility.h>

namespace surfront {

void DepthSensorSpec::validate() const {
  auto bad = [](const std::string& what) { throw ParameterError("sensor: " + what); };
  if (!(fov_h_rad > 0.0 && fov_h_rad < std::numbers::pi)) bad("fov_h must be in (0, 180) deg");
  if (!(fov_v_rad > 0.0 && fov_v_rad < std::numbers::pi)) bad("fov_v must be in (0, 180) deg");
  if (!(range_m > 0.0 && std::isfinite(range_m))) bad("range_m must be positive and finite");
  if (width < 1 || width > 4096) bad("width must be in [1, 4096] pixels");
  if (height < 1 || height > 4096) bad("height must be in [1, 4096] pixels");
  if (!(noise_sigma_m >= 0.0 && noise_sigma_m < range_m)) bad("noise_sigma_m must be in [0, range_m)");
}

WorldTracer::WorldTracer(const TriangleMesh& mesh)
    : device_(std::make_unique<EmbreeDevice>()), triangles_(mesh.size()) {
  scene_ = std::make_unique<EmbreeScene>(*device_, RTC_SCENE_FLAG_NONE, RTC_BUILD_QUALITY_HIGH);
  if (!mesh.empty()) {
    RTCGeometry g = rtcNewGeometry(device_->get(), RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), mesh.vertices.size()));
    auto* t = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(std::uint32_t), mesh.triangles.size()));
    device_->check("rtcSetNewGeometryBuffer (world)");
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      for (int k = 0; k < 3; ++k) v[3 * i + k] = mesh.vertices[i][k];
    }
    for (std::size_t i = 0; i < mesh.triangles.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        if (mesh.triangles[i][k] >= mesh.vertices.size()) {
          rtcReleaseGeometry(g);
          throw ParameterError("world mesh: triangle " + std::to_string(i) + " indexes a missing vertex");
        }
        t[3 * i + k] = mesh.triangles[i][k];
      }
    }
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene_->get(), g);
    rtcReleaseGeometry(g);
    device_->check("world geometry");
  }
  scene_->commit();
}

WorldTracer::~WorldTracer() = default;

double WorldTracer::cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& unit_dir, double max_m) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh{};
  rh.ray.org_x = static_cast<float>(origin.x());
  rh.ray.org_y = static_cast<float>(origin.y());
  rh.ray.org_z = static_cast<float>(origin.z());
  rh.ray.dir_x = static_cast<float>(unit_dir.x());
  rh.ray.dir_y = static_cast<float>(unit_dir.y());
  rh.ray.dir_z = static_cast<float>(unit_dir.z());
  rh.ray.tnear = 0.0F;
  rh.ray.tfar = static_cast<float>(max_m);
  rh.ray.mask = 0xFFFFFFFFU;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_->get(), &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::numeric_limits<double>::infinity();
  return rh.ray.tfar;
}

std::size_t DepthScan::returns() const {
  std::size_t n = 0;
  for (float r : range) n += std::isfinite(r) ? 1 : 0;
  return n;
}

double gaussianFromKey(std::uint64_t key) {
  auto mix = [](std::uint64_t z) {
    z += 0x9E3779B97F4A7C15ULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  };
  const std::uint64_t a = mix(key), b = mix(a);
  // Two uniforms in (0, 1], then Box-Muller.
  const double u1 = (static_cast<double>(a >> 11) + 1.0) * 0x1.0p-53;
  const double u2 = static_cast<double>(b >> 11) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

DepthScan renderDepth(const WorldTracer& world, const DepthSensorSpec& spec, const Eigen::Vector3d& origin,
                      double yaw_rad, double pitch_rad, std::uint64_t seed, bool threaded) {
  spec.validate();
  if (!origin.allFinite() || !std::isfinite(yaw_rad) || !std::isfinite(pitch_rad)) {
    throw ParameterError("sensor pose must be finite");
  }
  DepthScan scan;
  scan.origin = origin;
  scan.width = spec.width;
  scan.height = spec.height;
  const std::size_t n = static_cast<std::size_t>(spec.width) * static_cast<std::size_t>(spec.height);
  scan.directions.resize(n);
  scan.range.resize(n);
  // Focal lengths in pixels from the full FOV across the image.
  const double fx = (spec.width / 2.0) / std::tan(spec.fov_h_rad / 2.0);
  const double fy = (spec.height / 2.0) / std::tan(spec.fov_v_rad / 2.0);
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  const double cp = std::cos(pitch_rad), sp = std::sin(pitch_rad);
  const std::uint64_t seed_mix = seed * 0xD1B54A32D192ED03ULL;
  auto row = [&](int v) {
    for (int u = 0; u < spec.width; ++u) {
      // Camera frame: x forward, y left, z up.
      Eigen::Vector3d d0(1.0, -((u + 0.5) - spec.width / 2.0) / fx, -((v + 0.5) - spec.height / 2.0) / fy);
      d0.normalize();
      const Eigen::Vector3d d(cp * d0.x() - sp * d0.z(), d0.y(), sp * d0.x() + cp * d0.z());
      const Eigen::Vector3d dw(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
      const std::size_t i = static_cast<std::size_t>(v) * spec.width + u;
      scan.directions[i] = dw.cast<float>();
      double t = world.cast(origin, dw, spec.range_m);
      if (std::isfinite(t) && spec.noise_sigma_m > 0.0) {
        t += spec.noise_sigma_m * gaussianFromKey(seed_mix ^ (i * 0x9E3779B97F4A7C15ULL + 1));
        // A noisy return stays a return in front of the sensor and within range.
        t = std::clamp(t, 1e-3, spec.range_m);
      }
      scan.range[i] = static_cast<float>(t);
    }
  };
  if (threaded) {
    parallelFor(tbb::blocked_range<int>(0, spec.height, 4), [&](const tbb::blocked_range<int>& r) {
      for (int v = r.begin(); v != r.end(); ++v) row(v);
    });
  } else {
    for (int v = 0; v < spec.height; ++v) row(v);
  }
  return scan;
}

}  // namespace surfront
