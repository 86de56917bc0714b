// Line plots as PNG without Python at run time (docs/design.md §8: "CSV metrics, and plots"): coverage
// against distance or time for `surfront explore`. Axes with 1/2/5 x 10^k ticks, grid, legend, one
// polyline per series, drawn on an RgbCanvas with its built-in font.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <surfront/render/png_writer.h>

namespace surfront {

// One line of a plot.
struct PlotSeries {
  std::string name;  // legend entry; "" leaves the series out of the legend
  std::vector<double> x, y;  // points (x[i], y[i]); NaN or infinite values break the line there
  Rgb colour = {31, 100, 190};
  bool markers = false;      // a dot at every point and no line (a scatter plot)
};

// A whole plot: labels, series, axis ranges and image size.
struct PlotSpec {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  // Fixed axis ranges (e.g. y in [0, 1] for coverage); otherwise the data's range widened to ticks.
  std::optional<std::pair<double, double>> x_range, y_range;
  int width = 800, height = 500;  // pixels, each in [64, 16384]
};

// A distinct colour per series index, for callers that do not pick their own.
[[nodiscard]] Rgb plotColour(std::size_t index);

// Ticks at multiples of a 1, 2 or 5 x 10^k step covering [lo, hi] with about `target` intervals.
struct AxisTicks {
  double lo = 0.0, hi = 1.0;  // the axis range: [lo, hi] widened to the step unless fixed
  double step = 0.2;
  std::vector<double> values;  // the ticks inside [lo, hi], increasing
};
// `fixed`: keep [lo, hi] as given and put the ticks inside it. A degenerate range (lo == hi, or not
// finite) is widened around lo (or [0, 1]) first.
[[nodiscard]] AxisTicks niceTicks(double lo, double hi, int target = 6, bool fixed = false);
// A tick's label: as many decimals as the step needs, and no "-0".
[[nodiscard]] std::string tickLabel(double value, double step);

// Where renderLinePlot puts things: the data area in pixels and the mapping into it.
struct PlotLayout {
  int left = 0, top = 0, right = 0, bottom = 0;  // data area, inclusive pixel bounds
  AxisTicks x, y;
  // Canvas coordinates (pixel (i, j) covers [i, i + 1) x [j, j + 1)) of a data point.
  [[nodiscard]] double px(double xv) const { return left + (xv - x.lo) / (x.hi - x.lo) * (right + 1 - left); }
  [[nodiscard]] double py(double yv) const { return bottom + 1 - (yv - y.lo) / (y.hi - y.lo) * (bottom + 1 - top); }
};
// Throws ParameterError for a width or height outside [64, 16384].
[[nodiscard]] PlotLayout plotLayout(const PlotSpec& spec);

// The plot as an image: title, axis labels, grid, ticks, series and legend. Throws ParameterError for
// a width or height outside [64, 16384].
[[nodiscard]] RgbCanvas renderLinePlot(const PlotSpec& spec);
// Writes renderLinePlot's PNG atomically. Throws ParameterError as renderLinePlot, IoError naming the
// path when it cannot write.
void writeLinePlot(const PlotSpec& spec, const std::string& path);

}  // namespace surfront
