// Clustering of free-space frontier voxels into patches (docs/design.md §4; the paper's §V-A baseline,
// after Dornhege and Kleiner, clusters them into patches of radius 0.25 m).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>

namespace surfront {

// Parameters of clusterFrontiers.
struct ClusterParams {
  // Patch radius: every voxel of a patch has its centre within radius_m of the centre of the patch's
  // seed voxel. 0.25 m is the paper's value (§V-A).
  double radius_m = 0.25;
};

// Throws ParameterError naming the parameter when `params` cannot be used with a store of resolution
// `resolution_m`: radius_m must be finite, positive and at most kMaxClusterRadiusVoxels voxels.
void validateClusterParams(const ClusterParams& params, double resolution_m);
// A seed's claim scans the blocks its radius box overlaps, (2 r / 8 + 1)^3 of them: beyond 64 voxels a
// seed costs thousands of block lookups. 0.25 m is 2.5 voxels at 0.1 m, 5 at 0.05 m.
inline constexpr double kMaxClusterRadiusVoxels = 64.0;

// One patch of free-space frontier voxels, the baseline's view target.
struct FrontierPatch {
  std::uint32_t id = 0;                          // position in the returned list
  Eigen::Vector3d p = Eigen::Vector3d::Zero();   // centroid of the voxel centres, metres
  Eigen::Vector3d n = Eigen::Vector3d::Zero();   // unit normal toward the unknown side
  std::uint32_t nvx = 0;                         // = voxels.size()
  std::vector<Index3> voxels;                    // voxels[0] is the seed; the rest in input order
};

// Greedy clustering. The frontier is bucketed into the 8^3 blocks of a spatial hash (per block a
// membership and a still-unclaimed bitmask, so a claim costs a few word operations per block its
// radius box overlaps), and the blocks into cubic tiles of whole blocks at least two radii wide. Tiles
// are processed in 8 colour phases by the parity of their tile coordinates. Within a tile, the first
// voxel (in input order) not yet in a patch seeds a patch that takes every voxel not yet in a patch
// whose centre lies within radius_m of the seed's centre (relative tolerance 1e-9, so a radius that is
// a multiple of the resolution includes the voxels at exactly that distance). Two tiles of one colour
// are two radii apart, so they never compete for a voxel: the tiles of a phase run in parallel and the
// result equals the serial greedy in (colour, tile, input) order for any thread count.
//
// Every frontier voxel ends up in exactly one patch. `n` is the normalised sum, over the patch's
// voxels, of the unit directions to their Unknown face neighbours; where that sum vanishes (Unknown on
// opposite sides of a thin sheet) it is the seed's first Unknown face direction (kNeighborOffsets
// order), and it is zero only when no voxel of the patch has an Unknown face neighbour (the input was
// not a frontier). `frontier` must hold distinct voxels (ParameterError otherwise). Patches are
// returned in (colour, tile, seed) order with `id` = position.
[[nodiscard]] std::vector<FrontierPatch> clusterFrontiers(const VoxelStore& store,
                                                          const std::vector<Index3>& frontier,
                                                          const ClusterParams& params = {},
                                                          bool threaded = true);

}  // namespace surfront
