#include <surfront/sim/mapper.h>

#include <chrono>
#include <cmath>

#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/map/octomap_io.h>

namespace surfront {
namespace {

octomap::point3d toPoint(const Eigen::Vector3d& p) {
  return {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())};
}

double checkedResolution(double resolution_m) {
  if (!(resolution_m >= 0.01 && resolution_m <= 1.0)) {
    throw ParameterError("resolution_m must be in [0.01, 1] m");
  }
  return resolution_m;
}

}  // namespace

Mapper::Mapper(const MapperOptions& options) : options_(options), live_(checkedResolution(options.resolution_m)) {}

IntegrateStats Mapper::integrate(const DepthScan& scan, double range_m) {
  IntegrateStats stats;
  octomap::Pointcloud cloud;
  cloud.reserve(scan.range.size());
  // A return is moved a hair past the surface so it lands in the voxel of the surface, not the one in
  // front of it when the surface lies on a voxel face. A no-return ray, when it is to clear, becomes a
  // point beyond the range: insertPointCloud then clears along it up to the range and marks no end.
  for (std::size_t i = 0; i < scan.range.size(); ++i) {
    const Eigen::Vector3d d = scan.directions[i].cast<double>();
    if (std::isfinite(scan.range[i])) {
      cloud.push_back(toPoint(scan.origin + d * (static_cast<double>(scan.range[i]) + 1e-4)));
      ++stats.points;
    } else if (options_.clear_max_range) {
      cloud.push_back(toPoint(scan.origin + d * (range_m + 1.0)));
      ++stats.cleared_rays;
    }
  }
  const InsertStats in = live_.insertPointCloud(cloud, toPoint(scan.origin), range_m);
  if (options_.record_scans) recorded_.push_back({std::move(cloud), toPoint(scan.origin), range_m});
  stats.insert_ms = in.insert_ms;
  stats.changed = in.sync.changed_voxels;
  stats.sync_ms = in.sync.sync_ms + in.sync.refresh_ms;
  return stats;
}

std::size_t Mapper::clearCylinder(const Eigen::Vector2d& centre, double radius_m, double z_lo_m, double z_hi_m,
                                  const std::function<bool(const Eigen::Vector2d&)>& column) {
  const double r = options_.resolution_m;
  const int n = static_cast<int>(std::ceil(radius_m / r));
  const VoxelStore& store = live_.store();
  const Index3 c = store.indexOf(Eigen::Vector3d(centre.x(), centre.y(), z_lo_m));
  const int z_hi = store.indexOf(Eigen::Vector3d(centre.x(), centre.y(), z_hi_m)).z();
  for (int z = c.z(); z <= z_hi; ++z) {
    // Only voxels whose centre lies inside the slab [z_lo, z_hi].
    const double zc = (z + 0.5) * r;
    if (zc < z_lo_m || zc > z_hi_m) continue;
    for (int dy = -n; dy <= n; ++dy) {
      for (int dx = -n; dx <= n; ++dx) {
        const Index3 v(c.x() + dx, c.y() + dy, z);
        const Eigen::Vector3d p = store.centre(v);
        if ((p.head<2>() - centre).squaredNorm() > radius_m * radius_m) continue;
        if (column && !column(p.head<2>())) continue;
        const octomap::OcTreeKey k(static_cast<octomap::key_type>(v.x() + kOctomapKeyOffset),
                                   static_cast<octomap::key_type>(v.y() + kOctomapKeyOffset),
                                   static_cast<octomap::key_type>(v.z() + kOctomapKeyOffset));
        live_.tree().updateNode(k, false);
      }
    }
  }
  return live_.sync().changed_voxels;
}

void Mapper::writeBt(const std::string& path) const {
  // The store holds the tree's maximum-likelihood state leaf for leaf; its encoder prunes and writes
  // atomically (OctoMap's own writer also prints progress to stderr).
  surfront::writeBt(live_.store(), path);
}

}  // namespace surfront
