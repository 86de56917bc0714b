// Segmentation of contours at corners (docs/design.md §3.6, paper §III-E), so that the frontier of a
// floor and the frontier of a wall standing on it part ways.
#pragma once

#include <cstdint>
#include <numbers>
#include <vector>

#include <surfront/kernels/frontier_types.h>

namespace surfront {

// Parameters of segmentContours (stage 6).
struct SegmentationParams {
  // Arc offset, in contour elements (voxels), of the two points the curvature angle is measured to.
  // 3 is the design's default: one or two voxels would see the staircase of every digital diagonal
  // as a bend, many more would round off corners of short rims.
  int curvature_k = 3;
  // Elements whose curvature angle is below this are corner candidates. 2 pi / 3 (120 degrees)
  // catches turns of 60 degrees or more (a wall meeting a floor turns by 90), while digital lines
  // of any slope measure at least ~160 degrees at k = 3.
  double theta_corner_rad = 2.0 * std::numbers::pi / 3.0;
  // A candidate is spurious, and dropped, when the lines from it to its neighbouring candidates (or
  // the contour's ends) meet at more than this angle, i.e. are nearly collinear. 5 pi / 6 (150
  // degrees): a real corner stays well below it at that larger scale, a one-voxel jog of a straight
  // rim does not.
  double theta_collinear_rad = 5.0 * std::numbers::pi / 6.0;
};

// Throws ParameterError naming the parameter when a value is out of range.
void validateSegmentationParams(const SegmentationParams& params);

// Curvature angle (radians, in [0, pi]) of every element of a contour: the angle between
// p[i - k] - p[i] and p[i + k] - p[i], indices wrapping on closed contours. pi (straight) where the
// contour is too short for it: within k of an open contour's ends, or everywhere on a closed
// contour of at most 2 k elements.
[[nodiscard]] std::vector<double> curvatureAngles(const Contour& contour, int k);

// The contour elements a segment's polyline runs through: begin .. end - 1, then the element at
// `end` (wrapped) when another segment starts there (always on a closed contour), so that the
// segments of a contour share their corner points and their lengths add up to the contour's length.
[[nodiscard]] std::vector<std::uint32_t> segmentPolyline(const Contour& contour,
                                                         const Segment& segment);
// The same elements without a list: they are i % contour.voxels.size() for i in [segment.begin,
// segmentPolylineEnd(contour, segment)) (an empty range for an empty contour).
[[nodiscard]] std::uint32_t segmentPolylineEnd(const Contour& contour, const Segment& segment);

// Splits every contour at its corners: candidates below theta_corner_rad, kept only where they are
// the strict minimum within k elements (the earlier one on ties), then the spurious ones dropped,
// most collinear first, re-judging the rest after each drop. A corner starts the segment after it.
// Segments come in contour order, then along the contour; a closed contour's last segment wraps
// (end > size). Parallel over contours when `threaded` and there are more than a few.
[[nodiscard]] std::vector<Segment> segmentContours(const std::vector<Contour>& contours,
                                                   double resolution_m,
                                                   const SegmentationParams& params = {},
                                                   bool threaded = true);

}  // namespace surfront
