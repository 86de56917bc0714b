// A tiny RGB canvas (lines, arrows, discs, bitmap text) and its PNG encoding through stb_image_write,
// for top-down renders such as the next-best-view plot (paper Fig. 12), line plots and map renders.
// Text uses a built-in 5 x 7 font (descenders 2 rows more), so no font file is needed at run time.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace surfront {

using Rgb = std::array<std::uint8_t, 3>;

// An 8-bit RGB image, row-major from the top-left pixel, and drawing on it. Not thread-safe: one
// thread draws at a time.
class RgbCanvas {
 public:
  // A canvas of width x height pixels (each at least 1) filled with `background`; no clip.
  RgbCanvas(int width, int height, Rgb background = {255, 255, 255});

  // Size in pixels.
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  // The colour of a pixel, which must lie on the canvas.
  [[nodiscard]] Rgb pixel(int x, int y) const;
  // Pixels outside the canvas, or outside the clip rectangle, are ignored by every drawing call.
  void set(int x, int y, Rgb c);
  // Restricts drawing to the inclusive rectangle [x0, x1] x [y0, y1] (e.g. a plot's data area).
  void setClip(int x0, int y0, int x1, int y1);
  // Back to the whole canvas.
  void resetClip();
  // A filled rectangle with inclusive corners.
  void fillRect(int x0, int y0, int x1, int y1, Rgb c);
  // A filled disc: the pixels whose centre lies within `radius` of (cx, cy).
  void disc(double cx, double cy, double radius, Rgb c);
  // A segment `thickness` pixels wide (round ends).
  void line(double x0, double y0, double x1, double y1, Rgb c, double thickness = 1.0);
  // A line from (x0, y0) to (x1, y1) with a filled triangular head of `head` pixels at (x1, y1).
  void arrow(double x0, double y0, double x1, double y1, Rgb c, double thickness, double head);
  // Text with its top-left corner at (x, y), each font pixel a `scale` x `scale` square. Printable
  // ASCII has glyphs; '\n' starts a new line; any other character (a UTF-8 sequence counts as one)
  // is drawn as a box.
  void text(int x, int y, std::string_view s, Rgb c, int scale = 1);
  // The same, rotated 90 degrees counter-clockwise (reads bottom to top, e.g. a y-axis label), with
  // its bottom-left corner at (x, y).
  void textUp(int x, int y, std::string_view s, Rgb c, int scale = 1);
  // The pixels, three bytes each (r, g, b), row-major from the top-left.
  [[nodiscard]] const std::vector<std::uint8_t>& data() const { return rgb_; }

  // Font metrics in font pixels: glyphs are kGlyphWidth wide and advance by kGlyphAdvance; capitals
  // are kCapHeight tall, descenders reach kGlyphHeight; lines are kLineHeight apart.
  static constexpr int kGlyphWidth = 5, kGlyphAdvance = 6, kCapHeight = 7, kGlyphHeight = 9,
                       kLineHeight = 10;
  // Width in canvas pixels of the widest line of `s` (0 for ""), its pixels all lie in
  // [x, x + textWidth) when drawn at x; the height of its lines, descenders included.
  [[nodiscard]] static int textWidth(std::string_view s, int scale = 1);
  [[nodiscard]] static int textHeight(std::string_view s, int scale = 1);

 private:
  int width_, height_;
  int clip_x0_ = 0, clip_y0_ = 0, clip_x1_, clip_y1_;
  std::vector<std::uint8_t> rgb_;
};

// The font's rows for a character: 9 rows, bit 4 the leftmost column; nullptr when it has no glyph.
[[nodiscard]] const std::array<std::uint8_t, 9>* glyphRows(char c);

// PNG bytes of the canvas. Throws IoError (path "<png>") when stb cannot encode it.
[[nodiscard]] std::string encodePng(const RgbCanvas& canvas);
// Writes encodePng's bytes to `path` atomically. Throws IoError when it cannot encode or write.
void writePng(const RgbCanvas& canvas, const std::string& path);

}  // namespace surfront
