// Mapping in the simulator (docs/design.md §7): a real octomap::OcTree fed with insertPointCloud, and a
// VoxelStore that follows it. OctoMap's change detection gives the leaves whose state changed in each
// update, and only those are written into the store, so the cost of following the tree is the size
// of the change, not of the map.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include <Eigen/Core>
#include <octomap/OcTree.h>

#include <surfront/map/voxel_store.h>
#include <surfront/sim/depth_sensor.h>

namespace surfront {

// The map's resolution and how no-return rays are inserted.
struct MapperOptions {
  double resolution_m = 0.1;  // the paper's map resolution
  // OctoMap's behaviour (the paper's): a ray without a return clears nothing. When set, such rays
  // clear free space up to the sensor range (OctoMap's own max-range handling of insertPointCloud).
  bool clear_max_range = false;
};

// What one integrate() did, and its wall times.
struct IntegrateStats {
  std::size_t points = 0;        // returns inserted
  std::size_t cleared_rays = 0;  // no-return rays that cleared free space
  std::size_t changed = 0;       // leaves whose state changed (store voxels written)
  double insert_ms = 0.0;        // OctoMap's insertPointCloud
  double sync_ms = 0.0;          // writing the change into the store
};

// The simulator's map: the OctoMap tree and the store that follows it. Not thread-safe: one mission
// (one thread of control) per mapper.
class Mapper {
 public:
  // An empty map. Throws ParameterError unless resolution_m is in [0.01, 1] m.
  explicit Mapper(const MapperOptions& options = {});

  // The options it was made with; the OctoMap tree.
  [[nodiscard]] const MapperOptions& options() const { return options_; }
  [[nodiscard]] const octomap::OcTree& tree() const { return *tree_; }
  // The store follows the tree after every integrate()/clearCylinder(); its exposed list is refreshed
  // by refresh().
  [[nodiscard]] const VoxelStore& store() const { return store_; }

  // Inserts a scan with insertPointCloud(cloud, origin, range) and writes the change into the store.
  IntegrateStats integrate(const DepthScan& scan, double range_m);
  // Marks the vertical cylinder of the robot's body free (its own volume cannot be occupied): the
  // footprint clearing a mapping stack does under a ground robot, which a sensor cannot see. The
  // voxels whose centre lies within radius_m of `centre` and in [z_lo_m, z_hi_m], and, when `column`
  // is given, in the columns whose centre it accepts; returns the number of store voxels that changed.
  std::size_t clearCylinder(const Eigen::Vector2d& centre, double radius_m, double z_lo_m, double z_hi_m,
                            const std::function<bool(const Eigen::Vector2d&)>& column = {});
  // Refreshes the store's exposed voxels (and neighbour table) after the edits above.
  void refresh(bool threaded = true) { store_.refreshExposed(threaded); }

  // The map as a .bt file (maximum-likelihood occupancy, as OctoMap writes it), written atomically.
  void writeBt(const std::string& path) const;

 private:
  std::size_t syncChanges();

  MapperOptions options_;
  std::unique_ptr<octomap::OcTree> tree_;
  VoxelStore store_;
};

}  // namespace surfront
