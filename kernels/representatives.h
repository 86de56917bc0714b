// Surface frontier representatives (docs/design.md §3.7, paper §III-F): segments cut into pieces of at
// most `interval_m`, one representative per piece with its tangent, normal and surface-projection
// vector s.
#pragma once

#include <numbers>
#include <vector>

#include <surfront/kernels/frontier_types.h>

namespace surfront {

// Parameters of makeRepresentatives (stage 7).
struct RepresentativeParams {
  // Longest piece of a segment one representative stands for. 0.5 m is the paper's value (§III-F).
  double interval_m = 0.5;
  // Elements on each side of a representative's voxel over which its tangent is taken (a chord) and
  // its normal averaged. 3, as the curvature scale: long enough to smooth the digital staircase and
  // PCA noise, short enough (0.6 m at 0.1 m) to stay inside one 0.5 m piece's neighbourhood.
  int window_k = 3;
  // How far on each side of the rim the store is probed to tell the mapped side from the unknown
  // one. 0.3 m (three voxels at 0.1 m) reaches past a ragged rim and the thinning's offset from the
  // true edge without running into the next surface.
  double probe_distance_m = 0.3;
  // is_floor when the normal is within this angle of +z. pi / 6 (30 degrees): PCA normals of 0.1 m
  // voxels at a rim scatter by 10 to 20 degrees, and slopes steeper than 30 degrees are not floor
  // for a ground robot.
  double floor_max_angle_rad = std::numbers::pi / 6.0;
};

// Throws ParameterError naming the parameter when a value is out of range.
void validateRepresentativeParams(const RepresentativeParams& params);

// One representative per piece: a segment of length L is cut into ceil(L / interval_m) (at least
// one) pieces of equal arc length along its polyline of voxel centres (segmentPolyline). Per piece:
// corner_1/2 are the points of the polyline at the piece's ends (voxel centres at segment ends),
// parent_corner_1/2 the segment's ends; p is the centre of the segment's own voxel closest in arc
// length to the piece's midpoint (the earlier one on ties); f_grad the unit chord over window_k
// elements on each side; n the mean of the contour normals over that window, made orthogonal to
// f_grad; s = +- f_grad x n, the sign chosen by probing the store up to probe_distance_m on both
// sides (in the surface and one voxel above it along n): s points to the side with more Unknown
// voxels, on a tie away from the side with more Occupied ones, and on a full tie stays f_grad x n.
// Representatives come in segment order, then along each segment, with id = position in the list.
// Parallel over segments when `threaded` and there are more than a few.
//
// Throws ParameterError when a segment does not fit its contour list.
[[nodiscard]] std::vector<Representative> makeRepresentatives(
    const VoxelStore& store, const std::vector<Contour>& contours,
    const std::vector<Segment>& segments, const RepresentativeParams& params = {}, bool threaded = true);

}  // namespace surfront
