#include <surfront/map/live_map.h>

#include <algorithm>
#include <array>
#include <bit>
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

// OcTree::search for a sequence of keys, each descent resuming at the deepest node the previous key's
// path shares with it (the levels above the highest key bit in which they differ). The changed keys
// come out of OctoMap's set in runs of neighbours, so most descents are a few levels, not sixteen.
class PathSearch {
 public:
  explicit PathSearch(const octomap::OcTree& tree) : tree_(tree), depth_(static_cast<int>(tree.getTreeDepth())) {
    path_[0] = tree.getRoot();
  }

  // What tree.search(key) returns: the leaf of the key, the pruned node above it, or null.
  const octomap::OcTreeNode* find(const octomap::OcTreeKey& key) {
    if (path_[0] == nullptr) return nullptr;
    const unsigned diff = static_cast<unsigned>((key[0] ^ last_[0]) | (key[1] ^ last_[1]) | (key[2] ^ last_[2]));
    int level = std::min(depth_ - static_cast<int>(std::bit_width(diff)), valid_);
    last_ = key;
    const octomap::OcTreeNode* node = path_[level];
    for (; level < depth_; ++level) {
      const unsigned pos = octomap::computeChildIdx(key, depth_ - 1 - level);
      if (!tree_.nodeChildExists(node, pos)) {
        valid_ = level;
        return tree_.nodeHasChildren(node) ? nullptr : node;
      }
      node = tree_.getNodeChild(node, pos);
      path_[level + 1] = node;
    }
    valid_ = depth_;
    return node;
  }

 private:
  const octomap::OcTree& tree_;
  const int depth_;
  // path_[l]: the node at level l (0 the root) of the last key's path, valid for l <= valid_.
  std::array<const octomap::OcTreeNode*, 17> path_{};
  int valid_ = 0;
  octomap::OcTreeKey last_{0, 0, 0};
};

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
  PathSearch search(*tree_);
  voxels_.clear();
  states_.clear();
  for (auto it = tree_->changedKeysBegin(); it != tree_->changedKeysEnd(); ++it) {
    const octomap::OcTreeKey& k = it->first;
    // The leaf of the key, or the pruned node above it; none: the voxel is Unknown again.
    const octomap::OcTreeNode* node = search.find(k);
    states_.push_back(node == nullptr                ? VoxelState::kUnknown
                      : tree_->isNodeOccupied(node) ? VoxelState::kOccupied
                                                    : VoxelState::kFree);
    voxels_.emplace_back(static_cast<int>(k[0]) - kOctomapKeyOffset, static_cast<int>(k[1]) - kOctomapKeyOffset,
                         static_cast<int>(k[2]) - kOctomapKeyOffset);
  }
  store_.setStates(voxels_, states_);
  stats.changed_voxels = voxels_.size();
  tree_->resetChangeDetection();
  stats.changed_blocks = store_.version() == before ? 0 : store_.changedSince(before).size();
  stats.sync_ms = msSince(t0);
  t0 = std::chrono::steady_clock::now();
  store_.refreshExposed(threaded);
  stats.refresh_ms = msSince(t0);
  return stats;
}

}  // namespace surfront
