// Stage 2 of the surface frontier pipeline (docs/design.md §3.2, paper §III-A): 3D edge voxels of the
// mapped surfaces, by the angle criterion for one-voxel-thin surfaces and the normal-deviation test of
// the paper for the rest.
#pragma once

#include <numbers>

#include <surfront/kernels/frontier_types.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Parameters of detectEdges (stage 2).
struct EdgeParams {
  // Largest angular gap between consecutive occupied neighbours projected onto the tangent plane
  // above which a voxel is an edge, radians, in (0, pi). pi/2 (docs/design.md §3.2): the rim of a
  // sheet leaves a half plane (pi) empty, a sheet's interior on the grid has gaps of pi/4, a
  // staircase step pi/2 (exactly pi/2 is not an edge).
  double theta_gap_rad = std::numbers::pi / 2;
  // Neighbours whose direction lies within this angle of the tangent plane form the surface patch
  // of the normal-deviation test, radians, in (0, pi/2). 50 degrees: wide enough to take in the
  // voxels diagonally across a thick slab's rounded corner (45 degrees off a diagonal normal), which
  // are the only ones showing its deviation, and clear of the grid's 45 and 54.7 degree directions.
  double theta_t_rad = 50.0 * std::numbers::pi / 180.0;
  // Mean |n_i x n_q| (the sine of the angle between normals; unitless) over the patch above which a
  // voxel is an edge, in (0, 1). 0.35 (about 20 degrees): the rows beside a thick slab's rounded rim
  // score 0.47 to 0.53 and must be edges; the crease of two thin walls scores 0.34 and need not be
  // (the boundary filter would remove it). On a real map a higher kappa removes many edges but
  // changes the surface frontier far less.
  double kappa = 0.35;

  // Throws ParameterError naming the field for an out-of-range value.
  void validate() const;
};

// The edge voxels among the exposed voxels, in exposed order, with their normals. A voxel is an edge
// if the largest gap (a) exceeds theta_gap, or else (b) its patch (neighbours with a valid normal
// within theta_t of its tangent plane) deviates by more than kappa on average. Voxels without a valid
// normal (fewer than 3 occupied neighbours: isolated returns and one-voxel lines, no surface) are
// never edges, so they never become surface frontiers. The output is the same for any thread count.
// `normals` must be computeNormals(store) of the current store (ParameterError otherwise).
[[nodiscard]] VoxelSet detectEdges(const VoxelStore& store, const SurfaceNormals& normals,
                                   const EdgeParams& params = {}, bool threaded = true);

}  // namespace surfront
