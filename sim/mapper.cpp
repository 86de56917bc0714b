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

}  // namespace

Mapper::Mapper(const MapperOptions& options) : options_(options), store_(options.resolution_m) {
  if (!(options.resolution_m >= 0.01 && options.resolution_m <= 1.0)) {
    throw ParameterError("resolution_m must be in [0.01, 1] m");
  }
  tree_ = std::make_unique<octomap::OcTree>(options.resolution_m);
  tree_->enableChangeDetection(true);
}

std::size_t Mapper::syncChanges() {
  std::size_t n = 0;
  for (auto it = tree_->changedKeysBegin(); it != tree_->changedKeysEnd(); ++it) {
    const octomap::OcTreeKey& k = it->first;
    const octomap::OcTreeNode* node = tree_->search(k);
    const VoxelState s = node == nullptr                ? VoxelState::kUnknown
                         : tree_->isNodeOccupied(node) ? VoxelState::kOccupied
                                                       : VoxelState::kFree;
    store_.setState(Index3(static_cast<int>(k[0]) - kOctomapKeyOffset, static_cast<int>(k[1]) - kOctomapKeyOffset,
                           static_cast<int>(k[2]) - kOctomapKeyOffset),
                    s);
    ++n;
  }
  tree_->resetChangeDetection();
  return n;
}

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
  auto t0 = std::chrono::steady_clock::now();
  tree_->insertPointCloud(cloud, toPoint(scan.origin), range_m);
  stats.insert_ms = msSince(t0);
  t0 = std::chrono::steady_clock::now();
  stats.changed = syncChanges();
  stats.sync_ms = msSince(t0);
  return stats;
}

std::size_t Mapper::clearCylinder(const Eigen::Vector2d& centre, double radius_m, double z_lo_m, double z_hi_m,
                                  const std::function<bool(const Eigen::Vector2d&)>& column) {
  const double r = options_.resolution_m;
  const int n = static_cast<int>(std::ceil(radius_m / r));
  const Index3 c = store_.indexOf(Eigen::Vector3d(centre.x(), centre.y(), z_lo_m));
  const int z_hi = store_.indexOf(Eigen::Vector3d(centre.x(), centre.y(), z_hi_m)).z();
  for (int z = c.z(); z <= z_hi; ++z) {
    // Only voxels whose centre lies inside the slab [z_lo, z_hi].
    const double zc = (z + 0.5) * r;
    if (zc < z_lo_m || zc > z_hi_m) continue;
    for (int dy = -n; dy <= n; ++dy) {
      for (int dx = -n; dx <= n; ++dx) {
        const Index3 v(c.x() + dx, c.y() + dy, z);
        const Eigen::Vector3d p = store_.centre(v);
        if ((p.head<2>() - centre).squaredNorm() > radius_m * radius_m) continue;
        if (column && !column(p.head<2>())) continue;
        const octomap::OcTreeKey k(static_cast<octomap::key_type>(v.x() + kOctomapKeyOffset),
                                   static_cast<octomap::key_type>(v.y() + kOctomapKeyOffset),
                                   static_cast<octomap::key_type>(v.z() + kOctomapKeyOffset));
        tree_->updateNode(k, false);
      }
    }
  }
  return syncChanges();
}

void Mapper::writeBt(const std::string& path) const {
  // The store holds the tree's maximum-likelihood state leaf for leaf; its encoder prunes and writes
  // atomically (OctoMap's own writer also prints progress to stderr).
  surfront::writeBt(store_, path);
}

}  // namespace surfront
