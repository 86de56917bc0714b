#include <surfront/kernels/segmentation.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>

namespace surfront {

namespace {

// Contours per task: a contour is a few microseconds of work, and waking the pool costs more.
constexpr std::size_t kContourGrain = 8;

double angleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (na == 0.0 || nb == 0.0) return std::numbers::pi;
  return std::acos(std::clamp(a.dot(b) / (na * nb), -1.0, 1.0));
}

Eigen::Vector3d at(const Contour& c, std::int64_t i) {
  const auto n = static_cast<std::int64_t>(c.voxels.size());
  return c.voxels[static_cast<std::size_t>(((i % n) + n) % n)].cast<double>();
}

// Corners of one contour, ascending.
std::vector<std::int64_t> findCorners(const Contour& c, const SegmentationParams& params) {
  const auto n = static_cast<std::int64_t>(c.voxels.size());
  const int k = params.curvature_k;
  const std::vector<double> angle = curvatureAngles(c, k);

  std::vector<std::int64_t> corners;
  for (std::int64_t i = 0; i < n; ++i) {
    if (!(angle[i] < params.theta_corner_rad)) continue;
    bool is_max = true;
    for (std::int64_t d = -k; d <= k && is_max; ++d) {
      if (d == 0) continue;
      std::int64_t j = i + d;
      if (c.closed) {
        if (2 * k >= n) break;
        j = ((j % n) + n) % n;
      } else if (j < 0 || j >= n) {
        continue;
      }
      is_max = angle[j] > angle[i] || (angle[j] == angle[i] && j > i);
    }
    if (is_max) corners.push_back(i);
  }

  // The spurious-corner filter: measure each candidate against its neighbouring candidates (or the
  // ends of an open contour) and drop the most collinear one until none is collinear.
  for (;;) {
    const auto m = static_cast<std::int64_t>(corners.size());
    if (m == 0 || (c.closed && m < 2)) break;
    double worst = params.theta_collinear_rad;
    std::int64_t worst_at = -1;
    for (std::int64_t j = 0; j < m; ++j) {
      std::int64_t prev, next;
      if (c.closed) {
        prev = corners[static_cast<std::size_t>((j + m - 1) % m)];
        next = corners[static_cast<std::size_t>((j + 1) % m)];
      } else {
        prev = j > 0 ? corners[static_cast<std::size_t>(j - 1)] : 0;
        next = j + 1 < m ? corners[static_cast<std::size_t>(j + 1)] : n - 1;
      }
      const Eigen::Vector3d p = at(c, corners[static_cast<std::size_t>(j)]);
      const double a = angleBetween(at(c, prev) - p, at(c, next) - p);
      if (a > worst) {
        worst = a;
        worst_at = j;
      }
    }
    if (worst_at < 0) break;
    corners.erase(corners.begin() + worst_at);
  }
  return corners;
}

}  // namespace

void validateSegmentationParams(const SegmentationParams& params) {
  if (params.curvature_k < 1) {
    throw ParameterError("segmentation.curvature_k must be at least 1 element, got " +
                         std::to_string(params.curvature_k));
  }
  if (!(params.theta_corner_rad > 0.0 && params.theta_corner_rad < std::numbers::pi)) {
    throw ParameterError("segmentation.theta_corner_rad must lie in (0, pi) radians, got " +
                         std::to_string(params.theta_corner_rad));
  }
  if (!(params.theta_collinear_rad > 0.0 && params.theta_collinear_rad <= std::numbers::pi)) {
    throw ParameterError("segmentation.theta_collinear_rad must lie in (0, pi] radians, got " +
                         std::to_string(params.theta_collinear_rad));
  }
}

std::vector<double> curvatureAngles(const Contour& c, int k) {
  const auto n = static_cast<std::int64_t>(c.voxels.size());
  std::vector<double> angle(static_cast<std::size_t>(n), std::numbers::pi);
  if (c.closed && 2 * static_cast<std::int64_t>(k) >= n) return angle;
  for (std::int64_t i = 0; i < n; ++i) {
    if (!c.closed && (i < k || i + k >= n)) continue;
    const Eigen::Vector3d p = at(c, i);
    angle[static_cast<std::size_t>(i)] = angleBetween(at(c, i - k) - p, at(c, i + k) - p);
  }
  return angle;
}

std::uint32_t segmentPolylineEnd(const Contour& c, const Segment& s) {
  const auto n = static_cast<std::uint32_t>(c.voxels.size());
  if (n == 0) return s.begin;
  return (c.closed || s.end < n) ? s.end + 1 : s.end;
}

std::vector<std::uint32_t> segmentPolyline(const Contour& c, const Segment& s) {
  const auto n = static_cast<std::uint32_t>(c.voxels.size());
  std::vector<std::uint32_t> out;
  const std::uint32_t end = segmentPolylineEnd(c, s);
  for (std::uint32_t i = s.begin; i < end; ++i) out.push_back(i % n);
  return out;
}

std::vector<Segment> segmentContours(const std::vector<Contour>& contours, double resolution_m,
                                     const SegmentationParams& params, bool threaded) {
  validateSegmentationParams(params);
  if (!std::isfinite(resolution_m) || !(resolution_m > 0.0)) {
    throw ParameterError("segmentContours: resolution_m must be a finite positive number, got " +
                         std::to_string(resolution_m));
  }
  std::vector<std::vector<Segment>> per_contour(contours.size());
  forRanges(
      contours.size(), kContourGrain, threaded,
      [&](std::size_t begin, std::size_t end) {
        for (std::size_t ci = begin; ci != end; ++ci) {
          const Contour& c = contours[ci];
          const auto n = static_cast<std::uint32_t>(c.voxels.size());
          if (n == 0) continue;
          const std::vector<std::int64_t> corners = findCorners(c, params);
          std::vector<Segment>& out = per_contour[ci];
          const auto add = [&](std::uint32_t begin, std::uint32_t end) {
            Segment s;
            s.contour = static_cast<std::uint32_t>(ci);
            s.begin = begin;
            s.end = end;
            // Along segmentPolyline's elements, without the list.
            const std::uint32_t poly_end = segmentPolylineEnd(c, s);
            for (std::uint32_t t = s.begin + 1; t < poly_end; ++t)
              s.length_m += (c.voxels[t % n] - c.voxels[(t - 1) % n]).cast<double>().norm();
            s.length_m *= resolution_m;
            out.push_back(s);
          };
          if (corners.empty()) {
            add(0, n);
          } else if (c.closed) {
            for (std::size_t j = 0; j < corners.size(); ++j) {
              const auto b = static_cast<std::uint32_t>(corners[j]);
              const auto e = j + 1 < corners.size() ? static_cast<std::uint32_t>(corners[j + 1])
                                                    : static_cast<std::uint32_t>(corners[0]) + n;
              add(b, e);
            }
          } else {
            std::uint32_t b = 0;
            for (std::int64_t corner : corners) {
              add(b, static_cast<std::uint32_t>(corner));
              b = static_cast<std::uint32_t>(corner);
            }
            add(b, n);
          }
        }
      });
  std::vector<Segment> segments;
  for (auto& v : per_contour) segments.insert(segments.end(), v.begin(), v.end());
  return segments;
}

}  // namespace surfront
