// Stage 3 of the surface frontier pipeline (docs/design.md §3.3, paper §III-B): from the 3D edge
// voxels, the surface frontier voxels: edges that touch unmapped space and lie on a surface's boundary
// rather than on a crease or corner of mapped surfaces.
#pragma once

#include <numbers>

#include <surfront/kernels/frontier_types.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Parameters of filterBoundary (stage 3).
struct BoundaryParams {
  // Distance a surface trace must run in both directions for the edge voxel to be inside a surface
  // (a crease or corner) rather than on its boundary, metres, in (0, 10]. 0.3 m: the paper's value,
  // it folds around the rim of surfaces up to 0.3 m thick.
  double d_thickness_m = 0.3;
  // Half side of the cube of edge voxels whose principal axis gives the edge direction, voxels, 1 or 2.
  // 2: five voxels of an edge line against at most three across it on a thick slab's rim.
  int edge_axis_radius_vox = 2;
  // A trace steps only onto a surface neighbour within this angle of its direction, radians, in
  // (0, pi/2). 60 degrees: a diagonal step around a right-angled crease or fold is 45 degrees off, and a
  // step sideways along a sheet's rim (90 degrees) is refused, which ends the trace there.
  double max_step_angle_rad = std::numbers::pi / 3;
  // Two traces whose directions come within this angle have folded around the surface's rim, radians,
  // in (0, pi/2). 45 degrees: traces over a crease stay 90 degrees apart, traces around the rim of a
  // slab come within 0 to 45 degrees once both have turned the corner.
  double fold_angle_rad = std::numbers::pi / 4;

  // Throws ParameterError naming the field for an out-of-range value.
  void validate() const;
};

// The surface frontier voxels among `edges` (detectEdges' output), in exposed order, with normals:
// (a) edge voxels with at least one of their six faces Unknown; (b) of those, the ones where a surface
// trace from the voxel along u1 = e x n or -u1 (e: the principal axis of the edge voxels nearby,
// n: the normal), one voxel per step onto the exposed occupied neighbour best aligned with the
// direction, re-projected onto each voxel's tangent plane, runs out of surface, or where the two
// traces fold onto the same direction, before both have run d_thickness_m. Every output voxel is
// occupied with an Unknown face neighbour. The output is the same for any thread count.
[[nodiscard]] VoxelSet filterBoundary(const VoxelStore& store, const SurfaceNormals& normals,
                                      const VoxelSet& edges, const BoundaryParams& params = {},
                                      bool threaded = true);

}  // namespace surfront
