// A tiny RGB canvas (lines, arrows, discs) and its PNG encoding through stb_image_write, for top-down
// renders such as the next-best-view plot (paper Fig. 12).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace surfront {

using Rgb = std::array<std::uint8_t, 3>;

class RgbCanvas {
 public:
  RgbCanvas(int width, int height, Rgb background = {255, 255, 255});

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] Rgb pixel(int x, int y) const;
  // Pixels outside the canvas are ignored by every drawing call.
  void set(int x, int y, Rgb c);
  void fillRect(int x0, int y0, int x1, int y1, Rgb c);  // inclusive corners
  void disc(double cx, double cy, double radius, Rgb c);
  // A segment `thickness` pixels wide (round ends).
  void line(double x0, double y0, double x1, double y1, Rgb c, double thickness = 1.0);
  // A line from (x0, y0) to (x1, y1) with a filled triangular head of `head` pixels at (x1, y1).
  void arrow(double x0, double y0, double x1, double y1, Rgb c, double thickness, double head);
  [[nodiscard]] const std::vector<std::uint8_t>& data() const { return rgb_; }

 private:
  int width_, height_;
  std::vector<std::uint8_t> rgb_;
};

// PNG bytes of the canvas. Throws IoError (path "<png>") when stb cannot encode it.
[[nodiscard]] std::string encodePng(const RgbCanvas& canvas);
// Writes the PNG atomically.
void writePng(const RgbCanvas& canvas, const std::string& path);

}  // namespace surfront
