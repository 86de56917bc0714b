// Thinning of the surface frontier voxels to one voxel thick lines (docs/design.md §3.4, paper §III-C):
// 2D hit-or-miss thinning in each voxel's tangent plane with the two structuring elements of the
// paper's Fig. 4 and their rotations.
#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <surfront/kernels/frontier_types.h>

namespace surfront {

// Parameters of thinFrontier (stage 4).
struct ThinningParams {
  // Upper bound on full passes (one pass = every element orientation once). Each pass peels at most
  // one voxel from each side of a band, so 256 thins bands up to ~500 voxels wide, far beyond any
  // frontier band; it exists only so that a malformed input cannot loop forever.
  int max_passes = 256;
  // Also remove a voxel when another frontier voxel lies right above it along its normal (both
  // project to the centre cell, which the 2D elements cannot see): without it a rim that is two
  // voxels thick along the normal (sensor noise on a floor) stays two voxels thick after thinning.
  bool remove_stacked = true;
};

// Throws ParameterError naming the parameter when a value is out of range.
void validateThinningParams(const ThinningParams& params);

// The 3 x 3 tangent-plane grid of a voxel: bit (b + 1) * 3 + (a + 1) for the cell at in-plane
// coordinates (a, b), a, b in {-1, 0, 1}; bit 4 is the voxel itself.
using ThinningGrid = std::uint16_t;

// A hit-or-miss element: it matches a grid when every `hit` cell is set and every `miss` cell is
// clear.
struct ThinningElement {
  ThinningGrid hit = 0;
  ThinningGrid miss = 0;
};

// The eight element orientations in the order the sub-passes apply them: B1, B2, then both rotated
// by 90 degrees, and so on (B2 is B1 turned by 45 degrees, so this is the usual 45-degree
// sequence).
[[nodiscard]] const std::array<ThinningElement, 8>& thinningElements();

// In-plane axes (u, w) of a voxel with unit normal n, from the global +z axis (or +x when n is
// within ~25 degrees of vertical, where z projects poorly), so that neighbours with similar normals
// get the same frame and a grid's rows mean the same on both sides. (u, w, n) is right-handed.
void tangentFrame(const Eigen::Vector3f& n, Eigen::Vector3f* u, Eigen::Vector3f* w);

// Cell index (0..8) of a neighbour at integer offset d in the frame (u, w); 4 when it projects onto
// the centre (it lies along the normal).
[[nodiscard]] int thinningCell(const Eigen::Vector3f& d, const Eigen::Vector3f& u,
                               const Eigen::Vector3f& w);

// Removes frontier voxels whose projected grid matches an element orientation. One sub-pass per
// orientation (preceded by the stacked-voxel sub-pass when enabled), each evaluated against a
// snapshot of the previous sub-pass and written to a separate buffer, so the result does not depend
// on the thread count or the input order of equal sets; passes repeat until one removes nothing.
// The survivors keep their input order and normals. Voxels with a zero normal are never removed.
[[nodiscard]] VoxelSet thinFrontier(const VoxelSet& frontier, const ThinningParams& params = {},
                                    bool threaded = true);

}  // namespace surfront
