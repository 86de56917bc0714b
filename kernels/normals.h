// Stage 1 of the surface frontier pipeline (docs/design.md §3.1): a normal per exposed voxel by PCA of
// the occupied voxel centres around it, oriented toward open space.
#pragma once

#include <surfront/kernels/frontier_types.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Parameters of computeNormals (stage 1).
struct NormalParams {
  // Half side of the cube of voxels whose centres are fitted, in voxels: 1 (3^3) or 2 (5^3). 1 keeps
  // the faces of a crease and the rim of a thin sheet apart (the scene tests pass with both) and is
  // cheaper; 2 smooths noisy real maps (fewer edges) at the price of rounding creases and thin
  // corners.
  int radius_vox = 1;

  // Throws ParameterError naming the field for an out-of-range value.
  void validate() const;
};

// A normal for every voxel of store.exposedVoxels(), in that order. The normal is the eigenvector of
// the smallest eigenvalue of the covariance of the occupied voxel centres in the (2r+1)^3 cube
// (the voxel itself included), signed to point away from their centroid; where that is a tie (a
// symmetric neighbourhood such as a one-voxel-thick sheet), toward the Free cells of the cube, then
// toward its Unknown cells, then toward +z, +y, +x. Voxels with fewer than 3 occupied neighbours in
// the cube get valid = 0 and a zero normal. The output is the same for any thread count.
// Throws ParameterError for invalid params and std::logic_error when the exposed list is stale.
[[nodiscard]] SurfaceNormals computeNormals(const VoxelStore& store, const NormalParams& params = {},
                                            bool threaded = true);

}  // namespace surfront
