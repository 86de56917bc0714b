#include <surfront/kernels/representatives.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Geometry>
#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/kernels/segmentation.h>

namespace surfront {

namespace {

// Pieces per segment: a length within this relative tolerance of a multiple of the interval is not
// cut into one extra sliver.
constexpr double kPieceTolerance = 1e-9;

// Segments per task: a segment's pieces are a few microseconds of probing, less than waking the pool.
constexpr std::size_t kSegmentGrain = 8;

// A unit vector orthogonal to v (unit), chosen from the global axes so that it is deterministic.
Eigen::Vector3d anyOrthogonal(const Eigen::Vector3d& v) {
  const Eigen::Vector3d ref =
      std::abs(v.z()) < 0.9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  return (ref - ref.dot(v) * v).normalized();
}

std::string segmentName(std::size_t i) {
  return "makeRepresentatives: segment " + std::to_string(i);
}

void checkSegment(const std::vector<Contour>& contours, const Segment& s, std::size_t i) {
  if (s.contour >= contours.size()) {
    throw ParameterError(segmentName(i) + " refers to contour " + std::to_string(s.contour) +
                         " of " + std::to_string(contours.size()));
  }
  const Contour& c = contours[s.contour];
  const std::size_t n = c.voxels.size();
  if (c.normals.size() != n) {
    throw ParameterError(segmentName(i) +
                         ": its contour's normals are not aligned with its voxels");
  }
  const bool ok =
      s.begin < s.end && s.begin < n && s.end - s.begin <= n && (c.closed || s.end <= n);
  if (!ok) {
    throw ParameterError(segmentName(i) + ": element range [" + std::to_string(s.begin) + ", " +
                         std::to_string(s.end) + ") does not fit a " +
                         (c.closed ? "closed" : "open") + " contour of " + std::to_string(n) +
                         " elements");
  }
}

struct Polyline {
  std::vector<std::uint32_t> elements;  // contour elements, see segmentPolyline
  std::vector<Eigen::Vector3d> points;  // voxel centres, metres
  std::vector<double> arc;              // arc length at each point, metres
  std::size_t own = 0;                  // the first `own` points are the segment's own voxels

  [[nodiscard]] double length() const { return arc.back(); }
  // The point at arc length a, interpolated between voxel centres.
  [[nodiscard]] Eigen::Vector3d pointAt(double a) const {
    if (a <= 0.0) return points.front();
    if (a >= arc.back()) return points.back();
    const auto hi =
        static_cast<std::size_t>(std::upper_bound(arc.begin(), arc.end(), a) - arc.begin());
    const std::size_t lo = hi - 1;
    const double span = arc[hi] - arc[lo];
    const double t = span > 0.0 ? (a - arc[lo]) / span : 0.0;
    return points[lo] + t * (points[hi] - points[lo]);
  }
};

// The polyline of segment s of c into *pl, whose lists keep their capacity from one segment to the
// next.
void polylineOf(const VoxelStore& store, const Contour& c, const Segment& s, Polyline* pl) {
  const auto n = static_cast<std::uint32_t>(c.voxels.size());
  const std::uint32_t end = segmentPolylineEnd(c, s);
  pl->elements.clear();
  pl->points.clear();
  pl->arc.clear();
  pl->own = s.end - s.begin;
  for (std::uint32_t i = s.begin; i < end; ++i) {
    const std::uint32_t e = i % n;
    pl->elements.push_back(e);
    pl->points.push_back(store.centre(c.voxels[e]));
    const std::size_t t = pl->points.size() - 1;
    pl->arc.push_back(t == 0 ? 0.0 : pl->arc.back() + (pl->points[t] - pl->points[t - 1]).norm());
  }
}

// The length of polylineOf(store, c, s), the same sum, without building the polyline.
double polylineLength(const VoxelStore& store, const Contour& c, const Segment& s) {
  const auto n = static_cast<std::uint32_t>(c.voxels.size());
  const std::uint32_t end = segmentPolylineEnd(c, s);
  double arc = 0.0;
  for (std::uint32_t t = s.begin + 1; t < end; ++t)
    arc += (store.centre(c.voxels[t % n]) - store.centre(c.voxels[(t - 1) % n])).norm();
  return arc;
}

std::size_t pieceCount(double length_m, double interval_m) {
  const double q = length_m / interval_m;
  return std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(q * (1.0 - kPieceTolerance))));
}

// +1 when f_grad x n (= s0) points to the unknown side, -1 when -s0 does, 0 when the probes cannot
// tell.
int unknownSide(VoxelAccessor& acc, const VoxelStore& store, const Eigen::Vector3d& p,
                const Eigen::Vector3d& s0, const Eigen::Vector3d& n,
                const RepresentativeParams& params) {
  const double res = store.resolution();
  const int steps = std::max(1, static_cast<int>(std::lround(params.probe_distance_m / res)));
  int unknown[2] = {0, 0}, occupied[2] = {0, 0};
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector3d dir = side == 0 ? s0 : Eigen::Vector3d(-s0);
    for (int d = 1; d <= steps; ++d) {
      // In the surface and one voxel out on its open side: where the surface is mapped these are
      // Occupied and Free, beyond the rim both Unknown. The side behind the surface is never
      // probed, it is rarely observed on either side.
      for (int h = 0; h <= 1; ++h) {
        const VoxelState st = acc.state(store.indexOf(p + (d * dir + h * n) * res));
        unknown[side] += st == VoxelState::kUnknown;
        occupied[side] += st == VoxelState::kOccupied;
      }
    }
  }
  if (unknown[0] != unknown[1]) return unknown[0] > unknown[1] ? 1 : -1;
  if (occupied[0] != occupied[1]) return occupied[0] < occupied[1] ? 1 : -1;
  return 0;
}

void fillPiece(VoxelAccessor& acc, const VoxelStore& store, const Contour& c, const Polyline& pl,
               std::size_t piece, std::size_t pieces, const RepresentativeParams& params,
               Representative* r) {
  const double len = pl.length();
  const double a = len * static_cast<double>(piece) / static_cast<double>(pieces);
  const double b = piece + 1 == pieces ? len : len * static_cast<double>(piece + 1) / pieces;
  const double mid = 0.5 * (a + b);
  r->length = b - a;
  r->parent_length = len;
  r->corner_1 = pl.pointAt(a);
  r->corner_2 = pl.pointAt(b);
  r->parent_corner_1 = pl.points.front();
  r->parent_corner_2 = pl.points.back();

  std::size_t t = 0;
  for (std::size_t u = 1; u < pl.own; ++u)
    if (std::abs(pl.arc[u] - mid) < std::abs(pl.arc[t] - mid)) t = u;
  r->p = pl.points[t];

  const auto k = static_cast<std::size_t>(params.window_k);
  const std::size_t lo = t >= k ? t - k : 0;
  const std::size_t hi = std::min(t + k, pl.points.size() - 1);
  Eigen::Vector3d tangent = pl.points[hi] - pl.points[lo];
  if (tangent.squaredNorm() == 0.0) tangent = r->corner_2 - r->corner_1;

  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (std::size_t u = lo; u <= std::min(t + k, pl.own - 1); ++u)
    normal += c.normals[pl.elements[u]].cast<double>();
  if (normal.squaredNorm() == 0.0) normal = c.normals[pl.elements[t]].cast<double>();

  if (tangent.squaredNorm() > 0.0) {
    tangent.normalize();
    normal -= normal.dot(tangent) * tangent;
  }
  if (normal.squaredNorm() < 1e-12) {
    normal = tangent.squaredNorm() > 0.0 ? anyOrthogonal(tangent) : Eigen::Vector3d::UnitZ();
  }
  normal.normalize();
  if (tangent.squaredNorm() == 0.0) tangent = anyOrthogonal(normal);
  r->f_grad = tangent;
  r->n = normal;
  const Eigen::Vector3d s0 = tangent.cross(normal).normalized();
  r->s = unknownSide(acc, store, r->p, s0, normal, params) < 0 ? Eigen::Vector3d(-s0) : s0;
  r->is_floor = normal.z() >= std::cos(params.floor_max_angle_rad);
}

}  // namespace

void validateRepresentativeParams(const RepresentativeParams& params) {
  if (!std::isfinite(params.interval_m) || !(params.interval_m > 0.0)) {
    throw ParameterError(
        "representatives.interval_m must be a finite positive length in metres, got " +
        std::to_string(params.interval_m));
  }
  if (params.window_k < 1) {
    throw ParameterError("representatives.window_k must be at least 1 element, got " +
                         std::to_string(params.window_k));
  }
  if (!std::isfinite(params.probe_distance_m) || !(params.probe_distance_m > 0.0)) {
    throw ParameterError(
        "representatives.probe_distance_m must be a finite positive distance in metres, got " +
        std::to_string(params.probe_distance_m));
  }
  if (!(params.floor_max_angle_rad >= 0.0 &&
        params.floor_max_angle_rad <= std::numbers::pi / 2.0)) {
    throw ParameterError("representatives.floor_max_angle_rad must lie in [0, pi/2] radians, got " +
                         std::to_string(params.floor_max_angle_rad));
  }
}

std::vector<Representative> makeRepresentatives(const VoxelStore& store,
                                                const std::vector<Contour>& contours,
                                                const std::vector<Segment>& segments,
                                                const RepresentativeParams& params, bool threaded) {
  validateRepresentativeParams(params);
  for (std::size_t i = 0; i < segments.size(); ++i) checkSegment(contours, segments[i], i);

  // Piece counts first, so that every segment knows where its representatives start in the output.
  std::vector<std::size_t> first(segments.size() + 1, 0);
  forRanges(segments.size(), kSegmentGrain, threaded, [&](std::size_t begin, std::size_t end) {
                for (std::size_t i = begin; i != end; ++i) {
                  const Segment& s = segments[i];
                  first[i + 1] = pieceCount(polylineLength(store, contours[s.contour], s), params.interval_m);
                }
              });
  for (std::size_t i = 0; i < segments.size(); ++i) first[i + 1] += first[i];
  std::vector<Representative> reps(first.back());
  forRanges(segments.size(), kSegmentGrain, threaded, [&](std::size_t begin, std::size_t end) {
                VoxelAccessor acc(store);
                Polyline pl;
                for (std::size_t i = begin; i != end; ++i) {
                  const Segment& s = segments[i];
                  const Contour& c = contours[s.contour];
                  polylineOf(store, c, s, &pl);
                  const std::size_t pieces = first[i + 1] - first[i];
                  for (std::size_t q = 0; q < pieces; ++q) {
                    Representative& rep = reps[first[i] + q];
                    fillPiece(acc, store, c, pl, q, pieces, params, &rep);
                    rep.id = static_cast<std::uint32_t>(first[i] + q);
                    rep.segment = static_cast<std::uint32_t>(i);
                  }
                }
              });
  return reps;
}

}  // namespace surfront
