#include <surfront/render/png_writer.h>

#include <algorithm>
#include <cmath>
#include <string_view>

#include <stb/stb_image_write.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>

namespace surfront {

namespace {

// The font, drawn here as art: each band lists its characters, then 9 rows of their glyphs side by
// side (5 columns each, one space between). Rows 0-6 hold capitals and digits, rows 7-8 descenders.
// buildFont() parses it at compile time, so a malformed band fails the build.
struct FontBand {
  std::string_view chars;
  std::array<std::string_view, 9> rows;
};

constexpr FontBand kFontBands[] = {
    {" !\"#$%&'()*+,-./",
     {"..... ..#.. .#.#. .#.#. ..#.. ##... .##.. ..#.. ...#. .#... ..... ..... ..... ..... ..... .....",
      "..... ..#.. .#.#. .#.#. .#### ##..# #..#. ..#.. ..#.. ..#.. ..#.. ..#.. ..... ..... ..... ....#",
      "..... ..#.. .#.#. ##### #.#.. ...#. #.#.. .#... .#... ...#. #.#.# ..#.. ..... ..... ..... ...#.",
      "..... ..#.. ..... .#.#. .###. ..#.. .#... ..... .#... ...#. .###. ##### ..... ##### ..... ..#..",
      "..... ..#.. ..... ##### ..#.# .#... #.#.# ..... .#... ...#. #.#.# ..#.. ..... ..... ..... .#...",
      "..... ..... ..... .#.#. ####. #..## #..#. ..... ..#.. ..#.. ..#.. ..#.. .##.. ..... .##.. #....",
      "..... ..#.. ..... .#.#. ..#.. ...## .##.# ..... ...#. .#... ..... ..... .##.. ..... .##.. .....",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..#.. ..... ..... .....",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... .#... ..... ..... ....."}},
    {"0123456789:;<=>?",
     {".###. ..#.. .###. ##### ...#. ##### ..##. ##### .###. .###. ..... ..... ...#. ..... .#... .###.",
      "#...# .##.. #...# ...#. ..##. #.... .#... ....# #...# #...# .##.. .##.. ..#.. ..... ..#.. #...#",
      "#..## ..#.. ....# ..#.. .#.#. ####. #.... ...#. #...# #...# .##.. .##.. .#... ##### ...#. ....#",
      "#.#.# ..#.. ...#. ...#. #..#. ....# ####. ..#.. .###. .#### ..... ..... #.... ..... ....# ...#.",
      "##..# ..#.. ..#.. ....# ##### ....# #...# .#... #...# ....# .##.. .##.. .#... ##### ...#. ..#..",
      "#...# ..#.. .#... #...# ...#. #...# #...# .#... #...# ...#. .##.. .##.. ..#.. ..... ..#.. .....",
      ".###. .###. ##### .###. ...#. .###. .###. .#... .###. .##.. ..... ..#.. ...#. ..... .#... ..#..",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... .#... ..... ..... ..... .....",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ....."}},
    {"@ABCDEFGHIJKLMNO",
     {".###. .###. ####. .###. ###.. ##### ##### .###. #...# .###. ..### #...# #.... #...# #...# .###.",
      "#...# #...# #...# #...# #..#. #.... #.... #...# #...# ..#.. ...#. #..#. #.... ##.## #...# #...#",
      "#.### #...# #...# #.... #...# #.... #.... #.... #...# ..#.. ...#. #.#.. #.... #.#.# ##..# #...#",
      "#.#.# ##### ####. #.... #...# ####. ####. #.### ##### ..#.. ...#. ##... #.... #.#.# #.#.# #...#",
      "#.### #...# #...# #.... #...# #.... #.... #...# #...# ..#.. ...#. #.#.. #.... #...# #..## #...#",
      "#.... #...# #...# #...# #..#. #.... #.... #...# #...# ..#.. #..#. #..#. #.... #...# #...# #...#",
      ".#### #...# ####. .###. ###.. ##### #.... .#### #...# .###. .##.. #...# ##### #...# #...# .###.",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... .....",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ....."}},
    {"PQRSTUVWXYZ[\\]^_",
     {"####. .###. ####. .#### ##### #...# #...# #...# #...# #...# ##### .###. ..... .###. ..#.. .....",
      "#...# #...# #...# #.... ..#.. #...# #...# #...# #...# #...# ....# .#... #.... ...#. .#.#. .....",
      "#...# #...# #...# #.... ..#.. #...# #...# #...# .#.#. .#.#. ...#. .#... .#... ...#. #...# .....",
      "####. #...# ####. .###. ..#.. #...# #...# #.#.# ..#.. ..#.. ..#.. .#... ..#.. ...#. ..... .....",
      "#.... #.#.# #.#.. ....# ..#.. #...# #...# #.#.# .#.#. ..#.. .#... .#... ...#. ...#. ..... .....",
      "#.... #..#. #..#. ....# ..#.. #...# .#.#. #.#.# #...# ..#.. #.... .#... ....# ...#. ..... .....",
      "#.... .##.# #...# ####. ..#.. .###. ..#.. .#.#. #...# ..#.. ##### .###. ..... .###. ..... .....",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... #####",
      "..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ..... ....."}},
    {"`abcdefghijklmno",
     {".#... ..... #.... ..... ....# ..... ..##. ..... #.... ..#.. ...#. #.... .##.. ..... ..... .....",
      "..#.. ..... #.... ..... ....# ..... .#..# ..... #.... ..... ..... #.... ..#.. ..... ..... .....",
      "..... .###. ####. .###. .#### .###. .#... .#### #.##. .##.. ..##. #..#. ..#.. ##.#. #.##. .###.",
      "..... ....# #...# #.... #...# #...# ###.. #...# ##..# ..#.. ...#. #.#.. ..#.. #.#.# ##..# #...#",
      "..... .#### #...# #.... #...# ##### .#... #...# #...# ..#.. ...#. ##... ..#.. #.#.# #...# #...#",
      "..... #...# #...# #...# #...# #.... .#... #...# #...# ..#.. ...#. #.#.. ..#.. #.#.# #...# #...#",
      "..... .#### ####. .###. .#### .###. .#... .#### #...# .###. ...#. #..#. .###. #.#.# #...# .###.",
      "..... ..... ..... ..... ..... ..... ..... ....# ..... ..... #..#. ..... ..... ..... ..... .....",
      "..... ..... ..... ..... ..... ..... ..... .###. ..... ..... .##.. ..... ..... ..... ..... ....."}},
    {"pqrstuvwxyz{|}~",
     {"..... ..... ..... ..... .#... ..... ..... ..... ..... ..... ..... ...## ..#.. ##... .....",
      "..... ..... ..... ..... .#... ..... ..... ..... ..... ..... ..... ..#.. ..#.. ..#.. .....",
      "####. .#### #.##. .#### ###.. #...# #...# #...# #...# #...# ##### ..#.. ..#.. ..#.. .#...",
      "#...# #...# ##..# #.... .#... #...# #...# #...# .#.#. #...# ...#. .#... ..#.. ...#. #.#.#",
      "#...# #...# #.... .###. .#... #...# #...# #.#.# ..#.. #...# ..#.. ..#.. ..#.. ..#.. ...#.",
      "#...# #...# #.... ....# .#..# #..## .#.#. #.#.# .#.#. #...# .#... ..#.. ..#.. ..#.. .....",
      "####. .#### #.... ####. ..##. .##.# ..#.. .#.#. #...# .#### ##### ...## ..#.. ##... .....",
      "#.... ....# ..... ..... ..... ..... ..... ..... ..... ....# ..... ..... ..#.. ..... .....",
      "#.... ....# ..... ..... ..... ..... ..... ..... ..... .###. ..... ..... ..#.. ..... ....."}},
};

constexpr int kFirstGlyph = 32, kGlyphCount = 95;  // printable ASCII

struct Font {
  std::array<std::array<std::uint8_t, 9>, kGlyphCount> rows{};
  std::array<bool, kGlyphCount> present{};
};

constexpr Font buildFont() {
  Font f;
  for (const FontBand& b : kFontBands) {
    for (std::size_t g = 0; g < b.chars.size(); ++g) {
      const int c = static_cast<unsigned char>(b.chars[g]) - kFirstGlyph;
      if (c < 0 || c >= kGlyphCount || f.present[c]) throw "font: character out of range or repeated";
      for (int r = 0; r < 9; ++r) {
        if (b.rows[r].size() != b.chars.size() * 6 - 1) throw "font: a band row has the wrong length";
        std::uint8_t bits = 0;
        for (int k = 0; k < 5; ++k) {
          const char p = b.rows[r][g * 6 + k];
          if (p == '#') {
            bits = static_cast<std::uint8_t>(bits | (1 << (4 - k)));
          } else if (p != '.') {
            throw "font: glyph pixels are '#' or '.'";
          }
        }
        f.rows[c][r] = bits;
      }
      f.present[c] = true;
    }
  }
  return f;
}

constexpr Font kFont = buildFont();
// Drawn for characters without a glyph.
constexpr std::array<std::uint8_t, 9> kBoxGlyph = {0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F, 0, 0};

// Calls op(line, column, rows) for each character of s; a UTF-8 sequence is one (boxed) character.
template <class Op>
void forEachGlyph(std::string_view s, Op&& op) {
  int line = 0, column = 0;
  for (const char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch == '\n') {
      ++line;
      column = 0;
      continue;
    }
    if ((u & 0xC0) == 0x80) continue;  // UTF-8 continuation byte
    const std::array<std::uint8_t, 9>* rows = glyphRows(ch);
    op(line, column++, rows != nullptr ? *rows : kBoxGlyph);
  }
}

bool finite(double a, double b, double c = 0.0, double d = 0.0) {
  return std::isfinite(a) && std::isfinite(b) && std::isfinite(c) && std::isfinite(d);
}

}  // namespace

const std::array<std::uint8_t, 9>* glyphRows(char c) {
  const int i = static_cast<unsigned char>(c) - kFirstGlyph;
  if (i < 0 || i >= kGlyphCount || !kFont.present[i]) return nullptr;
  return &kFont.rows[i];
}

RgbCanvas::RgbCanvas(int width, int height, Rgb background)
    : width_(std::max(1, width)), height_(std::max(1, height)), clip_x1_(width_ - 1), clip_y1_(height_ - 1) {
  rgb_.resize(static_cast<std::size_t>(width_) * height_ * 3);
  for (std::size_t i = 0; i < rgb_.size(); i += 3) std::copy(background.begin(), background.end(), rgb_.begin() + i);
}

Rgb RgbCanvas::pixel(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * width_ + x) * 3;
  return {rgb_[i], rgb_[i + 1], rgb_[i + 2]};
}

void RgbCanvas::set(int x, int y, Rgb c) {
  if (x < clip_x0_ || y < clip_y0_ || x > clip_x1_ || y > clip_y1_) return;
  const std::size_t i = (static_cast<std::size_t>(y) * width_ + x) * 3;
  rgb_[i] = c[0];
  rgb_[i + 1] = c[1];
  rgb_[i + 2] = c[2];
}

void RgbCanvas::setClip(int x0, int y0, int x1, int y1) {
  clip_x0_ = std::max(0, x0);
  clip_y0_ = std::max(0, y0);
  clip_x1_ = std::min(width_ - 1, x1);
  clip_y1_ = std::min(height_ - 1, y1);
}

void RgbCanvas::resetClip() { setClip(0, 0, width_ - 1, height_ - 1); }

void RgbCanvas::fillRect(int x0, int y0, int x1, int y1, Rgb c) {
  for (int y = std::max(clip_y0_, y0); y <= std::min(clip_y1_, y1); ++y)
    for (int x = std::max(clip_x0_, x0); x <= std::min(clip_x1_, x1); ++x) set(x, y, c);
}

void RgbCanvas::disc(double cx, double cy, double radius, Rgb c) {
  if (!finite(cx, cy, radius)) return;
  // Loop over the disc's box cut to the clip rectangle: a huge or far-away disc costs nothing.
  const auto bound = [](double v, int lo, int hi) {
    return static_cast<int>(std::clamp(v, static_cast<double>(lo) - 1, static_cast<double>(hi) + 1));
  };
  const int x0 = bound(std::floor(cx - radius), clip_x0_, clip_x1_);
  const int x1 = bound(std::ceil(cx + radius), clip_x0_, clip_x1_);
  const int y0 = bound(std::floor(cy - radius), clip_y0_, clip_y1_);
  const int y1 = bound(std::ceil(cy + radius), clip_y0_, clip_y1_);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if ((x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) <= radius * radius) set(x, y, c);
}

void RgbCanvas::line(double x0, double y0, double x1, double y1, Rgb c, double thickness) {
  if (!finite(x0, y0, x1, y1) || !std::isfinite(thickness)) return;
  // Cut the segment to the clip rectangle grown by the pen (Liang-Barsky), so that a segment reaching
  // far outside costs only its visible part.
  const double r = std::max(0.5, 0.5 * thickness);
  {
    const double dx = x1 - x0, dy = y1 - y0;
    double t0 = 0.0, t1 = 1.0;
    const double p[4] = {-dx, dx, -dy, dy};
    const double q[4] = {x0 - (clip_x0_ - r - 1), (clip_x1_ + 1 + r + 1) - x0, y0 - (clip_y0_ - r - 1),
                         (clip_y1_ + 1 + r + 1) - y0};
    for (int i = 0; i < 4; ++i) {
      if (p[i] == 0) {
        if (q[i] < 0) return;
      } else {
        const double t = q[i] / p[i];
        if (p[i] < 0) {
          t0 = std::max(t0, t);
        } else {
          t1 = std::min(t1, t);
        }
      }
    }
    if (t0 > t1) return;
    const double ax = x0 + t0 * dx, ay = y0 + t0 * dy;
    x1 = x0 + t1 * dx;
    y1 = y0 + t1 * dy;
    x0 = ax;
    y0 = ay;
  }
  // Stamp discs along the segment at sub-pixel steps: simple, and round at the joints.
  const double len = std::hypot(x1 - x0, y1 - y0);
  const int steps = std::max(1, static_cast<int>(std::ceil(len * 2)));
  for (int i = 0; i <= steps; ++i) {
    const double t = static_cast<double>(i) / steps;
    disc(x0 + t * (x1 - x0), y0 + t * (y1 - y0), r, c);
  }
}

void RgbCanvas::arrow(double x0, double y0, double x1, double y1, Rgb c, double thickness, double head) {
  if (!finite(x0, y0, x1, y1) || !finite(thickness, head)) return;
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

void RgbCanvas::text(int x, int y, std::string_view s, Rgb c, int scale) {
  scale = std::max(1, scale);
  forEachGlyph(s, [&](int line, int column, const std::array<std::uint8_t, 9>& rows) {
    const int gx = x + column * kGlyphAdvance * scale, gy = y + line * kLineHeight * scale;
    for (int r = 0; r < kGlyphHeight; ++r)
      for (int k = 0; k < kGlyphWidth; ++k)
        if ((rows[r] >> (4 - k)) & 1)
          fillRect(gx + k * scale, gy + r * scale, gx + (k + 1) * scale - 1, gy + (r + 1) * scale - 1, c);
  });
}

void RgbCanvas::textUp(int x, int y, std::string_view s, Rgb c, int scale) {
  scale = std::max(1, scale);
  // Font pixel (column u, row v) of the unrotated text goes to (x + v, y - u).
  forEachGlyph(s, [&](int line, int column, const std::array<std::uint8_t, 9>& rows) {
    const int gu = column * kGlyphAdvance * scale, gv = line * kLineHeight * scale;
    for (int r = 0; r < kGlyphHeight; ++r)
      for (int k = 0; k < kGlyphWidth; ++k)
        if ((rows[r] >> (4 - k)) & 1) {
          const int px = x + gv + r * scale, py = y - gu - k * scale;
          fillRect(px, py - scale + 1, px + scale - 1, py, c);
        }
  });
}

int RgbCanvas::textWidth(std::string_view s, int scale) {
  scale = std::max(1, scale);
  int widest = 0;
  forEachGlyph(s, [&](int, int column, const std::array<std::uint8_t, 9>&) { widest = std::max(widest, column + 1); });
  return widest == 0 ? 0 : (widest * kGlyphAdvance - (kGlyphAdvance - kGlyphWidth)) * scale;
}

int RgbCanvas::textHeight(std::string_view s, int scale) {
  if (s.empty()) return 0;
  const int lines = 1 + static_cast<int>(std::count(s.begin(), s.end(), '\n'));
  return ((lines - 1) * kLineHeight + kGlyphHeight) * std::max(1, scale);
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
