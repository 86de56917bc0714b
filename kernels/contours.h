// Chaining of the thinned frontier voxels into ordered contours (docs/design.md §3.5, paper §III-D).
#pragma once

#include <vector>

#include <surfront/kernels/frontier_types.h>

namespace surfront {

// Parameters of extractContours (stage 5).
struct ContourParams {
  // Contour ends closer than this, and mutually nearest, are joined. 0.3 m is three voxels at the
  // paper's 0.1 m map: it bridges the one- or two-voxel holes that sensor noise leaves in a rim,
  // while staying well below the 0.5 m representative interval, so distinct boundaries are not
  // fused.
  double d_merge_m = 0.3;
  // Contours shorter than this (after merging) are dropped. 0.2 m removes the one- and two-voxel
  // fragments and spurs that noise and thinning leave at 0.1 m, but keeps any real rim a robot
  // could usefully look at (three voxels or more).
  double min_contour_length_m = 0.2;
  // Branches from a junction to a free end shorter than this are pruned before chaining for good.
  // The hit-or-miss thinning leaves such bars and forks at the ends of bands and at corners (about
  // half the band's width long); 0.3 m clears them for bands up to six voxels wide at 0.1 m, while
  // a real side branch a robot should look at is longer. 0 disables pruning.
  double max_spur_length_m = 0.3;
};

// Throws ParameterError naming the parameter when a value is out of range (negative or not finite).
void validateContourParams(const ContourParams& params);

// Chains the voxels of `thinned` (26-connectivity) into contours. The voxel graph is first reduced
// to the edges that no shorter two-edge path replaces (a diagonal step beside a face step is not a
// branch), then walked from every end point and junction to the next one; the cycles left over
// become closed contours. A junction voxel ends each contour that reaches it. Spurs (junction to
// free end, shorter than max_spur_length_m) are removed, but for their junction voxel, and the rest
// is walked again; a walk that returns to its own junction is a closed contour. Ends are then
// merged in rounds: in each, every free end picks the nearest free end within d_merge_m that it may
// pair with (equal distances prefer the straighter continuation, judged on the directions of the
// two ends' own unmerged contours, then the smaller end names, 2 c + side in the canonical order
// before merging), and the pairs that picked each other are taken in that order: two ends of
// different contours join them (where the two ends are one voxel, it is listed once); the two ends
// of one contour close it when it is at least 4 d_merge_m long and has more than two voxels (and may
// not pair otherwise). Rounds go on until no pair is taken. A merged contour may have consecutive
// elements up to d_merge_m apart; its length counts the gap. Contours shorter than
// min_contour_length_m are dropped last.
//
// The voxels must lie within OctoMap's key range (as a VoxelStore's do); others are a ParameterError.
//
// Output is canonical, so it does not depend on the thread count or on the order of `thinned`: each
// contour is the lexicographically smallest of the voxel sequences that describe it (an open one
// read from either end, a closed one from any voxel either way round: it starts at its smallest
// voxel), and contours are sorted by their voxel sequences. Parallel over voxels where the work is
// per voxel, and over ends in the merging rounds, when `threaded` (small inputs stay on the calling
// thread either way).
[[nodiscard]] std::vector<Contour> extractContours(const VoxelSet& thinned, double resolution_m,
                                                   const ContourParams& params = {}, bool threaded = true);

}  // namespace surfront
