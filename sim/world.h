// Simulation worlds (docs/design.md §7): a world is one triangle mesh in metres, z up, with the floor at
// floor_z and a start pose for the robot. Built-in procedural worlds (`office`, `workshop`), mesh files
// through Assimp and Gazebo SDF worlds through tinyxml2 (io/world_loader.h) all give this type.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace surfront {

// An indexed triangle mesh in metres; triangles wind counter-clockwise seen from outside.
struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;  // indices into vertices, counter-clockwise

  // The number of triangles; whether there are none.
  [[nodiscard]] std::size_t size() const { return triangles.size(); }
  [[nodiscard]] bool empty() const { return triangles.empty(); }
  // Appends `other` transformed by `pose` (applied after a per-axis `scale`).
  void append(const TriangleMesh& other, const Eigen::Isometry3d& pose = Eigen::Isometry3d::Identity(),
              const Eigen::Vector3d& scale = Eigen::Vector3d::Ones());
  // Axis-aligned bounds of the vertices referenced by triangles; empty box when there are none.
  [[nodiscard]] Eigen::AlignedBox3d bounds() const;
};

// Closed primitives centred at the origin (SDF's conventions): a box of the given full sizes, a
// cylinder along z, a sphere; a cone with its base disc at z = 0 and its apex at z = height.
[[nodiscard]] TriangleMesh makeBoxMesh(const Eigen::Vector3d& size);
[[nodiscard]] TriangleMesh makeCylinderMesh(double radius, double length, int segments = 32);
[[nodiscard]] TriangleMesh makeSphereMesh(double radius, int rings = 16, int segments = 32);
[[nodiscard]] TriangleMesh makeConeMesh(double radius, double height, int segments = 32);

// A named object of a world whose coverage a mission reports on its own (e.g. the workshop's cone).
struct Landmark {
  std::string name;
  Eigen::AlignedBox3d box;  // the object's bounds
};

// A simulation world: the mesh, the floor, the start pose, the region to explore and the landmarks.
struct World {
  std::string name;
  TriangleMesh mesh;
  double floor_z = 0.0;            // height of the floor surface the robot drives on
  // Whether the mesh has a floor there (a horizontal surface under the region) for the sensor to map;
  // a mesh of walls and furniture alone does not, and a mission on it maps no ground to drive on.
  bool has_floor = true;
  Eigen::Vector2d start{0.0, 0.0}; // robot start on the floor (x, y); must have clearance
  double start_yaw = 0.0;
  // The region a mission explores (x, y); the robot plans only inside it. Defaults to the mesh bounds.
  Eigen::AlignedBox2d region;
  std::vector<Landmark> landmarks;

  // The mesh's bounds.
  [[nodiscard]] Eigen::AlignedBox3d bounds() const { return mesh.bounds(); }
};

// The built-in worlds, deterministic (no randomness at all). `office`: 16 x 8 m, 2.5 m walls, rooms
// either side of a corridor joined by doors, desks and shelves. `workshop`: 12 x 15 m, tables, one
// with a construction cone on top (the paper's Fig. 8).
[[nodiscard]] World makeOfficeWorld();
[[nodiscard]] World makeWorkshopWorld();
// A 4 x 3 m closed room with one box in it: the tiny world of the tests and the CI's short missions.
[[nodiscard]] World makeTinyWorld();
// "office", "workshop", "tiny"; throws ParameterError for any other name.
[[nodiscard]] World builtinWorld(const std::string& name);
// The names builtinWorld accepts, in that order.
[[nodiscard]] const std::vector<std::string>& builtinWorldNames();

// True when a vertical cylinder of `radius_m` around `xy`, between heights z_lo and z_hi, touches no
// triangle (exact: each triangle is clipped to the height band and its xy shadow compared with the
// disc). The clearance test of a start pose; also usable for a robot footprint above the floor. It
// sees surfaces only: a cylinder wholly inside a solid, farther than the radius from its sides and with
// its top and bottom outside the band, counts as clear.
[[nodiscard]] bool hasClearance(const TriangleMesh& mesh, const Eigen::Vector2d& xy, double radius_m,
                                double z_lo, double z_hi);

}  // namespace surfront
