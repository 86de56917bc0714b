#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "surface_frontier_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/contours.h>
#include <surfront/kernels/segmentation.h>
#include <surfront/kernels/thinning.h>

namespace surfront {
namespace {

constexpr double kRes = 0.1;

Contour contourOf(const std::vector<Index3>& voxels, bool closed = false) {
  Contour c;
  c.voxels = voxels;
  c.normals.assign(voxels.size(), Eigen::Vector3f::UnitZ());
  c.closed = closed;
  for (std::size_t i = 1; i < voxels.size(); ++i)
    c.length_m += (voxels[i] - voxels[i - 1]).cast<double>().norm();
  if (closed) c.length_m += (voxels.front() - voxels.back()).cast<double>().norm();
  c.length_m *= kRes;
  return c;
}

// Serial reference written from the specification (docs/design.md §3.6): plain loops over every element.
std::vector<Segment> referenceSegments(const std::vector<Contour>& cs,
                                       const SegmentationParams& p) {
  std::vector<Segment> out;
  for (std::size_t ci = 0; ci < cs.size(); ++ci) {
    const Contour& c = cs[ci];
    const long n = static_cast<long>(c.voxels.size());
    const long k = p.curvature_k;
    const auto pos = [&](long i) {
      return c.voxels[static_cast<std::size_t>(((i % n) + n) % n)].cast<double>();
    };
    const auto angle = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
      if (a.norm() == 0.0 || b.norm() == 0.0) return std::numbers::pi;
      return std::acos(std::clamp(a.dot(b) / (a.norm() * b.norm()), -1.0, 1.0));
    };
    std::vector<double> curv(static_cast<std::size_t>(n), std::numbers::pi);
    for (long i = 0; i < n; ++i) {
      const bool has = c.closed ? 2 * k < n : (i - k >= 0 && i + k < n);
      if (has) curv[static_cast<std::size_t>(i)] = angle(pos(i - k) - pos(i), pos(i + k) - pos(i));
    }
    std::vector<long> corners;
    for (long i = 0; i < n; ++i) {
      if (!(curv[static_cast<std::size_t>(i)] < p.theta_corner_rad)) continue;
      bool keep = true;
      for (long j = i - k; j <= i + k; ++j) {
        if (j == i) continue;
        long jj = j;
        if (c.closed)
          jj = ((j % n) + n) % n;
        else if (j < 0 || j >= n)
          continue;
        const double a = curv[static_cast<std::size_t>(jj)], b = curv[static_cast<std::size_t>(i)];
        if (a < b || (a == b && jj < i)) keep = false;
      }
      if (keep) corners.push_back(i);
    }
    while (!corners.empty() && !(c.closed && corners.size() < 2)) {
      const long m = static_cast<long>(corners.size());
      double worst = p.theta_collinear_rad;
      long worst_at = -1;
      for (long j = 0; j < m; ++j) {
        long prev, next;
        if (c.closed) {
          prev = corners[static_cast<std::size_t>((j + m - 1) % m)];
          next = corners[static_cast<std::size_t>((j + 1) % m)];
        } else {
          prev = j > 0 ? corners[static_cast<std::size_t>(j - 1)] : 0;
          next = j + 1 < m ? corners[static_cast<std::size_t>(j + 1)] : n - 1;
        }
        const double a = angle(pos(prev) - pos(corners[static_cast<std::size_t>(j)]),
                               pos(next) - pos(corners[static_cast<std::size_t>(j)]));
        if (a > worst) {
          worst = a;
          worst_at = j;
        }
      }
      if (worst_at < 0) break;
      corners.erase(corners.begin() + worst_at);
    }
    std::vector<std::pair<long, long>> ranges;
    if (corners.empty()) {
      ranges.push_back({0, n});
    } else if (c.closed) {
      for (std::size_t j = 0; j < corners.size(); ++j)
        ranges.push_back({corners[j], j + 1 < corners.size() ? corners[j + 1] : corners[0] + n});
    } else {
      long b = 0;
      for (long corner : corners) {
        ranges.push_back({b, corner});
        b = corner;
      }
      ranges.push_back({b, n});
    }
    for (const auto& [b, e] : ranges) {
      Segment s;
      s.contour = static_cast<std::uint32_t>(ci);
      s.begin = static_cast<std::uint32_t>(b);
      s.end = static_cast<std::uint32_t>(e);
      const long last = (c.closed || e < n) ? e : e - 1;
      for (long i = b + 1; i <= last; ++i) s.length_m += (pos(i) - pos(i - 1)).norm();
      s.length_m *= kRes;
      out.push_back(s);
    }
  }
  return out;
}

void expectSame(const std::vector<Segment>& a, const std::vector<Segment>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].contour, b[i].contour) << i;
    EXPECT_EQ(a[i].begin, b[i].begin) << i;
    EXPECT_EQ(a[i].end, b[i].end) << i;
    EXPECT_NEAR(a[i].length_m, b[i].length_m, 1e-12) << i;
  }
}

double sumLengths(const std::vector<Segment>& segs, std::uint32_t contour) {
  double s = 0.0;
  for (const Segment& seg : segs)
    if (seg.contour == contour) s += seg.length_m;
  return s;
}

TEST(Segmentation, WallEndAndFloorRimSplitAtTheirJunction) {
  const VoxelSet l = test::wallOnFloorFrontier(19, 10, 29, 15);
  const std::vector<Contour> cs = extractContours(l, kRes, {});
  ASSERT_EQ(cs.size(), 1u);
  const std::vector<Segment> segs = segmentContours(cs, kRes, {});
  ASSERT_EQ(segs.size(), 2u);
  const Contour& c = cs[0];
  // The contour runs down the wall's end, then along the floor; the corner voxel starts the second.
  EXPECT_EQ(c.voxels[segs[1].begin], Index3(19, 10, 0));
  for (std::uint32_t i = segs[0].begin; i < segs[0].end; ++i) EXPECT_GT(c.voxels[i].z(), 0) << i;
  for (std::uint32_t i = segs[1].begin; i < segs[1].end; ++i) EXPECT_EQ(c.voxels[i].z(), 0) << i;
  EXPECT_NEAR(segs[0].length_m, 1.5, 1e-9);  // z = 15 down to the corner at z = 0
  EXPECT_NEAR(segs[1].length_m, 1.9, 1e-9);
  EXPECT_NEAR(sumLengths(segs, 0), c.length_m, 1e-9);
}

TEST(Segmentation, DigitalLinesOfAnySlopeHaveNoCorners) {
  for (int dy = 0; dy <= 5; ++dy) {
    for (int dz = 0; dz <= 3; ++dz) {
      // Bresenham-like staircase along x with slopes dy / 5 and dz / 5.
      std::vector<Index3> v;
      for (int x = 0; x <= 40; ++x) v.push_back(Index3(x, (x * dy + 2) / 5, (x * dz + 2) / 5));
      const std::vector<Segment> segs = segmentContours({contourOf(v)}, kRes, {});
      EXPECT_EQ(segs.size(), 1u) << "slopes " << dy << "/5 " << dz << "/5";
    }
  }
}

TEST(Segmentation, SquareRingSplitsAtItsFourCorners) {
  const std::vector<Contour> cs = extractContours(test::squareRing(12, 1), kRes, {});
  ASSERT_EQ(cs.size(), 1u);
  ASSERT_TRUE(cs[0].closed);
  const std::vector<Segment> segs = segmentContours(cs, kRes, {});
  ASSERT_EQ(segs.size(), 4u);
  for (const Segment& s : segs) EXPECT_NEAR(s.length_m, 1.1, 1e-9);
  EXPECT_NEAR(sumLengths(segs, 0), cs[0].length_m, 1e-9);
  // The last one runs round to where the first begins (here the contour's start, a corner itself).
  EXPECT_EQ(segs.back().end, segs.front().begin + cs[0].voxels.size());
}

TEST(Segmentation, AOneVoxelJogIsNotACorner) {
  std::vector<Index3> v;
  for (int x = 0; x <= 20; ++x) v.push_back(Index3(x, 0, 0));
  for (int x = 21; x <= 40; ++x) v.push_back(Index3(x, 1, 0));
  EXPECT_EQ(segmentContours({contourOf(v)}, kRes, {}).size(), 1u);
  // A real 90-degree turn is one.
  std::vector<Index3> l;
  for (int x = 0; x <= 20; ++x) l.push_back(Index3(x, 0, 0));
  for (int y = 1; y <= 20; ++y) l.push_back(Index3(20, y, 0));
  const std::vector<Segment> segs = segmentContours({contourOf(l)}, kRes, {});
  ASSERT_EQ(segs.size(), 2u);
  EXPECT_EQ(segs[1].begin, 20u);
}

TEST(Segmentation, EqualsSerialReferenceAndIsThreadCountIndependent) {
  std::vector<Contour> cs;
  for (std::uint32_t seed = 1; seed <= 6; ++seed) {
    const std::vector<Contour> more =
        extractContours(thinFrontier(test::randomFloorBlobs(seed, 40, 120)), kRes, {});
    cs.insert(cs.end(), more.begin(), more.end());
  }
  const std::vector<Contour> rings = extractContours(test::squareRing(9, 1), kRes, {});
  cs.insert(cs.end(), rings.begin(), rings.end());
  cs.push_back(extractContours(test::wallOnFloorFrontier(19, 10, 29, 15), kRes, {})[0]);
  ASSERT_GT(cs.size(), 10u);
  for (double theta : {2.0 * std::numbers::pi / 3.0, 2.6}) {
    SegmentationParams p;
    p.theta_corner_rad = theta;
    const std::vector<Segment> ref = referenceSegments(cs, p);
    expectSame(segmentContours(cs, kRes, p), ref);
    expectSame(test::inArena(1, [&] { return segmentContours(cs, kRes, p); }), ref);
    expectSame(test::inArena(2, [&] { return segmentContours(cs, kRes, p); }), ref);
    for (std::uint32_t ci = 0; ci < cs.size(); ++ci)
      EXPECT_NEAR(sumLengths(ref, ci), cs[ci].length_m, 1e-9);
  }
}

TEST(Segmentation, PolylineEndBoundsThePolylinesElements) {
  // An open contour of 6 elements split at 3, and a closed one of 8 whose last segment wraps.
  Contour open, closed;
  for (int i = 0; i < 6; ++i) open.voxels.emplace_back(i, 0, 0);
  for (int i = 0; i < 8; ++i) closed.voxels.emplace_back(i % 4, i / 4, 0);
  closed.closed = true;
  const auto elements = [](const Contour& c, std::uint32_t begin, std::uint32_t end) {
    Segment s;
    s.begin = begin;
    s.end = end;
    std::vector<std::uint32_t> range;
    for (std::uint32_t i = begin; i < segmentPolylineEnd(c, s); ++i)
      range.push_back(i % static_cast<std::uint32_t>(c.voxels.size()));
    EXPECT_EQ(range, segmentPolyline(c, s)) << begin << ".." << end;
    return range;
  };
  EXPECT_EQ(elements(open, 0, 3), (std::vector<std::uint32_t>{0, 1, 2, 3}));  // shares the corner at 3
  EXPECT_EQ(elements(open, 3, 6), (std::vector<std::uint32_t>{3, 4, 5}));     // ends at the last element
  EXPECT_EQ(elements(closed, 5, 10), (std::vector<std::uint32_t>{5, 6, 7, 0, 1, 2}));  // wraps to its end
  EXPECT_EQ(elements(Contour{}, 0, 0), std::vector<std::uint32_t>{});
}

TEST(Segmentation, BadParametersThrowNamingThem) {
  const std::vector<Contour> cs{contourOf({Index3(0, 0, 0), Index3(1, 0, 0)})};
  const auto expectNamed = [&](const SegmentationParams& p, const std::string& name) {
    try {
      (void)segmentContours(cs, kRes, p);
      ADD_FAILURE() << "expected ParameterError for " << name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  SegmentationParams p;
  p.curvature_k = 0;
  expectNamed(p, "curvature_k");
  p = {};
  p.theta_corner_rad = 4.0;
  expectNamed(p, "theta_corner_rad");
  p = {};
  p.theta_collinear_rad = 0.0;
  expectNamed(p, "theta_collinear_rad");
  EXPECT_THROW((void)segmentContours(cs, -1.0, {}), ParameterError);
}

}  // namespace
}  // namespace surfront
