#include <surfront/render/map_render.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <utility>

#include <Eigen/Geometry>
#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/visibility/visibility.h>

namespace surfront {

namespace {

using Clock = std::chrono::steady_clock;

constexpr Rgb kWhite = {255, 255, 255};
constexpr Rgb kBlack = {0, 0, 0};
constexpr float kNoHit = std::numeric_limits<float>::infinity();

void validate(const MapRenderOptions& o) {
  if (o.width < 16 || o.width > 16384 || o.height < 16 || o.height > 16384) {
    throw ParameterError("render: width and height must be in [16, 16384] pixels, got " + std::to_string(o.width) +
                         " x " + std::to_string(o.height));
  }
  if (!(o.fov_y_deg > 1.0 && o.fov_y_deg < 170.0))
    throw ParameterError("render: fov_y_deg must be in (1, 170), got " + std::to_string(o.fov_y_deg));
  if (!(o.elevation_deg >= 0.0 && o.elevation_deg <= 90.0))
    throw ParameterError("render: elevation_deg must be in [0, 90], got " + std::to_string(o.elevation_deg));
  if (!(o.trajectory_px > 0.0 && o.trajectory_px <= 100.0))
    throw ParameterError("render: trajectory_px must be in (0, 100], got " + std::to_string(o.trajectory_px));
  const auto finite = [](const std::optional<Eigen::Vector3d>& v) { return !v || v->allFinite(); };
  if (!finite(o.eye) || !finite(o.target)) throw ParameterError("render: eye and target must be finite");
  if (o.max_z && !std::isfinite(*o.max_z)) throw ParameterError("render: max_z must be finite");
  if (o.azimuth_deg && !std::isfinite(*o.azimuth_deg)) throw ParameterError("render: azimuth_deg must be finite");
}

Eigen::Vector3d voxelNormal(VoxelFace f) {
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  const int i = static_cast<int>(f);
  n[i / 2] = (i & 1) ? 1.0 : -1.0;
  return n;
}

Rgb scaleRgb(Rgb c, double k) {
  Rgb out;
  for (int i = 0; i < 3; ++i) out[i] = static_cast<std::uint8_t>(std::clamp(std::lround(c[i] * k), 0L, 255L));
  return out;
}

Rgb blend(Rgb a, Rgb b, double alpha) {  // alpha of a over b
  Rgb out;
  for (int i = 0; i < 3; ++i)
    out[i] = static_cast<std::uint8_t>(std::clamp(std::lround(alpha * a[i] + (1 - alpha) * b[i]), 0L, 255L));
  return out;
}

// Annotation font scale: 2 at 1024 x 768, 1 below about 800 x 600.
int textScale(const MapRenderOptions& o) {
  return std::max(1, static_cast<int>(std::lround(std::min(o.width / 640.0, o.height / 480.0))));
}

// Depth-tested drawing over the traced image: a pixel is hidden when the surface it shows lies
// closer than the drawn point by more than `tolerance`.
class Overlay {
 public:
  Overlay(const MapCamera& camera, const std::vector<float>& depth, const RgbCanvas& base, RgbCanvas& image,
          double tolerance)
      : cam_(camera), depth_(depth), base_(base), image_(image), tolerance_(tolerance) {}

  enum class Pass { kHidden, kVisible, kAll };

  // Stamps discs of `radius` along the projected segment, at most half a pixel apart.
  void segment(Eigen::Vector3d a, Eigen::Vector3d b, double radius, Rgb colour, Pass pass, double alpha = 1.0) {
    if (!a.allFinite() || !b.allFinite()) return;
    if (cam_.view == MapRenderOptions::View::kPerspective && !clipNear(a, b)) return;
    const auto pa = cam_.project(a), pb = cam_.project(b);
    if (!pa || !pb) return;
    const double len = std::hypot((*pb)[0] - (*pa)[0], (*pb)[1] - (*pa)[1]);
    const int n = static_cast<int>(std::clamp(std::ceil(len * 2.0), 1.0, 200000.0));
    for (int i = 0; i <= n; ++i) {
      const auto p = cam_.project(a + (b - a) * (static_cast<double>(i) / n));
      if (p) disc(*p, radius, colour, pass, alpha);
    }
  }

  void point(const Eigen::Vector3d& p, double radius, Rgb colour, Pass pass, double alpha = 1.0) {
    if (!p.allFinite()) return;
    if (const auto q = cam_.project(p)) disc(*q, radius, colour, pass, alpha);
  }

 private:
  // Keeps the part of [a, b] in front of a near plane just ahead of the eye.
  bool clipNear(Eigen::Vector3d& a, Eigen::Vector3d& b) const {
    constexpr double kNear = 1e-3;
    const double za = (a - cam_.eye).dot(cam_.forward), zb = (b - cam_.eye).dot(cam_.forward);
    if (za < kNear && zb < kNear) return false;
    if (za < kNear) a = a + (b - a) * ((kNear - za) / (zb - za));
    if (zb < kNear) b = b + (a - b) * ((kNear - zb) / (za - zb));
    return true;
  }

  void disc(const Eigen::Vector3d& p, double radius, Rgb colour, Pass pass, double alpha) {
    if (!std::isfinite(radius) || radius <= 0.0) return;
    radius = std::min(radius, 200.0);
    const double cx = p[0], cy = p[1];
    if (cx < -radius - 2 || cy < -radius - 2 || cx > image_.width() + radius + 2 || cy > image_.height() + radius + 2)
      return;
    const int x0 = static_cast<int>(std::floor(cx - radius)), x1 = static_cast<int>(std::ceil(cx + radius));
    const int y0 = static_cast<int>(std::floor(cy - radius)), y1 = static_cast<int>(std::ceil(cy + radius));
    for (int y = std::max(0, y0); y <= std::min(image_.height() - 1, y1); ++y) {
      for (int x = std::max(0, x0); x <= std::min(image_.width() - 1, x1); ++x) {
        if ((x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) > radius * radius) continue;
        const float surface = depth_[static_cast<std::size_t>(y) * image_.width() + x];
        const bool hidden = p[2] > static_cast<double>(surface) + tolerance_;
        if (pass == Pass::kHidden && !hidden) continue;
        if (pass == Pass::kVisible && hidden) continue;
        image_.set(x, y, alpha >= 1.0 ? colour : blend(colour, base_.pixel(x, y), alpha));
      }
    }
  }

  const MapCamera& cam_;
  const std::vector<float>& depth_;
  const RgbCanvas& base_;
  RgbCanvas& image_;
  double tolerance_;
};

}  // namespace

Rgb heightColour(double t) {
  // Deep blue through teal and green to yellow: light enough to shade, and leaves red to the path.
  static constexpr std::array<std::array<double, 3>, 5> kStops = {
      {{55, 75, 165}, {35, 135, 180}, {45, 170, 125}, {140, 200, 70}, {250, 220, 60}}};
  if (!std::isfinite(t)) t = 0.0;
  t = std::clamp(t, 0.0, 1.0) * (kStops.size() - 1);
  const std::size_t i = std::min<std::size_t>(static_cast<std::size_t>(t), kStops.size() - 2);
  const double f = t - static_cast<double>(i);
  Rgb c;
  for (int k = 0; k < 3; ++k) c[k] = static_cast<std::uint8_t>(std::lround(kStops[i][k] * (1 - f) + kStops[i + 1][k] * f));
  return c;
}

MapBounds mapBounds(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                    const MapRenderOptions& options) {
  MapBounds b;
  const auto add = [&](const Eigen::Vector3d& p) {
    if (b.empty) {
      b.lo = b.hi = p;
      b.empty = false;
    }
    b.lo = b.lo.cwiseMin(p);
    b.hi = b.hi.cwiseMax(p);
  };
  const double r = store.resolution();
  constexpr int kMaxInt = std::numeric_limits<int>::max(), kMinInt = std::numeric_limits<int>::min();
  for (const VoxelBlock& block : store.blocks()) {
    if (!block.occupied.any()) continue;
    Index3 lo = Index3::Constant(kMaxInt), hi = Index3::Constant(kMinInt);
    block.occupied.forEachSet([&](int local) {
      const Index3 v = block.voxelIndex(local);
      if (options.max_z && v.z() * r >= *options.max_z) return;  // wholly above the cut
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    });
    if (lo.x() == kMaxInt) continue;
    const Eigen::Vector3d box_lo = lo.cast<double>() * r;
    Eigen::Vector3d box_hi = (hi.cast<double>().array() + 1.0).matrix() * r;
    if (options.max_z) box_hi.z() = std::min(box_hi.z(), *options.max_z);
    b.block_boxes.emplace_back(box_lo, box_hi);
    add(box_lo);
    add(box_hi);
  }
  if (!b.empty) {
    b.has_voxels = true;
    b.voxel_z_lo = b.lo.z();
    b.voxel_z_hi = b.hi.z();
  }
  for (const auto& p : trajectory)
    if (p.allFinite()) b.points.push_back(p);
  for (const auto& m : options.markers)
    if (m.position.allFinite()) b.points.push_back(m.position);
  for (const auto& p : b.points) add(p);
  return b;
}

void MapCamera::ray(double px, double py, Eigen::Vector3d* origin, Eigen::Vector3d* direction) const {
  if (view == MapRenderOptions::View::kTopDown) {
    *origin = Eigen::Vector3d(centre.x() + (px - 0.5 * width) * metres_per_pixel,
                              centre.y() - (py - 0.5 * height) * metres_per_pixel, top_z);
    *direction = -Eigen::Vector3d::UnitZ();
    return;
  }
  const double half = 0.5 * height;
  const double nx = (px - 0.5 * width) / half * tan_half_fov, ny = (py - half) / half * tan_half_fov;
  *origin = eye;
  *direction = (forward + nx * right - ny * up).normalized();
}

std::optional<Eigen::Vector3d> MapCamera::project(const Eigen::Vector3d& p) const {
  if (view == MapRenderOptions::View::kTopDown) {
    return Eigen::Vector3d(0.5 * width + (p.x() - centre.x()) / metres_per_pixel,
                           0.5 * height - (p.y() - centre.y()) / metres_per_pixel, top_z - p.z());
  }
  const Eigen::Vector3d d = p - eye;
  const double z = d.dot(forward);
  if (!(z > 1e-9)) return std::nullopt;
  const double half = 0.5 * height;
  return Eigen::Vector3d(0.5 * width + d.dot(right) / z / tan_half_fov * half,
                         half - d.dot(up) / z / tan_half_fov * half, d.norm());
}

MapCamera mapCamera(const MapBounds& bounds, const MapRenderOptions& o) {
  validate(o);
  MapCamera cam;
  cam.view = o.view;
  cam.width = o.width;
  cam.height = o.height;
  const Eigen::Vector3d lo = bounds.empty ? Eigen::Vector3d::Zero() : bounds.lo;
  const Eigen::Vector3d hi = bounds.empty ? Eigen::Vector3d::Ones() : bounds.hi;
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  if (o.view == MapRenderOptions::View::kTopDown) {
    constexpr double kMargin = 0.05;
    const double ex = std::max(hi.x() - lo.x(), 1e-3), ey = std::max(hi.y() - lo.y(), 1e-3);
    cam.centre = centre.head<2>();
    cam.metres_per_pixel = std::max(ex / (o.width * (1 - 2 * kMargin)), ey / (o.height * (1 - 2 * kMargin)));
    cam.top_z = hi.z() + 1.0;
    return cam;
  }
  cam.tan_half_fov = std::tan(0.5 * o.fov_y_deg * std::numbers::pi / 180.0);
  const Eigen::Vector3d target = o.target.value_or(centre);
  const auto basis = [&cam](const Eigen::Vector3d& forward) {
    cam.forward = forward.normalized();
    // Up is +z unless the camera looks (nearly) straight up or down; then +y.
    const Eigen::Vector3d world_up =
        std::abs(cam.forward.z()) > 0.999 ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
    cam.right = cam.forward.cross(world_up).normalized();
    cam.up = cam.right.cross(cam.forward);
  };
  if (o.eye) {
    if ((target - *o.eye).norm() < 1e-9) throw ParameterError("render: the eye lies on the target");
    cam.eye = *o.eye;
    basis(target - cam.eye);
    return cam;
  }
  // Azimuth: given, or from the (min x, min y) side, 30 degrees off square to the longer side.
  double azimuth = 0.0;
  if (o.azimuth_deg) {
    azimuth = *o.azimuth_deg * std::numbers::pi / 180.0;
  } else {
    azimuth = (hi.x() - lo.x() >= hi.y() - lo.y() ? 240.0 : 210.0) * std::numbers::pi / 180.0;
  }
  const double el = o.elevation_deg * std::numbers::pi / 180.0;
  const Eigen::Vector3d back(std::cos(el) * std::cos(azimuth), std::cos(el) * std::sin(azimuth),
                             std::sin(el));  // target -> eye
  basis(-back);
  // The nearest distance at which every point to keep (the corners of the blocks' occupied boxes,
  // the trajectory, the markers; the bounds' corners when there are none) projects inside 92% of
  // the frame: for each, |right offset| / (dist + forward offset) <= tan, and likewise up.
  const double tan_v = cam.tan_half_fov * 0.92, tan_h = tan_v * o.width / o.height;
  double dist = 1e-3;
  const auto keep = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = p - target;
    const double along = d.dot(cam.forward);
    dist = std::max({dist, std::abs(d.dot(cam.right)) / tan_h - along, std::abs(d.dot(cam.up)) / tan_v - along,
                     1e-3 - along});
  };
  const auto keepBox = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    for (int k = 0; k < 8; ++k)
      keep(Eigen::Vector3d((k & 1) ? b.x() : a.x(), (k & 2) ? b.y() : a.y(), (k & 4) ? b.z() : a.z()));
  };
  for (const auto& [a, b] : bounds.block_boxes) keepBox(a, b);
  for (const auto& p : bounds.points) keep(p);
  if (bounds.block_boxes.empty() && bounds.points.empty()) keepBox(lo, hi);
  cam.eye = target + back * dist;
  return cam;
}

RgbCanvas renderMap(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                    const MapRenderOptions& o, MapRenderStats* stats) {
  const auto t_start = Clock::now();
  validate(o);
  MapRenderStats st;
  const MapBounds bounds = mapBounds(store, trajectory, o);
  const MapCamera cam = mapCamera(bounds, o);
  const int w = o.width, h = o.height, s = textScale(o);
  RgbCanvas image(w, h, kWhite);
  std::vector<float> depth(static_cast<std::size_t>(w) * h, kNoHit);

  if (bounds.has_voxels) {
    const auto t_scene = Clock::now();
    VisibilityOptions vo;
    vo.threaded = o.threaded;
    const Visibility vis(store, vo);
    st.scene_ms = msSince(t_scene);
    const auto t_trace = Clock::now();
    const double res = store.resolution();
    const double z_lo = bounds.voxel_z_lo, z_span = std::max(bounds.voxel_z_hi - bounds.voxel_z_lo, res);
    // The light comes from above, over the camera's shoulder: top faces brightest, and the two side
    // faces the default camera sees get different shades.
    const Eigen::Vector3d light =
        cam.view == MapRenderOptions::View::kTopDown
            ? Eigen::Vector3d(-0.3, -0.5, 0.81).normalized()
            : (Eigen::Vector3d::UnitZ() * 1.1 - cam.forward * 0.5 + cam.right * 0.35).normalized();
    const double pixel_angle = 2.0 * cam.tan_half_fov / h;  // metres per pixel per metre of distance
    std::vector<std::size_t> row_hits(static_cast<std::size_t>(h), 0);

    auto trace = [&](int y0, int y1) {
      VoxelAccessor acc(store);
      for (int y = y0; y < y1; ++y) {
        std::size_t hits = 0;
        for (int x = 0; x < w; ++x) {
          Eigen::Vector3d org, dir;
          cam.ray(x + 0.5, y + 0.5, &org, &dir);
          // Hit: distance, voxel, face; with a cut, the part of the ray above it is skipped and a
          // cut voxel shows its cap.
          float t = kNoHit;
          Index3 voxel = Index3::Zero();
          VoxelFace face = VoxelFace::kPlusZ;
          float t_min = 0.0f, t_max = kNoHit;
          bool traced = true;
          if (o.max_z) {
            const double zc = *o.max_z;
            if (org.z() > zc) {
              if (dir.z() < 0) {
                const double tc = (zc - org.z()) / dir.z();
                const Eigen::Vector3d p = org + tc * dir;
                const Index3 cap(static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
                                 static_cast<int>(std::ceil(zc / res)) - 1);
                if (acc.occupied(cap)) {
                  t = static_cast<float>(tc);
                  voxel = cap;
                  traced = false;
                } else {
                  t_min = static_cast<float>(tc);
                }
              } else {
                traced = false;
              }
            } else if (dir.z() > 0) {
              t_max = static_cast<float>((zc - org.z()) / dir.z());
            }
          }
          if (traced) {
            if (const auto hit = vis.firstHit(org.cast<float>(), dir.cast<float>(), t_max, t_min)) {
              t = hit->distance;
              voxel = hit->voxel;
              face = hit->face;
            }
          }
          if (t == kNoHit) continue;
          ++hits;
          depth[static_cast<std::size_t>(y) * w + x] = t;
          const Eigen::Vector3d n = voxelNormal(face);
          const double lambert = std::max(0.0, n.dot(light));
          double shade = 0.42 + 0.58 * lambert;
          const double zv = (voxel.z() + 0.5) * res;
          if (o.voxel_edges) {
            const double footprint = cam.view == MapRenderOptions::View::kTopDown ? cam.metres_per_pixel
                                                                                  : t * pixel_angle;
            if (res >= 5.0 * footprint) {
              // Distance to the face's border, in voxels, along its two in-plane axes.
              const Eigen::Vector3d p = org + static_cast<double>(t) * dir;
              const int axis = static_cast<int>(face) / 2;
              double edge = 1.0;
              for (int a = 0; a < 3; ++a) {
                if (a == axis) continue;
                const double f = p[a] / res - voxel[a];
                edge = std::min({edge, std::abs(f), std::abs(1.0 - f)});
              }
              if (edge * res < 0.8 * footprint) shade *= 0.72;
            }
          }
          image.set(x, y, scaleRgb(heightColour((zv - z_lo) / z_span), shade));
        }
        row_hits[static_cast<std::size_t>(y)] = hits;
      }
    };
    if (o.threaded) {
      parallelFor(tbb::blocked_range<int>(0, h, 4),
                  [&](const tbb::blocked_range<int>& r) { trace(r.begin(), r.end()); });
    } else {
      trace(0, h);
    }
    for (std::size_t n : row_hits) st.hits += n;
    if (o.outlines) {
      // A pixel whose right, left, upper or lower neighbour shows something much farther (or
      // nothing) lies on a silhouette: darken it. Reads only the depths, so rows are independent.
      const double jump_abs = 4.0 * res, jump_rel = 0.03;
      auto outline = [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
          for (int x = 0; x < w; ++x) {
            const float t = depth[static_cast<std::size_t>(y) * w + x];
            if (t == kNoHit) continue;
            const double limit = t + std::max(jump_abs, jump_rel * t);
            bool edge = false;
            for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
              const int nx = x + dx, ny = y + dy;
              if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
              if (depth[static_cast<std::size_t>(ny) * w + nx] > limit) edge = true;
            }
            if (edge) image.set(x, y, scaleRgb(image.pixel(x, y), 0.55));
          }
        }
      };
      if (o.threaded) {
        parallelFor(tbb::blocked_range<int>(0, h, 8),
                    [&](const tbb::blocked_range<int>& r) { outline(r.begin(), r.end()); });
      } else {
        outline(0, h);
      }
    }
    st.trace_ms = msSince(t_trace);
  }

  // Overlays: markers, then the trajectory (hidden parts faded, visible ones over a white halo),
  // start and end on top.
  const RgbCanvas base = image;
  Overlay overlay(cam, depth, base, image, 1.5 * store.resolution());
  using Pass = Overlay::Pass;
  for (const MapMarker& m : o.markers) {
    overlay.point(m.position, m.radius_px, m.colour, Pass::kHidden, 0.35);
    overlay.point(m.position, m.radius_px + 1.0, {40, 40, 40}, Pass::kVisible);
    overlay.point(m.position, m.radius_px, m.colour, Pass::kVisible);
  }
  const double r = 0.5 * o.trajectory_px;
  for (const Pass pass : {Pass::kHidden, Pass::kVisible}) {
    for (std::size_t i = 0; i + 1 < trajectory.size(); ++i) {
      if (pass == Pass::kHidden) {
        overlay.segment(trajectory[i], trajectory[i + 1], r, o.trajectory_colour, pass, 0.4);
      } else {
        overlay.segment(trajectory[i], trajectory[i + 1], r + 1.25, kWhite, pass);
      }
    }
    if (pass == Pass::kVisible) {
      for (std::size_t i = 0; i + 1 < trajectory.size(); ++i)
        overlay.segment(trajectory[i], trajectory[i + 1], r, o.trajectory_colour, pass);
    }
  }
  if (!trajectory.empty()) {
    const double m = std::max(4.0, 1.8 * o.trajectory_px);
    overlay.point(trajectory.front(), m + 1.5, kBlack, Pass::kAll);
    overlay.point(trajectory.front(), m, {40, 185, 70}, Pass::kAll);
    overlay.point(trajectory.back(), m + 1.5, kBlack, Pass::kAll);
    overlay.point(trajectory.back(), m, o.trajectory_colour, Pass::kAll);
  }

  // Annotations.
  if (!bounds.has_voxels) {
    const char* note = "empty map: no occupied voxels";
    image.text((w - RgbCanvas::textWidth(note, 2 * s)) / 2, h / 2 - RgbCanvas::kCapHeight * s, note, {120, 120, 120},
               2 * s);
  }
  if (!o.caption.empty()) image.text(8 * s, 8 * s, o.caption, kBlack, s);
  if (o.height_legend && bounds.has_voxels && h >= 120 && w >= 120) {
    const int bar_w = 10 * s, bar_h = std::min(90 * s, h / 4);
    char top[32], bottom[32];
    std::snprintf(top, sizeof top, "%.2f m", bounds.voxel_z_hi);
    std::snprintf(bottom, sizeof bottom, "%.2f m", bounds.voxel_z_lo);
    const int label_w = std::max(RgbCanvas::textWidth(top, s), RgbCanvas::textWidth(bottom, s));
    const int x1 = w - 1 - 8 * s, x0 = x1 - bar_w - 4 * s - label_w, y0 = 8 * s;
    image.fillRect(x0 - 4 * s, y0 - 4 * s, x1 + 4 * s, y0 + bar_h + 4 * s, kWhite);
    for (int y = 0; y < bar_h; ++y) {
      const Rgb c = heightColour(1.0 - static_cast<double>(y) / std::max(1, bar_h - 1));
      image.fillRect(x0, y0 + y, x0 + bar_w - 1, y0 + y, c);
    }
    image.text(x0 + bar_w + 4 * s, y0, top, kBlack, s);
    image.text(x0 + bar_w + 4 * s, y0 + bar_h - RgbCanvas::kCapHeight * s, bottom, kBlack, s);
  }
  st.total_ms = msSince(t_start);
  if (stats) *stats = st;
  return image;
}

void writeMapRender(const VoxelStore& store, const std::vector<Eigen::Vector3d>& trajectory,
                    const MapRenderOptions& options, const std::string& path, MapRenderStats* stats) {
  writePng(renderMap(store, trajectory, options, stats), path);
}

}  // namespace surfront
