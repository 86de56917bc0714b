#include <surfront/sim/box_world.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include <octomap/Pointcloud.h>

namespace surfront {

std::optional<double> BoxWorld::cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                     double max_m) const {
  double best = max_m;
  bool hit = false;
  for (const Box& b : boxes_) {
    double t0 = 0.0, t1 = best;
    bool miss = false;
    for (int a = 0; a < 3 && !miss; ++a) {
      if (std::abs(dir[a]) < 1e-12) {
        if (origin[a] < b.lo[a] || origin[a] > b.hi[a]) miss = true;
        continue;
      }
      double ta = (b.lo[a] - origin[a]) / dir[a], tb = (b.hi[a] - origin[a]) / dir[a];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) miss = true;
    }
    if (!miss && t0 <= best) {
      best = t0;
      hit = true;
    }
  }
  if (!hit) return std::nullopt;
  return best;
}

BoxWorld BoxWorld::demoRoom() {
  BoxWorld w;
  using V = Eigen::Vector3d;
  const double t = 0.1;  // wall thickness
  w.add({V(0, 0, -t), V(8, 6, 0)});                   // floor
  w.add({V(-t, 0, 0), V(0, 6, 2.5)});                 // west wall
  w.add({V(8, 0, 0), V(8 + t, 6, 2.5)});              // east wall
  w.add({V(-t, -t, 0), V(8 + t, 0, 2.5)});            // south wall
  w.add({V(-t, 6, 0), V(3.0, 6 + t, 2.5)});           // north wall, west of the door
  w.add({V(4.0, 6, 0), V(8 + t, 6 + t, 2.5)});        // north wall, east of the door
  w.add({V(2.0, 2.5, 0.72), V(3.4, 3.3, 0.76)});      // table top
  w.add({V(2.05, 2.55, 0), V(2.12, 2.62, 0.72)});     // table legs
  w.add({V(3.28, 2.55, 0), V(3.35, 2.62, 0.72)});
  w.add({V(2.05, 3.18, 0), V(2.12, 3.25, 0.72)});
  w.add({V(3.28, 3.18, 0), V(3.35, 3.25, 0.72)});
  w.add({V(5.2, 1.2, 0), V(5.6, 1.6, 2.5)});          // pillar
  w.add({V(6.2, 4.6, 0), V(7.8, 5.0, 1.1)});          // low shelf
  return w;
}

void scanInto(const BoxWorld& world, const Eigen::Vector3d& origin, double yaw_rad,
              const PinholeSpec& sensor, octomap::OcTree& tree, double pitch_rad) {
  octomap::Pointcloud cloud;
  const double fx = (sensor.width / 2.0) / std::tan(sensor.fov_h_rad / 2.0);
  const double fy = (sensor.height / 2.0) / std::tan(sensor.fov_v_rad / 2.0);
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  const double cp = std::cos(pitch_rad), sp = std::sin(pitch_rad);
  for (int v = 0; v < sensor.height; ++v) {
    for (int u = 0; u < sensor.width; ++u) {
      // Camera frame: x forward, y left, z up.
      const double left = -((u + 0.5) - sensor.width / 2.0) / fx;
      const double up = -((v + 0.5) - sensor.height / 2.0) / fy;
      Eigen::Vector3d d0(1.0, left, up);
      d0.normalize();
      // Pitch about the camera's y axis, then yaw about z.
      const Eigen::Vector3d d(cp * d0.x() - sp * d0.z(), d0.y(), sp * d0.x() + cp * d0.z());
      const Eigen::Vector3d dw(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
      if (auto t = world.cast(origin, dw, sensor.range_m)) {
        // A hair past the surface, so the hit lands in the voxel of the surface, not the one before it.
        const Eigen::Vector3d p = origin + dw * (*t + 1e-4);
        cloud.push_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
      }
    }
  }
  tree.insertPointCloud(cloud,
                        octomap::point3d(static_cast<float>(origin.x()), static_cast<float>(origin.y()),
                                         static_cast<float>(origin.z())),
                        sensor.range_m);
}

std::unique_ptr<octomap::OcTree> makeDemoOctree(double resolution_m) {
  auto tree = std::make_unique<octomap::OcTree>(resolution_m);
  const BoxWorld world = BoxWorld::demoRoom();
  const PinholeSpec sensor;
  const Eigen::Vector3d origin(1.2, 1.2, 0.5);
  const double pi = 3.14159265358979323846;
  const Eigen::Vector3d second(3.5, 1.0, 0.5);
  for (int k = 0; k < 8; ++k) {
    for (double pitch : {0.0, -0.5}) scanInto(world, origin, k * pi / 4, sensor, *tree, pitch);
  }
  for (double yaw : {0.0, pi / 4, pi / 2}) {
    for (double pitch : {0.0, -0.5}) scanInto(world, second, yaw, sensor, *tree, pitch);
  }
  // The sensor cannot see the floor right under the robot; the space the robot stood in is free, as
  // a mapping stack's footprint clearing would mark it (0.6 m around each pose, floor to 0.7 m).
  const int n = static_cast<int>(std::ceil(0.6 / resolution_m));
  for (const Eigen::Vector3d& o : {origin, second}) {
    const octomap::OcTreeKey c = tree->coordToKey(octomap::point3d(
        static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(0.5 * resolution_m)));
    for (int dz = 0; (dz + 0.5) * resolution_m < 0.7; ++dz)
      for (int dy = -n; dy <= n; ++dy)
        for (int dx = -n; dx <= n; ++dx) {
          if ((dx * dx + dy * dy) * resolution_m * resolution_m > 0.36) continue;
          const octomap::OcTreeKey k(static_cast<octomap::key_type>(c[0] + dx), static_cast<octomap::key_type>(c[1] + dy),
                                     static_cast<octomap::key_type>(c[2] + dz));
          tree->updateNode(k, false);
        }
  }
  return tree;
}

}  // namespace surfront
