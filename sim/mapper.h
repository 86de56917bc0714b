// Mapping in the simulator (docs/design.md §7): the depth scans made into point clouds and inserted
// into a LiveMap (map/live_map.h): a real octomap::OcTree, filled as OctoMap's insertPointCloud fills
// it, and a VoxelStore that follows it through OctoMap's change detection, so that the cost of
// following the tree is the size of the change, not of the map.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <octomap/OcTree.h>
#include <octomap/Pointcloud.h>

#include <surfront/map/live_map.h>
#include <surfront/map/voxel_store.h>
#include <surfront/sim/depth_sensor.h>

namespace surfront {

// The map's resolution and how no-return rays are inserted.
struct MapperOptions {
  double resolution_m = 0.1;  // the paper's map resolution
  // OctoMap's behaviour (the paper's): a ray without a return clears nothing. When set, such rays
  // clear free space up to the sensor range (OctoMap's own max-range handling of insertPointCloud).
  bool clear_max_range = false;
  // Keep every inserted cloud (recordedScans), e.g. to replay the mission's scans as a scan graph.
  bool record_scans = false;
};

// A scan as integrate() inserted it: the cloud (world frame), its origin and the range it was cut at.
struct RecordedScan {
  octomap::Pointcloud cloud;
  octomap::point3d origin;
  double range_m = 0.0;
};

// What one integrate() did, and its wall times.
struct IntegrateStats {
  std::size_t points = 0;        // returns inserted
  std::size_t cleared_rays = 0;  // no-return rays that cleared free space
  std::size_t changed = 0;       // leaves whose state changed (store voxels written)
  double insert_ms = 0.0;        // surfront::insertPointCloud (OctoMap's tree, keys in parallel)
  double sync_ms = 0.0;          // writing the change into the store and refreshing its exposed voxels
};

// The simulator's map: the OctoMap tree and the store that follows it. Not thread-safe: one mission
// (one thread of control) per mapper.
class Mapper {
 public:
  // An empty map. Throws ParameterError unless resolution_m is in [0.01, 1] m.
  explicit Mapper(const MapperOptions& options = {});

  // The options it was made with; the OctoMap tree.
  [[nodiscard]] const MapperOptions& options() const { return options_; }
  [[nodiscard]] const octomap::OcTree& tree() const { return live_.tree(); }
  // The store follows the tree, its exposed voxels refreshed, after every integrate()/clearCylinder().
  [[nodiscard]] const VoxelStore& store() const { return live_.store(); }
  [[nodiscard]] const LiveMap& liveMap() const { return live_; }
  // The scans integrate() inserted, in order, when options().record_scans; empty otherwise.
  [[nodiscard]] const std::vector<RecordedScan>& recordedScans() const { return recorded_; }

  // Inserts a scan with insertPointCloud(cloud, origin, range) and brings the store up to date.
  IntegrateStats integrate(const DepthScan& scan, double range_m);
  // Marks the vertical cylinder of the robot's body free (its own volume cannot be occupied): the
  // footprint clearing a mapping stack does under a ground robot, which a sensor cannot see. The
  // voxels whose centre lies within radius_m of `centre` and in [z_lo_m, z_hi_m], and, when `column`
  // is given, in the columns whose centre it accepts; returns the number of store voxels that changed.
  std::size_t clearCylinder(const Eigen::Vector2d& centre, double radius_m, double z_lo_m, double z_hi_m,
                            const std::function<bool(const Eigen::Vector2d&)>& column = {});
  // Brings the store up to date with edits of the tree since the last sync (none after the calls
  // above, which sync themselves).
  void refresh(bool threaded = true) { (void)live_.sync(threaded); }

  // The map as a .bt file (maximum-likelihood occupancy, as OctoMap writes it), written atomically.
  void writeBt(const std::string& path) const;

 private:
  MapperOptions options_;
  LiveMap live_;
  std::vector<RecordedScan> recorded_;
};

}  // namespace surfront
