// A VoxelStore that follows a live octomap::OcTree (docs/design.md §3.8): the map of a running robot.
//
// The tree is either owned (LiveMap(resolution)) or the caller's (LiveMap(tree)); in both cases
// OctoMap's change detection is on, and sync() reads the keys whose leaves changed since the last
// sync (OcTree::changedKeys), writes their new state into the store and refreshes the store's
// exposed voxels for the edited blocks only. So the cost of following the tree is the size of the
// change, not of the map; SurfaceFrontierTracker (kernels/frontier_tracker.h) and
// ExactRayCaster::update carry the same property up to the frontiers and the ray casts.
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include <octomap/OcTree.h>
#include <octomap/Pointcloud.h>
#include <octomap/octomap_types.h>

#include <surfront/map/octomap_io.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// What one sync() did.
struct SyncStats {
  std::size_t changed_voxels = 0;  // changed keys read (voxels written into the store)
  std::size_t changed_blocks = 0;  // store blocks edited (VoxelStore::changedSince)
  double sync_ms = 0.0;            // reading the keys and writing the store
  double refresh_ms = 0.0;         // refreshing the exposed voxels of the edited blocks
};

// What one insertPointCloud() did: the insertion and the sync after it.
struct InsertStats {
  std::size_t points = 0;
  double insert_ms = 0.0;  // surfront::insertPointCloud on the tree
  SyncStats sync;
};

// The tree and the store that follows it. Not thread-safe: one thread of control edits the tree and
// calls sync(); the kernels may run in parallel on store() between syncs.
class LiveMap {
 public:
  // An empty owned tree of `resolution_m`. ParameterError unless it is in [0.001, 10] m.
  explicit LiveMap(double resolution_m);
  // Follows the caller's tree, which must outlive the LiveMap: its current content is converted once
  // (fromOctree, with `options`' budget), change detection is enabled on it and reset, and from then
  // on every updateNode the caller or insertPointCloud makes reaches the store at the next sync().
  // Edits that bypass OctoMap's change detection (setNodeValue, deleteNode, clear, readBinary) do
  // not: after one, make a new LiveMap. ParameterError for a tree whose depth is not 16.
  explicit LiveMap(octomap::OcTree& tree, const ConvertOptions& options = {});

  // Movable (an owned tree moves with it; a followed one stays the caller's), not copyable.
  LiveMap(LiveMap&&) = default;
  LiveMap& operator=(LiveMap&&) = default;
  LiveMap(const LiveMap&) = delete;
  LiveMap& operator=(const LiveMap&) = delete;

  // The tree: edits through it (updateNode) reach the store at the next sync().
  [[nodiscard]] octomap::OcTree& tree() { return *tree_; }
  [[nodiscard]] const octomap::OcTree& tree() const { return *tree_; }
  // The store: the tree's maximum-likelihood state voxel for voxel as of the last sync(), its
  // exposed voxels refreshed.
  [[nodiscard]] const VoxelStore& store() const { return store_; }
  [[nodiscard]] double resolution() const { return store_.resolution(); }

  // surfront::insertPointCloud(tree(), cloud, origin, max_range) (the tree OctoMap's
  // insertPointCloud(cloud, origin, max_range, false, false) makes), then sync(). Its errors
  // (ParameterError for NaN or infinite points) leave the tree and the store unchanged.
  InsertStats insertPointCloud(const octomap::Pointcloud& cloud, const octomap::point3d& origin,
                               double max_range, bool threaded = true);
  // Writes the state of every key changed since the last sync into the store (Unknown where the leaf
  // is gone), resets the tree's change detection and refreshes the exposed voxels of the edited
  // blocks (in parallel when `threaded`). Cheap when nothing changed.
  SyncStats sync(bool threaded = true);

 private:
  std::unique_ptr<octomap::OcTree> owned_;
  octomap::OcTree* tree_;
  VoxelStore store_;
  // sync()'s changed voxels and their states, kept for their capacity.
  std::vector<Index3> voxels_;
  std::vector<VoxelState> states_;
};

}  // namespace surfront
