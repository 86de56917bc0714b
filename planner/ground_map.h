// The ground robot's 2D map (docs/design.md §6): one cell per map column at map resolution, classified
// from the voxels in the robot's height band, with clearance from an exact Euclidean distance
// transform.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <surfront/map/voxel_store.h>

namespace surfront {

enum class GroundCell : std::uint8_t { kUnknown = 0, kTraversable = 1, kObstacle = 2 };

// How the store's columns become ground cells: the floor, the robot's height band, the clearance from
// Unknown cells and the exploration region.
struct GroundMapParams {
  // Height of the floor surface (the top of the floor voxels), used when estimate_floor is false or
  // when the map has no floor layer to estimate it from.
  double floor_z_m = 0.0;
  // Real maps do not sit at z = 0: take the floor from the map's dominant horizontal occupied layer.
  bool estimate_floor = true;
  // The robot's band: the voxel layers that overlap (floor + step, floor + robot height] (bandLayers).
  double step_height_m = 0.1;
  double robot_height_m = 0.6;
  // C_free also keeps this far (cell centre to cell centre, metres) from Unknown cells: a column whose
  // band was never fully seen may hide an obstacle (a crate face the sensor drove past sideways).
  // 0 disables it; paths never enter Unknown cells either way.
  double unknown_clearance_m = 0.0;
  // A column whose band was not fully seen is still traversable when its floor voxel was seen
  // occupied and no band voxel is occupied: the rays that reached that floor found nothing standing on
  // it (an obstacle there would have hidden the floor). The sensor sees the floor farther away than the
  // band above it (the band's lowest layer only within about 70% of the range), so without this the
  // ground the robot may drive on trails the floor it has seen by metres.
  bool seen_floor_traversable = true;
  // The exploration region (x, y, metres): cells whose centre lies outside this closed box are never
  // in C_free. Empty (the default) is unbounded.
  Eigen::AlignedBox2d region;
};

// Throws ParameterError naming the parameter.
void validateGroundMapParams(const GroundMapParams& params);

// The voxel layers (z indices, inclusive) of the robot's band over a floor at floor_z_m: from the first
// whose top lies above floor + step to the last whose bottom lies at or below floor + robot height. A
// layer that only touches the robot's top counts: geometry there (a table's underside at the robot's
// height) meets its housing. Empty (first > last) when the band is thinner than a layer's reach.
[[nodiscard]] std::pair<int, int> bandLayers(double floor_z_m, double step_height_m, double robot_height_m,
                                             double resolution_m);

// The floor height estimated from the store: the top of the z layer holding the most occupied voxels
// whose upper face neighbour is known Free (a floor seen from above; a ceiling has free space below it,
// a wall's voxels are covered by the wall above them). Ties go to the lowest layer. Returns false when
// no occupied voxel has Free above it.
[[nodiscard]] bool estimateFloorZ(const VoxelStore& store, double* floor_z_m);

// A grid of ground cells over the store's known columns, each traversable, obstacle or Unknown, with
// its clearance. Immutable once built, so any number of threads may read it.
class GroundMap {
 public:
  // An empty grid (no cell is inside()).
  GroundMap() = default;
  // Classifies the columns of the store's known bounds (a one-cell Unknown margin around them, so a
  // robot can never be planned off the map's edge). Parallel over blocks when `threaded`; the same map
  // for any thread count. Throws ParameterError for bad parameters (validateGroundMapParams).
  GroundMap(const VoxelStore& store, const GroundMapParams& params, bool threaded = true);

  // Cell edge (the store's resolution), metres.
  [[nodiscard]] double resolution() const { return resolution_m_; }
  // The floor height used, and whether it was estimated from the store (else floor_z_m).
  [[nodiscard]] double floorZ() const { return floor_z_m_; }
  [[nodiscard]] bool floorEstimated() const { return floor_estimated_; }
  // Grid size in cells.
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  // Voxel x, y index of cell (0, 0).
  [[nodiscard]] Eigen::Vector2i origin() const { return origin_; }
  [[nodiscard]] std::size_t cellCount() const { return cells_.size(); }

  // Whether (cx, cy) is a cell of the grid.
  [[nodiscard]] bool inside(int cx, int cy) const { return cx >= 0 && cy >= 0 && cx < width_ && cy < height_; }
  // Row-major index of a cell inside the grid (into cells() and the per-cell vectors).
  [[nodiscard]] int linear(int cx, int cy) const { return cy * width_ + cx; }
  // Cell of a world point's x, y (may lie outside the grid; check inside()).
  [[nodiscard]] Eigen::Vector2i cellOf(double x_m, double y_m) const;
  // World x, y of a cell's centre, metres (also for cells outside the grid).
  [[nodiscard]] Eigen::Vector2d cellCentre(int cx, int cy) const;

  // The class of a cell inside the grid.
  [[nodiscard]] GroundCell cell(int cx, int cy) const { return static_cast<GroundCell>(cells_[linear(cx, cy)]); }
  // Distance from the cell's centre to the nearest obstacle cell's centre, metres; +infinity when the
  // map has no obstacle.
  [[nodiscard]] double clearance(int cx, int cy) const;
  // Squared clearance in cells^2 (exact integers from the distance transform); -1 when no obstacle.
  [[nodiscard]] std::int64_t clearanceSquaredCells(int cx, int cy) const { return dist2_[linear(cx, cy)]; }
  // Distance from the cell's centre to the nearest Unknown cell's centre, metres; +infinity when
  // unknown_clearance_m is 0 (then it is not computed).
  [[nodiscard]] double unknownClearance(int cx, int cy) const;
  // C_free: traversable with clearance >= radius_m, unknown clearance >= unknown_clearance_m, centre
  // inside the region.
  [[nodiscard]] bool inCFree(int cx, int cy, double radius_m) const;
  // The cell's centre lies in the exploration region (always true without one).
  [[nodiscard]] bool inRegion(int cx, int cy) const;
  // The exploration region (empty: unbounded).
  [[nodiscard]] const Eigen::AlignedBox2d& region() const { return region_; }

  // Every cell's GroundCell value, by linear().
  [[nodiscard]] const std::vector<std::uint8_t>& cells() const { return cells_; }

 private:
  double resolution_m_ = 0.1;
  double floor_z_m_ = 0.0;
  bool floor_estimated_ = false;
  int width_ = 0, height_ = 0;
  Eigen::Vector2i origin_ = Eigen::Vector2i::Zero();
  Eigen::AlignedBox2d region_;        // empty: unbounded
  std::vector<std::uint8_t> cells_;   // GroundCell
  std::vector<std::int64_t> dist2_;   // squared distance to the nearest obstacle, cells^2; -1: none
  std::vector<std::int64_t> unknown_dist2_;  // the same to the nearest Unknown cell; empty when not needed
  double unknown_clearance_m_ = 0.0;
};

// Exact squared Euclidean distance transform of a width x height grid (row-major): for each cell the
// squared distance in cells to the nearest cell with `feature` != 0, or -1 when there is none.
// Felzenszwalb and Huttenlocher's lower envelope of parabolas, separable: columns, then rows, each in
// parallel when `threaded` (every line is independent, so the result does not depend on threads).
[[nodiscard]] std::vector<std::int64_t> squaredDistanceTransform(const std::vector<std::uint8_t>& feature,
                                                                 int width, int height, bool threaded = true);

}  // namespace surfront
