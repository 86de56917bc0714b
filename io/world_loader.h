// Worlds from files (docs/design.md §7): mesh files through Assimp and Gazebo SDF worlds through
// tinyxml2, both into the one-triangle-mesh World of sim/world.h.
//
// SDF is read the way a static-geometry simulator needs it, not as a physics description: every model
// is geometry (the <static> flag is ignored), a link contributes its <collision> shapes, or its
// <visual> shapes when it has no collision (prefer_visual swaps the two), and poses compose
// parent -> model -> link -> shape. What a world names but this reader cannot turn into triangles (a
// missing file, an unknown geometry, an include it cannot find) is an IoError naming the file, the
// element and its line: a silently incomplete world would make every coverage number on it wrong.
//
// Supported: <world> or a top-level <model>; <model> (nested too); <include> (<uri>, <pose>; <name>
// is ignored); <link>, <collision>, <visual>; geometry <box>, <cylinder>, <sphere>, <capsule>,
// <ellipsoid>, <mesh> (<uri>, <scale>; <submesh> is ignored and the whole file used), <plane>,
// <empty>. Poses are "x y z roll pitch yaw" (also degrees="true" and rotation_format="quat_xyzw").
// The relative_to and frame attributes are ignored: a pose is taken relative to its parent element,
// which is what SDF means when the attribute is absent or empty, and what every world we know uses.
// <frame>, <joint>, lights, sensors and plugins carry no geometry and are skipped.
//
// URIs: model://NAME/rest resolves against the models paths (the first one holding NAME/rest);
// file:// and plain paths are relative to the folder of the file that names them. A Fuel URL
// (https://fuel.../models/NAME) resolves NAME against the models paths too (nothing is downloaded);
// the two Fuel models every Gazebo world includes and that carry no walls, "Ground Plane" and "Sun",
// are built in when not found: Sun has no geometry, Ground Plane is a <plane> at z = 0.
//
// Planes: skip_ground_plane (the default) drops every <plane>: an infinite plane is not an object to
// explore, and a 100 x 100 m ground slab would swamp the region. When kept, a plane becomes a 0.02 m
// slab just under it, clipped (for a horizontal plane) to the xy bounds of the other geometry grown by
// 1 m; the region default then still comes from the other geometry. Note that some worlds have no
// other floor (the turtlebot3 house): keep the plane there when the sensor should see the floor.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <surfront/sim/world.h>

namespace surfront {

// A robot start pose on the floor: metres and radians (counter-clockwise from +x).
struct WorldStart {
  double x = 0.0;
  double y = 0.0;
  double yaw = 0.0;
};

// How loadWorld reads a world file and picks its defaults.
struct WorldLoadOptions {
  // Folders searched for model://NAME before the defaults <world folder>/../models and
  // <world folder>/models.
  std::vector<std::string> models_paths;
  // Start pose; by default the free spot nearest the bounds' centre (see loadWorld).
  std::optional<WorldStart> start;
  // Floor height; by default estimated from the mesh (see loadWorld).
  std::optional<double> floor_z;
  // Add a floor: a 0.02 m slab just under floor_z (by default the mesh's lowest point) over the xy
  // bounds of the geometry grown by 1 m, for a mesh without one (World::has_floor).
  bool add_floor = false;
  // Drop every <plane> (see "Planes" above).
  bool skip_ground_plane = true;
  // SDF links: their <visual> shapes rather than their <collision> shapes (which are what a link
  // without visuals falls back to). Collision shapes are the default, as Gazebo's ray sensors use them;
  // a camera sees the visuals, often far finer (the warehouse's shelves: 48 against 632 triangles).
  bool prefer_visual = false;
};

// One mesh file (OBJ, PLY, STL, DAE or anything else Assimp reads) in the file's units, with node
// transforms applied; COLLADA's <unit meter> scale is applied and its up axis turned into +z (Gazebo's
// convention: a Z_UP file keeps its coordinates, a Y_UP file is turned y -> z). Points and lines are
// dropped, polygons triangulated. Throws IoError naming the file when Assimp cannot read it or it holds
// no triangles.
[[nodiscard]] TriangleMesh loadMesh(const std::string& path);

// A world from a file: .world or .sdf (any case) is read as SDF, anything else as a mesh. The region
// is the xy bounds of the geometry. Defaults: floor_z is the highest large horizontal surface in the
// lowest 0.5 m of the mesh (a floor slab's top face; has_floor), else the mesh's min z (has_floor false
// unless add_floor); the start is the point
// nearest the bounds' centre, searched outwards on a 0.1 m grid, that has 0.4 m of clearance (a 0.3 m
// robot plus 0.1 m) from floor_z + 0.05 to floor_z + 1.5 m, else the centre itself. A folder (a
// Gazebo world package, say) is an IoError that names the .world and .sdf files in it and in its
// worlds/ subfolder.
[[nodiscard]] World loadWorld(const std::string& path, const WorldLoadOptions& options = {});

// The world of a ground-robot mission: the built-in world of that name (builtinWorld; options.start,
// when set, replaces its start), else the file loaded with loadWorld, its ground planes kept (the
// robot drives on the floor and its sensor must see it). Throws IoError naming `name` when it is
// neither a built-in world nor a file, and when the file's world has no floor (and
// options.add_floor is off): the sensor would map no ground for the robot to drive on.
[[nodiscard]] World loadMissionWorld(const std::string& name, WorldLoadOptions options = {});

// SDF from memory: URIs and the default models paths resolve against base_dir as if the text were a
// file in it; `source_name` names it in errors. The fuzz target's entry point.
[[nodiscard]] World loadSdfWorldFromString(const std::string& xml, const std::string& base_dir,
                                           const WorldLoadOptions& options = {},
                                           const std::string& source_name = "<sdf string>");

}  // namespace surfront
