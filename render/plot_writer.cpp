#include <surfront/render/plot_writer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

#include <surfront/core/error.h>

namespace surfront {

namespace {

constexpr Rgb kInk = {0, 0, 0};
constexpr Rgb kGrid = {226, 226, 226};
constexpr Rgb kGreyText = {110, 110, 110};
constexpr double kHuge = 1e300;  // finite values beyond this are clamped, so that spans stay finite

struct DataRange {
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -std::numeric_limits<double>::infinity();
  double y_lo = x_lo, y_hi = x_hi;
  std::size_t points = 0;
};

bool usable(double x, double y) { return std::isfinite(x) && std::isfinite(y); }

DataRange dataRange(const PlotSpec& spec) {
  DataRange r;
  for (const PlotSeries& s : spec.series) {
    const std::size_t n = std::min(s.x.size(), s.y.size());
    for (std::size_t i = 0; i < n; ++i) {
      if (!usable(s.x[i], s.y[i])) continue;
      r.x_lo = std::min(r.x_lo, s.x[i]);
      r.x_hi = std::max(r.x_hi, s.x[i]);
      r.y_lo = std::min(r.y_lo, s.y[i]);
      r.y_hi = std::max(r.y_hi, s.y[i]);
      ++r.points;
    }
  }
  return r;
}

// Font scale for a canvas: 1 up to about 1280 x 800, then larger.
int fontScale(const PlotSpec& spec) { return std::max(1, std::min(spec.width / 640, spec.height / 400)); }

AxisTicks axisFor(std::optional<std::pair<double, double>> fixed, double lo, double hi, bool have_data,
                  int target) {
  if (fixed) return niceTicks(fixed->first, fixed->second, target, true);
  if (!have_data) return niceTicks(0.0, 1.0, target, true);
  return niceTicks(lo, hi, target, false);
}

}  // namespace

Rgb plotColour(std::size_t index) {
  static constexpr std::array<Rgb, 8> kPalette = {{{31, 100, 190}, {230, 110, 20}, {40, 150, 60},
                                                   {200, 40, 40}, {130, 90, 180}, {140, 90, 70},
                                                   {220, 100, 180}, {20, 170, 190}}};
  return kPalette[index % kPalette.size()];
}

AxisTicks niceTicks(double lo, double hi, int target, bool fixed) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = 0.0;
    hi = 1.0;
  }
  if (lo > hi) std::swap(lo, hi);
  lo = std::clamp(lo, -kHuge, kHuge);
  hi = std::clamp(hi, -kHuge, kHuge);
  if (!(hi - lo > std::abs(lo) * 1e-12) || hi - lo < std::numeric_limits<double>::min()) {
    // A single value: centre it in a range of its own order of magnitude.
    const double pad = lo != 0.0 ? std::abs(lo) * 0.5 : 0.5;
    lo -= pad;
    hi += pad;
  }
  target = std::clamp(target, 1, 50);
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  AxisTicks t;
  t.step = (f < 1.5 ? 1.0 : f < 3.5 ? 2.0 : f < 7.5 ? 5.0 : 10.0) * mag;
  constexpr double kEps = 1e-9;  // so that 0.30000000000000004 / 0.1 does not add an interval
  double k0 = std::ceil(lo / t.step - kEps), k1 = std::floor(hi / t.step + kEps);
  if (fixed) {
    t.lo = lo;
    t.hi = hi;
  } else {
    k0 = std::floor(lo / t.step + kEps);
    k1 = std::ceil(hi / t.step - kEps);
    t.lo = k0 * t.step;
    t.hi = k1 * t.step;
  }
  if (!(t.hi > t.lo)) {  // steps below the doubles' spacing; keep the given range
    t.lo = lo;
    t.hi = hi;
  }
  for (double k = k0; k <= k1 && t.values.size() < 200; k += 1.0) {
    const double v = k * t.step;
    t.values.push_back(std::abs(v) < t.step * 1e-9 ? 0.0 : v);
  }
  return t;
}

std::string tickLabel(double value, double step) {
  char buf[64];
  if (std::abs(value) < std::abs(step) * 1e-9) value = 0.0;
  const double a = std::max(std::abs(value), std::abs(step));
  if (a >= 1e6 || std::abs(step) < 1e-4 || !std::isfinite(step)) {
    std::snprintf(buf, sizeof buf, "%.4g", value);
  } else {
    const int decimals = std::clamp(static_cast<int>(-std::floor(std::log10(std::abs(step)) + 1e-9)), 0, 12);
    std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  }
  return buf;
}

PlotLayout plotLayout(const PlotSpec& spec) {
  if (spec.width < 64 || spec.width > 16384 || spec.height < 64 || spec.height > 16384) {
    throw ParameterError("plot: width and height must be in [64, 16384] pixels, got " +
                         std::to_string(spec.width) + " x " + std::to_string(spec.height));
  }
  const int s = fontScale(spec);
  const DataRange d = dataRange(spec);
  PlotLayout l;
  l.x = axisFor(spec.x_range, d.x_lo, d.x_hi, d.points > 0, std::clamp((spec.width - 150) / (90 * s), 2, 10));
  l.y = axisFor(spec.y_range, d.y_lo, d.y_hi, d.points > 0, std::clamp((spec.height - 100) / (60 * s), 2, 10));
  const int margin = 10 * s, tick = 4 * s, gap = 4 * s;
  int y_label_width = 0;
  for (double v : l.y.values) y_label_width = std::max(y_label_width, RgbCanvas::textWidth(tickLabel(v, l.y.step), s));
  const int last_x_label =
      l.x.values.empty() ? 0 : RgbCanvas::textWidth(tickLabel(l.x.values.back(), l.x.step), s);
  l.top = margin + (spec.title.empty() ? 0 : RgbCanvas::textHeight(spec.title, 2 * s) + gap * 2);
  l.left = margin + (spec.y_label.empty() ? 0 : RgbCanvas::kGlyphHeight * s + gap * 2) + y_label_width + tick + gap;
  l.right = spec.width - 1 - std::max(margin, last_x_label / 2 + gap);
  l.bottom = spec.height - 1 -
             (margin + (spec.x_label.empty() ? 0 : RgbCanvas::kGlyphHeight * s + gap) +
              RgbCanvas::kCapHeight * s + tick + gap * 2);
  // A tiny canvas with long labels: keep a data area of at least a few pixels.
  l.right = std::max(l.right, l.left + 8);
  l.bottom = std::max(l.bottom, l.top + 8);
  return l;
}

RgbCanvas renderLinePlot(const PlotSpec& spec) {
  const PlotLayout l = plotLayout(spec);
  const int s = fontScale(spec), tick = 4 * s, gap = 4 * s;
  RgbCanvas c(spec.width, spec.height);
  const auto column = [&](double v) { return std::clamp(static_cast<int>(std::floor(l.px(v))), l.left, l.right); };
  const auto row = [&](double v) { return std::clamp(static_cast<int>(std::floor(l.py(v))), l.top, l.bottom); };

  // Grid, frame, ticks and their labels.
  for (double v : l.x.values) c.fillRect(column(v), l.top, column(v), l.bottom, kGrid);
  for (double v : l.y.values) c.fillRect(l.left, row(v), l.right, row(v), kGrid);
  c.fillRect(l.left - 1, l.top - 1, l.right + 1, l.top - 1, kInk);
  c.fillRect(l.left - 1, l.bottom + 1, l.right + 1, l.bottom + 1, kInk);
  c.fillRect(l.left - 1, l.top - 1, l.left - 1, l.bottom + 1, kInk);
  c.fillRect(l.right + 1, l.top - 1, l.right + 1, l.bottom + 1, kInk);
  for (double v : l.x.values) {
    const int x = column(v);
    c.fillRect(x, l.bottom + 2, x + s - 1, l.bottom + 1 + tick, kInk);
    const std::string label = tickLabel(v, l.x.step);
    c.text(x - RgbCanvas::textWidth(label, s) / 2, l.bottom + 2 + tick + gap, label, kInk, s);
  }
  for (double v : l.y.values) {
    const int y = row(v);
    c.fillRect(l.left - 1 - tick, y, l.left - 2, y + s - 1, kInk);
    const std::string label = tickLabel(v, l.y.step);
    c.text(l.left - 1 - tick - gap - RgbCanvas::textWidth(label, s), y - RgbCanvas::kCapHeight * s / 2, label,
           kInk, s);
  }
  const int centre_x = (l.left + l.right) / 2, centre_y = (l.top + l.bottom) / 2;
  if (!spec.title.empty())
    c.text((spec.width - RgbCanvas::textWidth(spec.title, 2 * s)) / 2, 10 * s, spec.title, kInk, 2 * s);
  if (!spec.x_label.empty()) {
    c.text(centre_x - RgbCanvas::textWidth(spec.x_label, s) / 2,
           l.bottom + 2 + tick + gap * 2 + RgbCanvas::kCapHeight * s, spec.x_label, kInk, s);
  }
  if (!spec.y_label.empty())
    c.textUp(10 * s, centre_y + RgbCanvas::textWidth(spec.y_label, s) / 2, spec.y_label, kInk, s);

  // The series, cut to the data area. A point with no usable neighbour gets a dot, so that a
  // one-point series still shows.
  std::vector<std::array<double, 2>> drawn;  // pixel positions, for the legend's placement
  c.setClip(l.left, l.top, l.right, l.bottom);
  bool any = false;
  for (const PlotSeries& ser : spec.series) {
    const std::size_t n = std::min(ser.x.size(), ser.y.size());
    for (std::size_t i = 0; i < n; ++i) {
      if (!usable(ser.x[i], ser.y[i])) continue;
      any = true;
      const double x = l.px(ser.x[i]), y = l.py(ser.y[i]);
      drawn.push_back({x, y});
      if (ser.markers) {
        c.disc(x, y, 2.5 * s, ser.colour);
        continue;
      }
      const bool prev = i > 0 && usable(ser.x[i - 1], ser.y[i - 1]);
      const bool next = i + 1 < n && usable(ser.x[i + 1], ser.y[i + 1]);
      if (next) {
        const double x1 = l.px(ser.x[i + 1]), y1 = l.py(ser.y[i + 1]);
        c.line(x, y, x1, y1, ser.colour, 2.0 * s);
        const int k = std::min(1000, static_cast<int>(std::hypot(x1 - x, y1 - y) / 8));
        for (int j = 1; j <= k; ++j) drawn.push_back({x + (x1 - x) * j / (k + 1), y + (y1 - y) * j / (k + 1)});
      }
      if (!prev && !next) c.disc(x, y, 2.5 * s, ser.colour);
    }
  }
  c.resetClip();
  if (!any) {
    const char* note = "no data";
    c.text(centre_x - RgbCanvas::textWidth(note, 2 * s) / 2, centre_y - RgbCanvas::kCapHeight * s, note,
           kGreyText, 2 * s);
  }

  // Legend, in the corner of the data area that covers the fewest drawn points.
  std::vector<const PlotSeries*> entries;
  for (const PlotSeries& ser : spec.series)
    if (!ser.name.empty()) entries.push_back(&ser);
  if (!entries.empty()) {
    const int swatch = 18 * s, pad = 6 * s, line_h = 12 * s;
    int name_w = 0;
    for (const PlotSeries* e : entries) name_w = std::max(name_w, RgbCanvas::textWidth(e->name, s));
    const int w = pad * 3 + swatch + name_w, h = pad * 2 + line_h * static_cast<int>(entries.size()) - (line_h - RgbCanvas::kCapHeight * s);
    const int inset = 8 * s;
    const std::array<std::array<int, 2>, 4> corners = {{{l.right - inset - w, l.top + inset},
                                                        {l.right - inset - w, l.bottom - inset - h},
                                                        {l.left + inset, l.top + inset},
                                                        {l.left + inset, l.bottom - inset - h}}};
    std::size_t best = 0, best_count = std::numeric_limits<std::size_t>::max();
    for (std::size_t k = 0; k < corners.size(); ++k) {
      std::size_t count = 0;
      for (const auto& p : drawn)
        count += p[0] >= corners[k][0] - 2 && p[0] <= corners[k][0] + w + 2 && p[1] >= corners[k][1] - 2 &&
                 p[1] <= corners[k][1] + h + 2;
      if (count < best_count) {
        best = k;
        best_count = count;
      }
    }
    const int x0 = corners[best][0], y0 = corners[best][1];
    c.fillRect(x0, y0, x0 + w, y0 + h, {255, 255, 255});
    c.fillRect(x0, y0, x0 + w, y0, {150, 150, 150});
    c.fillRect(x0, y0 + h, x0 + w, y0 + h, {150, 150, 150});
    c.fillRect(x0, y0, x0, y0 + h, {150, 150, 150});
    c.fillRect(x0 + w, y0, x0 + w, y0 + h, {150, 150, 150});
    for (std::size_t k = 0; k < entries.size(); ++k) {
      const int y = y0 + pad + static_cast<int>(k) * line_h;
      const double mid = y + RgbCanvas::kCapHeight * s / 2.0;
      c.line(x0 + pad, mid, x0 + pad + swatch, mid, entries[k]->colour, 2.0 * s);
      c.text(x0 + pad * 2 + swatch, y, entries[k]->name, kInk, s);
    }
  }
  return c;
}

void writeLinePlot(const PlotSpec& spec, const std::string& path) { writePng(renderLinePlot(spec), path); }

}  // namespace surfront
