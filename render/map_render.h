// Images of a 3D map (docs/design.md §8: "Embree ray-cast image of the map with frontiers, views and
// trajectory"; the paper's Fig. 10): one ray per pixel through Visibility's first-hit query over the
// exposed faces of occupied voxels, each hit shaded by its face normal (Lambert, a light fixed to the
// camera) and coloured by the voxel's height, as OctoMap viewers do. The robot's trajectory and
// optional markers are drawn over it through the same camera; parts hidden behind surfaces are
// drawn faded, so a path inside a building still shows. Pixels are independent, so the image does
// not depend on the thread count.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>
#include <surfront/render/png_writer.h>

namespace surfront {

// A point drawn over a render as a disc (e.g. a frontier representative).
struct MapMarker {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // metres
  Rgb colour = {255, 140, 0};
  double radius_px = 4.0;
};

// What a render shows and how: image size, camera, cut, overlays and annotations.
struct MapRenderOptions {
  int width = 1024, height = 768;  // pixels, each in [16, 16384]
  enum class View { kPerspective, kTopDown };
  View view = View::kPerspective;
  // Perspective camera. Defaults: target the centre of the bounds (occupied voxels, trajectory and
  // markers); the eye in direction azimuth_deg from it, elevation_deg above the horizontal, as close
  // as keeps everything in the frame. The default azimuth puts the eye above the (min x, min y)
  // corner side, 30 degrees off square to the longer horizontal side, so that a long map runs across
  // the wide image. Ignored by kTopDown, which is orthographic, looks straight down, and fits the
  // bounds' x-y extent into the image with a 5% margin on each side (square pixels, +x right, +y up,
  // centred).
  std::optional<Eigen::Vector3d> eye, target;
  double fov_y_deg = 45.0;       // vertical field of view, in (1, 170)
  double elevation_deg = 50.0;   // of the default eye, in [0, 90]
  std::optional<double> azimuth_deg;  // of the default eye: counter-clockwise from +x, seen from above
  // Cut away everything above this height (a ceiling that would hide the rooms); the cut faces of
  // voxels it crosses are drawn as caps.
  std::optional<double> max_z;
  bool threaded = true;  // the scene build and the pixel loop
  Rgb trajectory_colour = {215, 25, 35};
  double trajectory_px = 3.0;  // line width
  std::vector<MapMarker> markers;  // e.g. frontier representatives, drawn under the trajectory
  std::string caption;             // top-left text, e.g. the map's name
  bool height_legend = true;       // colour bar with the height range, top right
  bool voxel_edges = true;         // darken voxel edges where voxels are at least 5 pixels wide
  bool outlines = true;            // darken pixels beside a jump in depth (silhouettes, wall tops)
};

// Inclusive world bounds of what a render shows; empty when there is nothing to show.
struct MapBounds {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  bool empty = true;
  bool has_voxels = false;  // some occupied voxel (not only trajectory or markers)
  double voxel_z_lo = 0.0, voxel_z_hi = 0.0;  // the occupied voxels' height range (colour map)
  // What the default perspective camera keeps in the frame: per block, the box of its occupied voxels
  // (tighter than one box around everything for an L-shaped or sparse map), and the points.
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> block_boxes;
  std::vector<Eigen::Vector3d> points;
};
// Occupied voxels (their cubes, cut at max_z), trajectory points and markers.
[[nodiscard]] MapBounds mapBounds(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                                  const MapRenderOptions& options);

// The camera of a render: pixel rays and projection of points, in canvas coordinates (pixel (i, j)
// covers [i, i + 1) x [j, j + 1)).
struct MapCamera {
  MapRenderOptions::View view = MapRenderOptions::View::kPerspective;
  int width = 1, height = 1;
  // Perspective: eye and orthonormal basis (forward into the image, right, up); tan of half the
  // vertical field of view.
  Eigen::Vector3d eye = Eigen::Vector3d::Zero(), forward = Eigen::Vector3d::UnitX(),
                  right = Eigen::Vector3d::UnitY(), up = Eigen::Vector3d::UnitZ();
  double tan_half_fov = 0.4;
  // Top-down: the world x-y at the image centre, metres per pixel, and the height rays start at.
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double metres_per_pixel = 1.0;
  double top_z = 0.0;

  // The ray through canvas point (px, py): origin and unit direction.
  void ray(double px, double py, Eigen::Vector3d* origin, Eigen::Vector3d* direction) const;
  // Canvas x, y and the distance along the ray of a point; nullopt when it is behind the eye.
  [[nodiscard]] std::optional<Eigen::Vector3d> project(const Eigen::Vector3d& p) const;
};
// The camera renderMap uses for these bounds and options (the defaults of MapRenderOptions applied).
// Throws ParameterError for bad sizes, field of view, elevation, or an eye on the target.
[[nodiscard]] MapCamera mapCamera(const MapBounds& bounds, const MapRenderOptions& options);

// Height colour map, t in [0, 1] from low to high (clamped).
[[nodiscard]] Rgb heightColour(double t);

// Wall times and counts of one render.
struct MapRenderStats {
  double scene_ms = 0.0;  // the Embree scene over the exposed faces
  double trace_ms = 0.0;  // one ray per pixel, shading
  double total_ms = 0.0;  // the whole render, overlays included
  std::size_t hits = 0;   // pixels that show a voxel
};

// The render; an empty store (and no trajectory) gives a white image with a note. Throws
// ParameterError for bad options.
[[nodiscard]] RgbCanvas renderMap(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                                  const MapRenderOptions& options = {}, MapRenderStats* stats = nullptr);
// Writes renderMap's PNG atomically. Throws ParameterError for bad options and IoError naming the
// path when it cannot write.
void writeMapRender(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                    const MapRenderOptions& options, const std::string& path, MapRenderStats* stats = nullptr);

}  // namespace surfront
