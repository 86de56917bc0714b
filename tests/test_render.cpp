// Bitmap text, line plots and map renders (render/png_writer, render/plot_writer, render/map_render).
#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>
#include <surfront/render/map_render.h>
#include <surfront/render/plot_writer.h>
#include <surfront/render/png_writer.h>
#include "test_utils.h"

namespace surfront {
namespace {

constexpr Rgb kWhite = {255, 255, 255};
constexpr Rgb kBlack = {0, 0, 0};

struct Box {
  int x0 = std::numeric_limits<int>::max(), y0 = x0, x1 = -1, y1 = -1;
  int count = 0;
};

// Bounding box of the pixels that differ from `background`.
Box inkBox(const RgbCanvas& c, Rgb background = kWhite) {
  Box b;
  for (int y = 0; y < c.height(); ++y)
    for (int x = 0; x < c.width(); ++x)
      if (c.pixel(x, y) != background) {
        b.x0 = std::min(b.x0, x);
        b.y0 = std::min(b.y0, y);
        b.x1 = std::max(b.x1, x);
        b.y1 = std::max(b.y1, y);
        ++b.count;
      }
  return b;
}

// True when p is a shade of c: p = k c for one k, to rounding.
bool shadeOf(Rgb p, Rgb c) {
  double pc = 0, cc = 0;
  for (int i = 0; i < 3; ++i) {
    pc += double(p[i]) * c[i];
    cc += double(c[i]) * c[i];
  }
  const double k = pc / cc;
  if (k < 0.2) return false;
  for (int i = 0; i < 3; ++i)
    if (std::abs(p[i] - k * c[i]) > 2.5) return false;
  return true;
}

::testing::AssertionResult shadeOfAny(Rgb p, const std::vector<Rgb>& cs) {
  for (const Rgb& c : cs)
    if (shadeOf(p, c)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "pixel (" << int(p[0]) << ", " << int(p[1]) << ", " << int(p[2])
                                       << ") is no shade of the expected colours";
}

// ---- text ----

TEST(Text, EveryPrintableCharacterHasADistinctGlyph) {
  std::set<std::array<std::uint8_t, 9>> seen;
  for (int c = 33; c < 127; ++c) {
    const auto* rows = glyphRows(static_cast<char>(c));
    ASSERT_NE(rows, nullptr) << char(c);
    EXPECT_TRUE(seen.insert(*rows).second) << "glyph of '" << char(c) << "' repeats another";
    for (auto r : *rows) EXPECT_LT(r, 32) << char(c);
  }
  const auto* space = glyphRows(' ');
  ASSERT_NE(space, nullptr);
  for (auto r : *space) EXPECT_EQ(r, 0);
  EXPECT_EQ(glyphRows('\x7f'), nullptr);
  EXPECT_EQ(glyphRows('\x01'), nullptr);
}

TEST(Text, PixelsLieInsideTextWidthAndHeight) {
  for (int scale : {1, 2, 3}) {
    const std::string s = "Coverage (%): 0.5 + x_1 = [y/2], gjpqy";
    RgbCanvas c(RgbCanvas::textWidth(s, scale) + 40, 60 * scale);
    c.text(20, 10, s, kBlack, scale);
    const Box b = inkBox(c);
    ASSERT_GT(b.count, 0);
    EXPECT_GE(b.x0, 20);
    EXPECT_LT(b.x1, 20 + RgbCanvas::textWidth(s, scale));
    EXPECT_GE(b.x1, 20 + RgbCanvas::textWidth(s, scale) - 5 * scale);  // the last glyph reaches the end
    EXPECT_GE(b.y0, 10);
    EXPECT_LT(b.y1, 10 + RgbCanvas::textHeight(s, scale));
    EXPECT_GE(b.y1, 10 + 7 * scale);  // descenders below the baseline
  }
}

TEST(Text, WidthsHeightsNewlinesAndUnknownCharacters) {
  EXPECT_EQ(RgbCanvas::textWidth(""), 0);
  EXPECT_EQ(RgbCanvas::textHeight(""), 0);
  EXPECT_EQ(RgbCanvas::textWidth("a"), 5);
  EXPECT_EQ(RgbCanvas::textWidth("ab"), 11);
  EXPECT_EQ(RgbCanvas::textWidth("ab", 3), 33);
  EXPECT_EQ(RgbCanvas::textWidth("ab\nabcd"), RgbCanvas::textWidth("abcd"));
  EXPECT_EQ(RgbCanvas::textHeight("ab\nabcd"), 19);
  EXPECT_EQ(RgbCanvas::textWidth("\xc3\xa9"), 5);  // one UTF-8 character, one box

  // An unknown character is a 5 x 7 box outline.
  RgbCanvas c(20, 20);
  c.text(2, 3, "\x01", kBlack);
  const Box b = inkBox(c);
  EXPECT_EQ(b.x0, 2);
  EXPECT_EQ(b.x1, 6);
  EXPECT_EQ(b.y0, 3);
  EXPECT_EQ(b.y1, 9);
  EXPECT_EQ(c.pixel(4, 6), kWhite);
  EXPECT_EQ(b.count, 2 * 5 + 2 * 5);

  // Glyph pixels follow the table: 'T' is a full top row and a centre column.
  RgbCanvas t(10, 10);
  t.text(1, 1, "T", kBlack);
  for (int k = 0; k < 5; ++k) EXPECT_EQ(t.pixel(1 + k, 1), kBlack);
  for (int r = 1; r < 7; ++r) {
    EXPECT_EQ(t.pixel(3, 1 + r), kBlack);
    EXPECT_EQ(t.pixel(2, 1 + r), kWhite);
  }

  // Text off the canvas is cut, not a crash.
  RgbCanvas small(8, 8);
  small.text(-20, -3, "far off to the left and above", kBlack, 4);
  small.text(5, 5, "x", kBlack, 100);
  small.textUp(-5, 100, "up", kBlack, 2);
}

TEST(Text, TextUpIsRotatedCounterClockwise) {
  const std::string s = "y label";
  RgbCanvas c(40, 80);
  c.textUp(10, 60, s, kBlack);
  const Box b = inkBox(c);
  ASSERT_GT(b.count, 0);
  EXPECT_GE(b.x0, 10);
  EXPECT_LT(b.x1, 10 + RgbCanvas::textHeight(s));
  EXPECT_LE(b.y1, 60);
  EXPECT_GT(b.y0, 60 - RgbCanvas::textWidth(s));
  // 'T' upright has a full top row: rotated, a full left column.
  RgbCanvas t(12, 12);
  t.textUp(2, 9, "T", kBlack);
  for (int k = 0; k < 5; ++k) EXPECT_EQ(t.pixel(2, 9 - k), kBlack);
}

TEST(Canvas, ClipAndNonFiniteInputs) {
  RgbCanvas c(20, 20);
  c.setClip(5, 5, 9, 9);
  c.fillRect(0, 0, 19, 19, kBlack);
  const Box b = inkBox(c);
  EXPECT_EQ(b.x0, 5);
  EXPECT_EQ(b.y1, 9);
  EXPECT_EQ(b.count, 25);
  c.resetClip();
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  RgbCanvas d(20, 20);
  d.line(nan, 0, 5, 5, kBlack);
  d.line(0, 0, inf, 5, kBlack);
  d.disc(nan, 3, 2, kBlack);
  d.arrow(0, 0, nan, 1, kBlack, 2, 4);
  EXPECT_EQ(inkBox(d).count, 0);
  // A segment from far away costs only its visible part and lands where it should.
  d.line(-1e12, 10.5, 1e12, 10.5, kBlack, 1.0);
  EXPECT_EQ(d.pixel(0, 10), kBlack);
  EXPECT_EQ(d.pixel(19, 10), kBlack);
  EXPECT_EQ(d.pixel(10, 5), kWhite);
}

// ---- plots ----

bool isNiceStep(double step) {
  const double mag = std::pow(10.0, std::floor(std::log10(step) + 1e-9));
  const double f = step / mag;
  return std::abs(f - 1) < 1e-9 || std::abs(f - 2) < 1e-9 || std::abs(f - 5) < 1e-9;
}

TEST(Plot, TicksAreNiceNumbersCoveringTheRange) {
  const std::vector<std::pair<double, double>> ranges = {
      {0, 0.93}, {0, 1}, {3, 97}, {-12.5, 3.1}, {1e-6, 7e-6}, {0, 1234567}, {-0.001, 0.001}, {100, 100.5},
      {5, 5}, {0, 0}, {-3, -3}, {2, 1}};
  for (const auto& [lo, hi] : ranges) {
    for (int target : {3, 6, 10}) {
      const AxisTicks t = niceTicks(lo, hi, target);
      SCOPED_TRACE(std::to_string(lo) + " .. " + std::to_string(hi) + " target " + std::to_string(target));
      EXPECT_TRUE(isNiceStep(t.step)) << t.step;
      EXPECT_LE(t.lo, std::min(lo, hi));
      EXPECT_GE(t.hi, std::max(lo, hi));
      EXPECT_LT(t.lo, t.hi);
      ASSERT_GE(t.values.size(), 2u);
      EXPECT_LE(t.values.size(), static_cast<std::size_t>(3 * target + 2));
      for (std::size_t i = 0; i < t.values.size(); ++i) {
        const double k = t.values[i] / t.step;
        EXPECT_NEAR(k, std::round(k), 1e-6) << t.values[i];
        if (i > 0) {
          EXPECT_NEAR(t.values[i] - t.values[i - 1], t.step, t.step * 1e-6);
        }
        EXPECT_GE(t.values[i], t.lo - t.step * 1e-9);
        EXPECT_LE(t.values[i], t.hi + t.step * 1e-9);
      }
      // Widened to ticks: the axis ends on its first and last tick.
      EXPECT_NEAR(t.values.front(), t.lo, t.step * 1e-6);
      EXPECT_NEAR(t.values.back(), t.hi, t.step * 1e-6);
    }
  }
  const AxisTicks a = niceTicks(0, 0.93, 5);
  EXPECT_DOUBLE_EQ(a.step, 0.2);
  EXPECT_DOUBLE_EQ(a.lo, 0.0);
  EXPECT_NEAR(a.hi, 1.0, 1e-12);
  const AxisTicks fixed = niceTicks(0, 1, 5, true);
  EXPECT_EQ(fixed.lo, 0.0);
  EXPECT_EQ(fixed.hi, 1.0);
  EXPECT_EQ(fixed.values.size(), 6u);
  const AxisTicks odd = niceTicks(0.05, 0.93, 5, true);
  EXPECT_EQ(odd.lo, 0.05);
  EXPECT_NEAR(odd.values.front(), 0.2, 1e-12);
  EXPECT_NEAR(odd.values.back(), 0.8, 1e-12);
  const AxisTicks nan = niceTicks(std::nan(""), 1, 5);
  EXPECT_TRUE(std::isfinite(nan.lo) && std::isfinite(nan.hi));
  const AxisTicks huge = niceTicks(-1e308, 1e308, 5);
  EXPECT_TRUE(std::isfinite(huge.step));
  EXPECT_FALSE(huge.values.empty());
}

TEST(Plot, TickLabels) {
  EXPECT_EQ(tickLabel(0.2, 0.2), "0.2");
  EXPECT_EQ(tickLabel(1.0, 0.2), "1.0");
  EXPECT_EQ(tickLabel(-1e-17, 0.2), "0.0");
  EXPECT_EQ(tickLabel(20, 5), "20");
  EXPECT_EQ(tickLabel(0.05, 0.05), "0.05");
  EXPECT_EQ(tickLabel(-250, 50), "-250");
  EXPECT_EQ(tickLabel(2000000, 500000), "2e+06");
}

PlotSpec coverageSpec() {
  PlotSpec spec;
  spec.title = "Coverage";
  spec.x_label = "distance travelled (m)";
  spec.y_label = "coverage";
  spec.y_range = std::make_pair(0.0, 1.0);
  PlotSeries s{"surface frontiers", {}, {}, {200, 20, 20}};
  for (int i = 0; i <= 100; ++i) {
    s.x.push_back(i * 0.5);
    s.y.push_back(i / 100.0);
  }
  spec.series.push_back(s);
  PlotSeries f{"free-space frontiers", {0, 10, 50}, {0.05, 0.3, 0.6}, {20, 20, 200}};
  spec.series.push_back(f);
  return spec;
}

TEST(Plot, SeriesPointsLandWhereTheAxisMappingSays) {
  const PlotSpec spec = coverageSpec();
  const PlotLayout l = plotLayout(spec);
  EXPECT_EQ(l.y.lo, 0.0);
  EXPECT_EQ(l.y.hi, 1.0);
  EXPECT_LE(l.x.lo, 0.0);
  EXPECT_GE(l.x.hi, 50.0);
  EXPECT_LT(l.left, l.right);
  EXPECT_LT(l.top, l.bottom);
  const RgbCanvas c = renderLinePlot(spec);
  EXPECT_EQ(c.width(), 800);
  EXPECT_EQ(c.height(), 500);
  const auto at = [&](double x, double y) {
    return c.pixel(static_cast<int>(std::floor(l.px(x))), static_cast<int>(std::floor(l.py(y))));
  };
  for (int i : {20, 40, 55, 70}) EXPECT_EQ(at(i * 0.5, i / 100.0), spec.series[0].colour) << i;
  EXPECT_EQ(at(10, 0.3), spec.series[1].colour);
  EXPECT_EQ(at(30, 0.45), spec.series[1].colour);  // on the segment (10, 0.3)-(50, 0.6)
  // Away from both lines, inside the data area: background or grid, not a series colour.
  for (const auto& [x, y] : std::vector<std::pair<double, double>>{{5, 0.9}, {20, 0.05}}) {
    const Rgb p = at(x, y);
    EXPECT_NE(p, spec.series[0].colour);
    EXPECT_NE(p, spec.series[1].colour);
  }
  // The axis frame is black, just outside the data area.
  EXPECT_EQ(c.pixel(l.left - 1, (l.top + l.bottom) / 2), kBlack);
  EXPECT_EQ(c.pixel((l.left + l.right) / 2, l.bottom + 1), kBlack);
  // Tick labels, title and axis labels put ink outside the data area on every side but the right.
  const Box title = inkBox([&] {
    RgbCanvas top(c.width(), l.top - 2);
    for (int y = 0; y < top.height(); ++y)
      for (int x = 0; x < top.width(); ++x) top.set(x, y, c.pixel(x, y));
    return top;
  }());
  EXPECT_GT(title.count, 50);
}

TEST(Plot, LegendNamesTheSeries) {
  PlotSpec spec = coverageSpec();
  const RgbCanvas with = renderLinePlot(spec);
  for (auto& s : spec.series) s.name.clear();
  const RgbCanvas without = renderLinePlot(spec);
  int differ = 0;
  for (int y = 0; y < with.height(); ++y)
    for (int x = 0; x < with.width(); ++x) differ += with.pixel(x, y) != without.pixel(x, y);
  EXPECT_GT(differ, 200);
}

PlotSpec oneSeries(const std::string& title, PlotSeries s) {
  PlotSpec spec;
  spec.title = title;
  spec.x_label = title.empty() ? "" : "x";
  spec.y_label = title.empty() ? "" : "y";
  spec.series.push_back(std::move(s));
  return spec;
}

TEST(Plot, DegenerateInputsDoNotCrash) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  std::vector<PlotSpec> specs;
  specs.push_back(PlotSpec{});                                        // no series
  specs.push_back(oneSeries("t", PlotSeries{"empty", {}, {}, {1, 2, 3}}));
  specs.push_back(oneSeries("t", PlotSeries{"one", {3}, {0.4}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"const", {0, 1, 2, 3}, {2, 2, 2, 2}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"zeros", {0, 0, 0}, {0, 0, 0}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"nan", {0, 1, nan, 3, 4}, {0, nan, 2, 3, inf}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"all nan", {nan, nan}, {nan, inf}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"ragged", {0, 1, 2, 3}, {1, 2}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"huge", {-1e300, 1e300}, {-1e300, 1e300}, {200, 0, 0}}));
  specs.push_back(oneSeries("", PlotSeries{"tiny", {0, 1e-300}, {1e-310, 2e-310}, {200, 0, 0}}));
  PlotSpec fixed_outside = oneSeries("", PlotSeries{"outside", {0, 1, 2}, {5, -3, 7}, {200, 0, 0}});
  fixed_outside.y_range = std::make_pair(0.0, 1.0);
  fixed_outside.x_range = std::make_pair(1.0, 1.0);
  specs.push_back(fixed_outside);
  PlotSpec small = oneSeries(std::string(200, 'W'), PlotSeries{std::string(80, 'n'), {0, 1}, {0, 1}, {200, 0, 0}});
  small.x_label = std::string(100, 'x');
  small.y_label = std::string(100, 'y');
  small.width = 64;
  small.height = 64;
  specs.push_back(small);
  for (const PlotSpec& spec : specs) {
    const RgbCanvas c = renderLinePlot(spec);
    EXPECT_EQ(c.width(), spec.width);
    EXPECT_EQ(c.height(), spec.height);
  }
  // One point shows as a dot at its mapped position; a constant series lies inside its range.
  const PlotLayout one = plotLayout(specs[2]);
  EXPECT_EQ(renderLinePlot(specs[2]).pixel(int(one.px(3)), int(one.py(0.4))), (Rgb{200, 0, 0}));
  const PlotLayout flat = plotLayout(specs[3]);
  EXPECT_LT(flat.y.lo, 2.0);
  EXPECT_GT(flat.y.hi, 2.0);
  EXPECT_EQ(renderLinePlot(specs[3]).pixel(int(flat.px(1.5)), int(flat.py(2.0))), (Rgb{200, 0, 0}));

  PlotSpec bad;
  bad.width = 10;
  EXPECT_THROW((void)renderLinePlot(bad), ParameterError);
}

// A series with markers draws a dot at each point and no line between them: against an image without
// the series (the same fixed axes), the pixels it changes all lie within a dot's radius of a point, and
// the middles of the segments a line would draw stay untouched; the same series without markers
// changes those middles. Guards: markers ignored (a line drawn), markers drawn beside the line, and
// dots drawn off their points.
TEST(Plot, MarkersDrawDotsAndNoLine) {
  const Rgb red = {200, 0, 0};
  auto spec = [&](std::vector<double> x, std::vector<double> y, bool markers) {
    PlotSpec p = oneSeries("markers", PlotSeries{"", std::move(x), std::move(y), red});
    p.series[0].markers = markers;
    p.x_range = std::make_pair(0.0, 4.0);
    p.y_range = std::make_pair(0.0, 1.0);
    return p;
  };
  const std::vector<double> xs{0.5, 1.5, 2.5, 3.5}, ys{0.2, 0.8, 0.2, 0.8};
  const PlotSpec dots = spec(xs, ys, true);
  const PlotLayout l = plotLayout(dots);
  const RgbCanvas with_dots = renderLinePlot(dots);
  const RgbCanvas with_line = renderLinePlot(spec(xs, ys, false));
  const RgbCanvas blank = renderLinePlot(spec({100.0}, {100.0}, true));  // its one point outside the axes
  const double radius = 2.5 * std::max(1, std::min(dots.width / 640, dots.height / 400)) + 1.0;
  int changed_by_dots = 0, changed_by_line = 0;
  for (int y = 0; y < blank.height(); ++y) {
    for (int x = 0; x < blank.width(); ++x) {
      changed_by_line += with_line.pixel(x, y) != blank.pixel(x, y);
      if (with_dots.pixel(x, y) == blank.pixel(x, y)) continue;
      ++changed_by_dots;
      double nearest = 1e9;
      for (std::size_t i = 0; i < xs.size(); ++i) {
        nearest = std::min(nearest, std::hypot(x + 0.5 - l.px(xs[i]), y + 0.5 - l.py(ys[i])));
      }
      EXPECT_LE(nearest, radius) << "pixel " << x << ", " << y << " changed away from every point";
    }
  }
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const int px = static_cast<int>(std::floor(l.px(xs[i]))), py = static_cast<int>(std::floor(l.py(ys[i])));
    EXPECT_EQ(with_dots.pixel(px, py), red) << "point " << i;
    EXPECT_EQ(with_line.pixel(px, py), red) << "point " << i;
    if (i + 1 < xs.size()) {
      const double mx = 0.5 * (xs[i] + xs[i + 1]), my = 0.5 * (ys[i] + ys[i + 1]);
      const int qx = static_cast<int>(std::floor(l.px(mx))), qy = static_cast<int>(std::floor(l.py(my)));
      EXPECT_EQ(with_line.pixel(qx, qy), red) << "segment " << i;
      EXPECT_EQ(with_dots.pixel(qx, qy), blank.pixel(qx, qy)) << "segment " << i;
    }
  }
  EXPECT_GE(changed_by_dots, 4 * 9);  // each dot a few pixels across
  EXPECT_LT(changed_by_dots, changed_by_line / 2);
}

TEST(Plot, WritesAPng) {
  test::TempDir d;
  writeLinePlot(coverageSpec(), d.file("coverage.png"));
  const std::string bytes = readFile(d.file("coverage.png"));
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
}

// ---- map renders ----

// A 1 m x 1 m x 0.5 m box of 0.1 m voxels with its corner at the origin.
VoxelStore boxStore() {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(9, 9, 4), VoxelState::kOccupied);
  s.refreshExposed();
  return s;
}

MapRenderOptions plainOptions(int w, int h) {
  MapRenderOptions o;
  o.width = w;
  o.height = h;
  o.height_legend = false;
  o.voxel_edges = false;
  return o;
}

std::vector<Rgb> layerColours(int layers) {
  std::vector<Rgb> out;
  for (int k = 0; k < layers; ++k) out.push_back(heightColour((k + 0.5) / layers));
  return out;
}

TEST(MapRender, PerspectiveBoxAtTheCentreAndBackgroundAtTheCorners) {
  const VoxelStore s = boxStore();
  const MapRenderOptions o = plainOptions(320, 240);
  MapRenderStats st;
  const RgbCanvas c = renderMap(s, {}, o, &st);
  ASSERT_EQ(c.width(), 320);
  ASSERT_EQ(c.height(), 240);
  EXPECT_GT(st.hits, 0u);
  // The default camera looks at the centre of the box's bounds.
  const MapCamera cam = mapCamera(mapBounds(s, {}, o), o);
  const auto centre = cam.project(Eigen::Vector3d(0.5, 0.5, 0.25));
  ASSERT_TRUE(centre);
  EXPECT_NEAR((*centre)[0], 160.0, 1e-6);
  EXPECT_NEAR((*centre)[1], 120.0, 1e-6);
  EXPECT_GT(cam.eye.z(), 0.5);  // from above
  EXPECT_LT(cam.eye.x(), 0.0);  // on the (min x, min y) side
  EXPECT_LT(cam.eye.y(), 0.0);
  EXPECT_TRUE(shadeOfAny(c.pixel(160, 120), layerColours(5)));
  for (const auto& [x, y] : std::vector<std::pair<int, int>>{{0, 0}, {319, 0}, {0, 239}, {319, 239}})
    EXPECT_EQ(c.pixel(x, y), kWhite) << x << "," << y;
  // The box fills a good part of the frame but not all of it.
  EXPECT_GT(st.hits, 320u * 240 / 10);
  EXPECT_LT(st.hits, 320u * 240 * 9 / 10);
  // All 8 corners of the box project inside the image.
  for (int k = 0; k < 8; ++k) {
    const auto p = cam.project(Eigen::Vector3d((k & 1) ? 1.0 : 0.0, (k & 2) ? 1.0 : 0.0, (k & 4) ? 0.5 : 0.0));
    ASSERT_TRUE(p);
    EXPECT_GE((*p)[0], 0);
    EXPECT_LE((*p)[0], 320);
    EXPECT_GE((*p)[1], 0);
    EXPECT_LE((*p)[1], 240);
  }
}

// The box and a one-voxel column at x, y index (30, 20), z 0..9: bounds [0, 3.1] x [0, 2.1] x [0, 1].
VoxelStore boxAndColumn() {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(9, 9, 4), VoxelState::kOccupied);
  s.fillBox(Index3(30, 20, 0), Index3(30, 20, 9), VoxelState::kOccupied);
  s.refreshExposed();
  return s;
}

TEST(MapRender, TopDownProjectsAVoxelAtKnownPixelCoordinates) {
  const VoxelStore s = boxAndColumn();
  MapRenderOptions o = plainOptions(400, 300);
  o.view = MapRenderOptions::View::kTopDown;
  const RgbCanvas c = renderMap(s, {}, o);
  // Documented fit: x-y extent in 90% of the image, square pixels, centred, +y up.
  const double mpp = std::max(3.1 / (400 * 0.9), 2.1 / (300 * 0.9));
  const double X = 200 + (3.05 - 1.55) / mpp, Y = 150 - (2.05 - 1.05) / mpp;
  const MapCamera cam = mapCamera(mapBounds(s, {}, o), o);
  const auto p = cam.project(Eigen::Vector3d(3.05, 2.05, 0.95));
  ASSERT_TRUE(p);
  EXPECT_NEAR((*p)[0], X, 1e-6);
  EXPECT_NEAR((*p)[1], Y, 1e-6);
  // The column's top voxel (z centre 0.95 of [0, 1]) at its pixel; background a voxel width away.
  EXPECT_TRUE(shadeOfAny(c.pixel(int(X), int(Y)), {heightColour(0.95)}));
  const int voxel_px = static_cast<int>(0.1 / mpp);
  EXPECT_EQ(c.pixel(int(X) + voxel_px, int(Y)), kWhite);
  EXPECT_EQ(c.pixel(int(X), int(Y) - voxel_px), kWhite);
  // The box's top (z centre 0.45) at its centre; the image's corners are background.
  const double bx = 200 + (0.5 - 1.55) / mpp, by = 150 - (0.5 - 1.05) / mpp;
  EXPECT_TRUE(shadeOfAny(c.pixel(int(bx), int(by)), {heightColour(0.45)}));
  EXPECT_EQ(c.pixel(0, 0), kWhite);
  EXPECT_EQ(c.pixel(399, 299), kWhite);
  // Top and box faces have the same shade (same normal): the colours differ only by height.
  const Rgb a = c.pixel(int(X), int(Y)), b = c.pixel(int(bx), int(by));
  EXPECT_NE(a, b);
}

TEST(MapRender, MaxZCutsAwayTheTopAndShowsCaps) {
  VoxelStore s(0.1);
  s.fillBox(Index3(0, 0, 0), Index3(9, 9, 9), VoxelState::kOccupied);
  s.refreshExposed();
  MapRenderOptions o = plainOptions(200, 200);
  o.view = MapRenderOptions::View::kTopDown;
  const RgbCanvas full = renderMap(s, {}, o);
  o.max_z = 0.55;
  MapRenderStats st;
  const RgbCanvas cut = renderMap(s, {}, o, &st);
  const MapBounds b = mapBounds(s, {}, o);
  EXPECT_DOUBLE_EQ(b.voxel_z_hi, 0.55);
  // The cap of voxel layer 5 (centre 0.55) is at the top of the colour range [0, 0.55].
  EXPECT_TRUE(shadeOfAny(cut.pixel(100, 100), {heightColour(1.0)}));
  EXPECT_TRUE(shadeOfAny(full.pixel(100, 100), {heightColour(0.95)}));
  EXPECT_GT(st.hits, 100u * 100);
  // A perspective view of the cut box still shows it, and nothing above the cut.
  o.view = MapRenderOptions::View::kPerspective;
  const RgbCanvas persp = renderMap(s, {}, o);
  EXPECT_NE(persp.pixel(100, 100), kWhite);
}

TEST(MapRender, OneAndTwoThreadsGiveTheSameImage) {
  VoxelStore s(0.05);
  s.fillBox(Index3(-40, -30, -1), Index3(40, 30, -1), VoxelState::kOccupied);  // floor
  s.fillBox(Index3(-40, -30, 0), Index3(-40, 30, 30), VoxelState::kOccupied);  // walls
  s.fillBox(Index3(-40, 30, 0), Index3(40, 30, 30), VoxelState::kOccupied);
  s.fillBox(Index3(5, -10, 0), Index3(15, 5, 12), VoxelState::kOccupied);    // a crate
  s.fillBox(Index3(-20, 10, 0), Index3(-18, 12, 20), VoxelState::kOccupied);  // a post
  s.refreshExposed();
  const std::vector<Eigen::Vector3d> path = {{-1.5, -1.2, 0.4}, {0.0, -1.0, 0.4}, {0.3, 0.6, 0.4}, {1.5, 1.2, 0.4}};
  MapRenderOptions o;
  o.width = 256;
  o.height = 192;
  o.markers = {{Eigen::Vector3d(0.5, -0.2, 0.7), {255, 140, 0}, 4.0}, {Eigen::Vector3d(-1.0, 1.4, 1.0), {0, 0, 0}, 3.0}};
  o.caption = "threads";
  for (const auto view : {MapRenderOptions::View::kPerspective, MapRenderOptions::View::kTopDown}) {
    o.view = view;
    std::vector<RgbCanvas> images;
    for (int threads : {1, 2}) {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      images.push_back(renderMap(s, path, o));
    }
    o.threaded = false;
    images.push_back(renderMap(s, path, o));
    o.threaded = true;
    EXPECT_EQ(images[0].data(), images[1].data());
    EXPECT_EQ(images[0].data(), images[2].data());
  }
}

TEST(MapRender, TrajectoryIsDrawnAndFadedWhereHidden) {
  const VoxelStore s = boxAndColumn();
  MapRenderOptions o = plainOptions(400, 300);
  o.view = MapRenderOptions::View::kTopDown;
  const RgbCanvas bare = renderMap(s, {}, o);
  // A path over empty ground from (1.5, 0.2) to (2.5, 1.8), then under the box's top (z 0.5) and out.
  const std::vector<Eigen::Vector3d> path = {{1.5, 0.2, 0.3}, {2.5, 1.8, 0.3}, {2.0, 0.5, 0.1}, {0.5, 0.5, 0.1}, {0.5, 1.5, 0.1}};
  const RgbCanvas c = renderMap(s, path, o);
  const MapCamera cam = mapCamera(mapBounds(s, path, o), o);
  const auto mid = cam.project(Eigen::Vector3d(2.0, 1.0, 0.3));
  ASSERT_TRUE(mid);
  EXPECT_EQ(c.pixel(int((*mid)[0]), int((*mid)[1])), o.trajectory_colour);
  // Inside the box: the box is drawn over it, so the path shows faded, neither its colour nor the box's.
  const auto hidden = cam.project(Eigen::Vector3d(0.7, 0.5, 0.1));
  ASSERT_TRUE(hidden);
  const Rgb h = c.pixel(int((*hidden)[0]), int((*hidden)[1]));
  const Rgb under = bare.pixel(int((*hidden)[0]), int((*hidden)[1]));
  EXPECT_NE(under, kWhite);
  EXPECT_NE(h, o.trajectory_colour);
  EXPECT_NE(h, under);
  // The path adds pixels of its colour along its length, and start and end markers.
  int coloured = 0;
  for (int y = 0; y < c.height(); ++y)
    for (int x = 0; x < c.width(); ++x) coloured += c.pixel(x, y) == o.trajectory_colour;
  const double length_px = (Eigen::Vector2d(1.0, 1.6).norm()) / cam.metres_per_pixel;
  EXPECT_GT(coloured, static_cast<int>(length_px * o.trajectory_px * 0.8));
  const auto start = cam.project(path.front());
  EXPECT_EQ(c.pixel(int((*start)[0]), int((*start)[1])), (Rgb{40, 185, 70}));
}

TEST(MapRender, EmptyStoreGivesABlankImageWithANote) {
  VoxelStore empty(0.1);
  empty.refreshExposed();
  MapRenderStats st;
  const RgbCanvas c = renderMap(empty, {}, MapRenderOptions{}, &st);
  EXPECT_EQ(c.width(), 1024);
  EXPECT_EQ(c.height(), 768);
  EXPECT_EQ(st.hits, 0u);
  const Box ink = inkBox(c);
  EXPECT_GT(ink.count, 0);  // the note
  EXPECT_GT(ink.y0, 768 / 3);
  EXPECT_LT(ink.y1, 768 * 2 / 3);
  EXPECT_EQ(c.pixel(0, 0), kWhite);
  // Free voxels only: still nothing to show. A trajectory alone is drawn.
  VoxelStore free_only(0.1);
  free_only.fillBox(Index3(0, 0, 0), Index3(5, 5, 5), VoxelState::kFree);
  free_only.refreshExposed();
  EXPECT_EQ(renderMap(free_only, {}, plainOptions(64, 48)).data(), renderMap(empty, {}, plainOptions(64, 48)).data());
  const RgbCanvas path = renderMap(empty, {{0, 0, 0}, {1, 1, 0}}, plainOptions(200, 150));
  int red = 0;
  for (int y = 0; y < 150; ++y)
    for (int x = 0; x < 200; ++x) red += path.pixel(x, y) == MapRenderOptions{}.trajectory_colour;
  EXPECT_GT(red, 100);
}

TEST(MapRender, BadOptionsThrow) {
  const VoxelStore s = boxStore();
  MapRenderOptions o;
  o.width = 0;
  EXPECT_THROW((void)renderMap(s, {}, o), ParameterError);
  o = MapRenderOptions{};
  o.fov_y_deg = 180;
  EXPECT_THROW((void)renderMap(s, {}, o), ParameterError);
  o = MapRenderOptions{};
  o.eye = Eigen::Vector3d(0.5, 0.5, 0.25);
  o.target = Eigen::Vector3d(0.5, 0.5, 0.25);
  EXPECT_THROW((void)renderMap(s, {}, o), ParameterError);
  o = MapRenderOptions{};
  o.max_z = std::nan("");
  EXPECT_THROW((void)renderMap(s, {}, o), ParameterError);
  // A given eye and target: looking straight down at the box from above shows its top.
  o = plainOptions(100, 100);
  o.eye = Eigen::Vector3d(0.5, 0.5, 5.0);
  o.target = Eigen::Vector3d(0.5, 0.5, 0.0);
  EXPECT_TRUE(shadeOfAny(renderMap(s, {}, o).pixel(50, 50), {heightColour(0.9)}));
  // A non-finite trajectory point is skipped.
  EXPECT_NO_THROW((void)renderMap(s, {{0, 0, 1}, {std::nan(""), 0, 0}, {1, 1, 1}}, plainOptions(64, 64)));
}

TEST(MapRender, WritesAPng) {
  test::TempDir d;
  writeMapRender(boxStore(), {}, plainOptions(64, 48), d.file("map.png"));
  const std::string bytes = readFile(d.file("map.png"));
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
}

TEST(MapRender, RealMapShowsVoxels) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  for (const auto view : {MapRenderOptions::View::kPerspective, MapRenderOptions::View::kTopDown}) {
    MapRenderOptions o = plainOptions(240, 180);
    o.view = view;
    MapRenderStats st;
    const RgbCanvas c = renderMap(map.store, {}, o, &st);
    EXPECT_GT(st.hits, 240u * 180 / 10);
    EXPECT_EQ(c.pixel(0, 0), kWhite);
  }
}

}  // namespace
}  // namespace surfront
