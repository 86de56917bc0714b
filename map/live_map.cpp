#include <surfront/map/live_map.h>

#include <chrono>
#include <cmath>
#include <string>

#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/map/octree_insert.h>

namespace surfront {
namespace {

double checkedResolution(double resolution_m) {
  if (!(resolution_m >= 0.001 && resolution_m <= 10.0)) {
    throw ParameterError("LiveMap: resolution must be in [0.001, 10] m, got " + std::to_string(resolution_m));
  }
  return resolution_m;
}

}  // namespace

LiveMap::LiveMap(double resolution_m)
    : owned_(std::make_unique<octomap::OcTree>(checkedResolution(resolution_m))),
      tree_(owned_.get()),
      store_(resolution_m) {
  tree_->enableChangeDetection(true);
  store_.refreshExposed();
}

LiveMap::LiveMap(octomap::OcTree& tree, const ConvertOptions& options)
    : tree_(&tree), store_(fromOctree(tree, options)) {
  tree_->enableChangeDetection(true);
  tree_->resetChangeDetection();
}

InsertStats LiveMap::insertPointCloud(const octomap::Pointcloud& cloud, const octomap::point3d& origin,
                                      double max_range, bool threaded) {
  InsertStats stats;
  stats.points = cloud.size();
  const auto t0 = std::chrono::steady_clock::now();
  surfront::insertPointCloud(*tree_, cloud, origin, max_range, threaded);
  stats.insert_ms = msSince(t0);
  stats.sync = sync(threaded);
  return stats;
}

SyncStats LiveMap::sync(bool threaded) {
  SyncStats stats;
  const std::uint64_t before = store_.version();
  auto t0 = std::chrono::steady_clock::now();
  for (auto it = tree_->changedKeysBegin(); it != tree_->changedKeysEnd(); ++it) {
    const octomap::OcTreeKey& k = it->first;
    // The leaf of the key, or the pruned node above it; none: the voxel is Unknown again.
    const octomap::OcTreeNode* node = tree_->search(k);
    const VoxelState s = node == nullptr                ? VoxelState::kUnknown
                         : tree_->isNodeOccupied(node) ? VoxelState::kOccupied
                                                       : VoxelState::kFree;
    store_.setState(Index3(static_cast<int>(k[0]) - kOctomapKeyOffset, static_cast<int>(k[1]) - kOctomapKeyOffset,
                           static_cast<int>(k[2]) - kOctomapKeyOffset),
                    s);
    ++stats.changed_voxels;
  }
  tree_->resetChangeDetection();
  stats.changed_blocks = store_.version() == before ? 0 : store_.changedSince(before).size();
  stats.sync_ms = msSince(t0);
  t0 = std::chrono::steady_clock::now();
  store_.refreshExposed(threaded);
  stats.refresh_ms = msSince(t0);
  return stats;
}

}  // namespace surfront
