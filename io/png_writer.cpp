#include "png_writer.h"

#include <algorithm>
#include <cmath>

#include <stb/stb_image_write.h>

#include "../engine/error.h"
#include "atomic_file.h"

namespace surfront {

RgbCanvas::RgbCanvas(int width, int height, Rgb background)
    : width_(std::max(1, width)), height_(std::max(1, height)) {
  rgb_.resize(static_cast<std::size_t>(width_) * height_ * 3);
  for (std::size_t i = 0; i < rgb_.size(); i += 3) std::copy(background.begin(), background.end(), rgb_.begin() + i);
}

Rgb RgbCanvas::pixel(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * width_ + x) * 3;
  return {rgb_[i], rgb_[i + 1], rgb_[i + 2]};
}

void RgbCanvas::set(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= width_ || y >= height_) return;
  const std::size_t i = (static_cast<std::size_t>(y) * width_ + x) * 3;
  rgb_[i] = c[0];
  rgb_[i + 1] = c[1];
  rgb_[i + 2] = c[2];
}

void RgbCanvas::fillRect(int x0, int y0, int x1, int y1, Rgb c) {
  for (int y = std::max(0, y0); y <= std::min(height_ - 1, y1); ++y)
    for (int x = std::max(0, x0); x <= std::min(width_ - 1, x1); ++x) set(x, y, c);
}

void RgbCanvas::disc(double cx, double cy, double radius, Rgb c) {
  const int x0 = static_cast<int>(std::floor(cx - radius)), x1 = static_cast<int>(std::ceil(cx + radius));
  const int y0 = static_cast<int>(std::floor(cy - radius)), y1 = static_cast<int>(std::ceil(cy + radius));
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if ((x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) <= radius * radius) set(x, y, c);
}

void RgbCanvas::line(double x0, double y0, double x1, double y1, Rgb c, double thickness) {
  // Stamp discs along the segment at sub-pixel steps: simple, and round at the joints.
  const double len = std::hypot(x1 - x0, y1 - y0);
  const int steps = std::max(1, static_cast<int>(std::ceil(len * 2)));
  const double r = std::max(0.5, 0.5 * thickness);
  for (int i = 0; i <= steps; ++i) {
    const double t = static_cast<double>(i) / steps;
    disc(x0 + t * (x1 - x0), y0 + t * (y1 - y0), r, c);
  }
}

void RgbCanvas::arrow(double x0, double y0, double x1, double y1, Rgb c, double thickness, double head) {
  const double len = std::hypot(x1 - x0, y1 - y0);
  if (len == 0) {
    disc(x0, y0, thickness, c);
    return;
  }
  const double ux = (x1 - x0) / len, uy = (y1 - y0) / len;
  const double bx = x1 - head * ux, by = y1 - head * uy;  // base of the head
  line(x0, y0, bx, by, c, thickness);
  // Fill the head triangle by scanning its bounding box with edge functions.
  const double hx[3] = {x1, bx - 0.5 * head * uy, bx + 0.5 * head * uy};
  const double hy[3] = {y1, by + 0.5 * head * ux, by - 0.5 * head * ux};
  const int xa = static_cast<int>(std::floor(std::min({hx[0], hx[1], hx[2]})));
  const int xb = static_cast<int>(std::ceil(std::max({hx[0], hx[1], hx[2]})));
  const int ya = static_cast<int>(std::floor(std::min({hy[0], hy[1], hy[2]})));
  const int yb = static_cast<int>(std::ceil(std::max({hy[0], hy[1], hy[2]})));
  auto edge = [](double ax, double ay, double bx2, double by2, double px, double py) {
    return (bx2 - ax) * (py - ay) - (by2 - ay) * (px - ax);
  };
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      const double px = x + 0.5, py = y + 0.5;
      const double e0 = edge(hx[0], hy[0], hx[1], hy[1], px, py);
      const double e1 = edge(hx[1], hy[1], hx[2], hy[2], px, py);
      const double e2 = edge(hx[2], hy[2], hx[0], hy[0], px, py);
      if ((e0 >= 0 && e1 >= 0 && e2 >= 0) || (e0 <= 0 && e1 <= 0 && e2 <= 0)) set(x, y, c);
    }
  }
}

std::string encodePng(const RgbCanvas& canvas) {
  std::string out;
  auto sink = [](void* context, void* data, int size) {
    static_cast<std::string*>(context)->append(static_cast<const char*>(data), static_cast<std::size_t>(size));
  };
  if (stbi_write_png_to_func(sink, &out, canvas.width(), canvas.height(), 3, canvas.data().data(),
                             canvas.width() * 3) == 0) {
    throw IoError("<png>", "stb_image_write could not encode a " + std::to_string(canvas.width()) + " x " +
                               std::to_string(canvas.height()) + " image");
  }
  return out;
}

void writePng(const RgbCanvas& canvas, const std::string& path) { writeFileAtomic(path, encodePng(canvas)); }

}  // namespace surfront
