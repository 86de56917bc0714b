// A world of axis-aligned boxes with an analytic ray caster, and scans of it into a real
// octomap::OcTree. It gives the built-in demo map and test scenes whose answers are known without
// depending on the Embree-based simulator.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <octomap/OcTree.h>

namespace surfront {

// An axis-aligned box: its lowest and highest corners, metres.
struct Box {
  Eigen::Vector3d lo;
  Eigen::Vector3d hi;
};

// The pinhole sensor scanInto scans with: fields of view, range and image size in pixels.
struct PinholeSpec {
  double fov_h_rad = 58.0 * 3.14159265358979323846 / 180.0;  // the paper's RGB-D sensor
  double fov_v_rad = 45.0 * 3.14159265358979323846 / 180.0;
  double range_m = 3.5;
  int width = 160;
  int height = 120;
};

// A set of solid boxes with an analytic ray cast.
class BoxWorld {
 public:
  // Adds a box; the boxes.
  void add(const Box& b) { boxes_.push_back(b); }
  [[nodiscard]] const std::vector<Box>& boxes() const { return boxes_; }
  // Distance along the unit direction `dir` to the first box surface within max_m, if any.
  [[nodiscard]] std::optional<double> cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                           double max_m) const;

  // An 8 x 6 x 2.5 m room: floor, four walls with a door gap, a table, a pillar and a low shelf.
  [[nodiscard]] static BoxWorld demoRoom();

 private:
  std::vector<Box> boxes_;
};

// Scans the world from a sensor at `origin` looking along yaw (rad, about +z) and pitch (rad, positive
// up; 0 level) and inserts the returns into the tree with insertPointCloud(cloud, origin, range):
// rays without a return clear nothing, as OctoMap does.
void scanInto(const BoxWorld& world, const Eigen::Vector3d& origin, double yaw_rad,
              const PinholeSpec& sensor, octomap::OcTree& tree, double pitch_rad = 0.0);

// The built-in demo map: the demo room at `resolution_m`, scanned from two poses of one corner (a full
// turn, level and pitched down so the floor around the robot is seen), so it holds surfaces, free
// space and unknown space beyond the views.
[[nodiscard]] std::unique_ptr<octomap::OcTree> makeDemoOctree(double resolution_m = 0.05);

}  // namespace surfront
