#include <surfront/sim/ground_truth.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <limits>
#include <numbers>

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/planner/ground_map.h>

namespace surfront {
namespace {

std::uint64_t mix64(std::uint64_t h, std::uint64_t v) {
  h ^= v + 0x9E3779B97F4A7C15ULL + (h << 6) + (h >> 2);
  h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ULL;
  h = (h ^ (h >> 27)) * 0x94D049BB133111EBULL;
  return h ^ (h >> 31);
}

std::uint64_t bitsOf(double d) {
  std::uint64_t u = 0;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

// Sutherland-Hodgman clip of a polygon to z >= lo (sign +1) or z <= hi (sign -1).
std::vector<Eigen::Vector3d> clipZ(const std::vector<Eigen::Vector3d>& poly, double z, double sign) {
  std::vector<Eigen::Vector3d> out;
  const std::size_t n = poly.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = poly[i];
    const Eigen::Vector3d& b = poly[(i + 1) % n];
    const double da = sign * (a.z() - z), db = sign * (b.z() - z);
    if (da >= 0) out.push_back(a);
    if ((da >= 0) != (db >= 0)) out.push_back(a + (b - a) * (da / (da - db)));
  }
  return out;
}

double segmentDistance2(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).squaredNorm();
}

constexpr char kCacheMagic[8] = {'S', 'F', 'G', 'T', 'v', '1', '\n', '\0'};

}  // namespace

std::string defaultCacheDir() {
  if (const char* x = std::getenv("SURFRONT_CACHE_DIR"); x != nullptr && *x != '\0') return x;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x != nullptr && *x != '\0') return std::string(x) + "/surfront";
  if (const char* h = std::getenv("HOME"); h != nullptr && *h != '\0') return std::string(h) + "/.cache/surfront";
  return "";
}

void GroundTruthParams::validate() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0.0 && std::isfinite(v))) throw ParameterError(std::string("ground truth: ") + name + " must be positive");
  };
  positive(resolution_m, "resolution_m");
  positive(collision_cell_m, "collision_cell_m");
  positive(robot_radius_m, "robot_radius_m");
  positive(pose_clearance_m, "pose_clearance_m");
  if (pose_clearance_m < robot_radius_m) throw ParameterError("ground truth: pose_clearance_m must be >= robot_radius_m");
  positive(sensor_height_m, "sensor_height_m");
  positive(robot_height_m, "robot_height_m");
  positive(sensor_range_m, "sensor_range_m");
  positive(fov_v_rad, "fov_v_rad");
  positive(pose_spacing_m, "pose_spacing_m");
  positive(ray_step_rad, "ray_step_rad");
  if (!(step_height_m >= 0.0 && step_height_m < robot_height_m)) {
    throw ParameterError("ground truth: step_height_m must be in [0, robot_height_m)");
  }
  if (collision_cell_m > robot_radius_m / 4) {
    throw ParameterError("ground truth: collision_cell_m must be at most robot_radius_m / 4");
  }
}

std::uint64_t GroundTruthParams::hash() const {
  std::uint64_t h = 0x5355524652ULL;
  for (double d : {resolution_m, robot_radius_m, pose_clearance_m, sensor_height_m, step_height_m, robot_height_m, sensor_range_m,
                   fov_v_rad, pose_spacing_m, ray_step_rad, collision_cell_m}) {
    h = mix64(h, bitsOf(d));
  }
  return h;
}

std::uint64_t meshHash(const TriangleMesh& mesh) {
  std::uint64_t h = mix64(0, mesh.vertices.size());
  for (const auto& v : mesh.vertices) {
    for (int k = 0; k < 3; ++k) {
      std::uint32_t u = 0;
      std::memcpy(&u, &v[k], sizeof u);
      h = mix64(h, u);
    }
  }
  h = mix64(h, mesh.triangles.size());
  for (const auto& t : mesh.triangles) h = mix64(h, (std::uint64_t{t[0]} << 42) ^ (std::uint64_t{t[1]} << 21) ^ t[2]);
  return h;
}

Eigen::Vector2i GroundTruth::cellOf(const Eigen::Vector2d& xy) const {
  // Clamped before the conversion (NaN or a far point would not fit an int): such points fall outside
  // the grid, which the callers treat as unreachable.
  const Eigen::Vector2d q = (xy - grid_origin_) / params_.collision_cell_m;
  auto cell = [](double v) {
    if (!std::isfinite(v)) return -1;
    return static_cast<int>(std::floor(std::clamp(v, -1.0, 1e9)));
  };
  return {cell(q.x()), cell(q.y())};
}

double GroundTruth::clearance(const Eigen::Vector2d& xy) const {
  const Eigen::Vector2i c = cellOf(xy);
  if (!xy.allFinite() || c.x() < 0 || c.y() < 0 || c.x() >= width_ || c.y() >= height_) return 0.0;
  const std::int64_t d2 = dist2_[static_cast<std::size_t>(c.y()) * width_ + c.x()];
  if (d2 < 0) return std::numeric_limits<double>::infinity();
  return std::sqrt(static_cast<double>(d2)) * params_.collision_cell_m;
}

bool GroundTruth::reachable(const Eigen::Vector2d& xy) const {
  const Eigen::Vector2i c = cellOf(xy);
  if (!xy.allFinite() || c.x() < 0 || c.y() < 0 || c.x() >= width_ || c.y() >= height_) return false;
  return reachable_[static_cast<std::size_t>(c.y()) * width_ + c.x()] != 0;
}

std::size_t GroundTruth::coveredCount(const VoxelStore& store) const {
  std::size_t n = 0;
  VoxelAccessor acc(store);
  for (const Index3& v : observable_) n += acc.occupied(v) ? 1 : 0;
  return n;
}

std::array<double, 4> GroundTruth::coverageBySide(const VoxelStore& store, const Eigen::AlignedBox3d& box,
                                                  double* total) const {
  std::array<std::size_t, 4> seen{}, covered{};
  const double res = params_.resolution_m;
  Eigen::AlignedBox3d grown(box.min() - Eigen::Vector3d::Constant(res), box.max() + Eigen::Vector3d::Constant(res));
  const Eigen::Vector2d axis = box.center().head<2>();
  VoxelAccessor acc(store);
  for (const Index3& v : observable_) {
    const Eigen::Vector3d c = (v.cast<double>() + Eigen::Vector3d::Constant(0.5)) * res;
    if (!grown.contains(c)) continue;
    const double a = std::atan2(c.y() - axis.y(), c.x() - axis.x());
    // Quadrant 0 is centred on +x, 1 on +y, 2 on -x, 3 on -y.
    const int q = static_cast<int>(std::floor((a + std::numbers::pi / 4) / (std::numbers::pi / 2)) + 4) % 4;
    ++seen[q];
    covered[q] += acc.occupied(v) ? 1 : 0;
  }
  std::array<double, 4> out{};
  std::size_t all_seen = 0, all_covered = 0;
  for (int q = 0; q < 4; ++q) {
    out[q] = seen[q] == 0 ? -1.0 : static_cast<double>(covered[q]) / static_cast<double>(seen[q]);
    all_seen += seen[q];
    all_covered += covered[q];
  }
  if (total != nullptr) *total = all_seen == 0 ? -1.0 : static_cast<double>(all_covered) / all_seen;
  return out;
}

double GroundTruth::coverage(const VoxelStore& store) const {
  if (observable_.empty()) return 0.0;
  return static_cast<double>(coveredCount(store)) / static_cast<double>(observable_.size());
}

GroundTruth::GroundTruth(const World& world, const WorldTracer& tracer, const GroundTruthParams& params,
                         bool threaded)
    : params_(params), floor_z_(world.floor_z) {
  params.validate();
  const auto t0 = std::chrono::steady_clock::now();
  const double cell = params.collision_cell_m;
  Eigen::AlignedBox2d region = world.region;
  if (region.isEmpty()) {
    const Eigen::AlignedBox3d b = world.bounds();
    if (b.isEmpty()) throw ParameterError("world '" + world.name + "' has no geometry");
    region = Eigen::AlignedBox2d(b.min().head<2>(), b.max().head<2>());
  }
  // The body grid covers the region with a margin, so clearance near its edge is exact.
  const double margin = params.pose_clearance_m + 4 * cell;
  grid_origin_ = region.min() - Eigen::Vector2d::Constant(margin);
  const Eigen::Vector2d extent = region.sizes() + Eigen::Vector2d::Constant(2 * margin);
  width_ = static_cast<int>(std::ceil(extent.x() / cell));
  height_ = static_cast<int>(std::ceil(extent.y() / cell));
  if (static_cast<double>(width_) * height_ > 2.5e8) {
    throw LimitError("world '" + world.name + "' is too large for a " + std::to_string(cell) + " m body grid");
  }

  // 1. Geometry in the band [floor + step, floor + robot height], projected and rasterised: a cell is
  // marked when its centre lies in the projected slice of a triangle or within half a cell of its edges.
  const double z_lo = world.floor_z + params.step_height_m, z_hi = world.floor_z + params.robot_height_m;
  std::vector<std::uint8_t> band(static_cast<std::size_t>(width_) * height_, 0);
  for (const auto& t : world.mesh.triangles) {
    std::vector<Eigen::Vector3d> poly = {world.mesh.vertices[t[0]].cast<double>(),
                                         world.mesh.vertices[t[1]].cast<double>(),
                                         world.mesh.vertices[t[2]].cast<double>()};
    poly = clipZ(poly, z_lo, 1.0);
    if (poly.empty()) continue;
    poly = clipZ(poly, z_hi, -1.0);
    if (poly.empty()) continue;
    std::vector<Eigen::Vector2d> p2;
    Eigen::AlignedBox2d bb;
    for (const auto& p : poly) {
      p2.emplace_back(p.head<2>());
      bb.extend(p2.back());
    }
    const Eigen::Vector2i lo = cellOf(bb.min() - Eigen::Vector2d::Constant(cell));
    const Eigen::Vector2i hi = cellOf(bb.max() + Eigen::Vector2d::Constant(cell));
    // Orientation of the projected polygon (0 when degenerate: a vertical wall projects to a segment).
    double area2 = 0;
    for (std::size_t i = 0; i < p2.size(); ++i) {
      const auto& a = p2[i];
      const auto& b = p2[(i + 1) % p2.size()];
      area2 += a.x() * b.y() - a.y() * b.x();
    }
    for (int cy = std::max(0, lo.y()); cy <= std::min(height_ - 1, hi.y()); ++cy) {
      for (int cx = std::max(0, lo.x()); cx <= std::min(width_ - 1, hi.x()); ++cx) {
        const Eigen::Vector2d c = grid_origin_ + Eigen::Vector2d((cx + 0.5) * cell, (cy + 0.5) * cell);
        bool mark = false;
        if (std::abs(area2) > 1e-12) {
          mark = true;
          for (std::size_t i = 0; i < p2.size() && mark; ++i) {
            const auto& a = p2[i];
            const auto& b = p2[(i + 1) % p2.size()];
            const double cross = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
            if ((area2 > 0 && cross < 0) || (area2 < 0 && cross > 0)) mark = false;
          }
        }
        for (std::size_t i = 0; i < p2.size() && !mark; ++i) {
          mark = segmentDistance2(c, p2[i], p2[(i + 1) % p2.size()]) <= 0.25 * cell * cell;
        }
        if (mark) band[static_cast<std::size_t>(cy) * width_ + cx] = 1;
      }
    }
  }
  dist2_ = squaredDistanceTransform(band, width_, height_, threaded);

  // 2. The free space reachable from the start (8-connected over cells with the planning clearance).
  const double r_cells2 = (params.pose_clearance_m / cell) * (params.pose_clearance_m / cell);
  auto free_cell = [&](int cx, int cy) {
    const std::size_t i = static_cast<std::size_t>(cy) * width_ + cx;
    const Eigen::Vector2d c = grid_origin_ + Eigen::Vector2d((cx + 0.5) * cell, (cy + 0.5) * cell);
    return region.contains(c) && (dist2_[i] < 0 || static_cast<double>(dist2_[i]) >= r_cells2);
  };
  reachable_.assign(band.size(), 0);
  const Eigen::Vector2i s = cellOf(world.start);
  if (s.x() < 0 || s.y() < 0 || s.x() >= width_ || s.y() >= height_ || !free_cell(s.x(), s.y())) {
    throw ParameterError("world '" + world.name + "': the start (" + std::to_string(world.start.x()) + ", " +
                         std::to_string(world.start.y()) + ") is outside the region or closer than " +
                         std::to_string(params.pose_clearance_m) + " m (the planning clearance) to an obstacle");
  }
  std::deque<Eigen::Vector2i> queue{s};
  reachable_[static_cast<std::size_t>(s.y()) * width_ + s.x()] = 1;
  while (!queue.empty()) {
    const Eigen::Vector2i c = queue.front();
    queue.pop_front();
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int nx = c.x() + dx, ny = c.y() + dy;
        if ((dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= width_ || ny >= height_) continue;
        std::uint8_t& r = reachable_[static_cast<std::size_t>(ny) * width_ + nx];
        if (r == 0 && free_cell(nx, ny)) {
          r = 1;
          queue.emplace_back(nx, ny);
        }
      }
    }
  }

  // 3. The observable surface: from sensor positions on a grid over the reachable space, rays in every
  // direction within the vertical FOV (the robot can turn to any yaw), up to the range.
  const int k = std::max(1, static_cast<int>(std::lround(params.pose_spacing_m / cell)));
  std::vector<Eigen::Vector3d> poses;
  for (int cy = k / 2; cy < height_; cy += k) {
    for (int cx = k / 2; cx < width_; cx += k) {
      if (reachable_[static_cast<std::size_t>(cy) * width_ + cx] == 0) continue;
      const Eigen::Vector2d c = grid_origin_ + Eigen::Vector2d((cx + 0.5) * cell, (cy + 0.5) * cell);
      poses.emplace_back(c.x(), c.y(), world.floor_z + params.sensor_height_m);
    }
  }
  sensor_poses_ = poses.size();
  const std::uint64_t key = mix64(params.hash(), meshHash(world.mesh)) ^ mix64(bitsOf(world.floor_z), bitsOf(world.start.x())) ^
                            mix64(bitsOf(world.start.y()), bitsOf(region.min().x()) ^ bitsOf(region.max().y()));
  std::string cache_path;
  if (!params.cache_dir.empty()) {
    char name[64];
    std::snprintf(name, sizeof name, "observable_%016llx.bin", static_cast<unsigned long long>(key));
    cache_path = (std::filesystem::path(params.cache_dir) / name).string();
    std::error_code ec;
    if (std::filesystem::is_regular_file(cache_path, ec)) {
      const std::string bytes = readFile(cache_path);
      std::uint64_t stored_key = 0, count = 0;
      if (bytes.size() >= 24 && std::memcmp(bytes.data(), kCacheMagic, 8) == 0) {
        std::memcpy(&stored_key, bytes.data() + 8, 8);
        std::memcpy(&count, bytes.data() + 16, 8);
        if (stored_key == key && count <= (bytes.size() - 24) / 12 && bytes.size() == 24 + count * 12) {
          observable_.resize(count);
          for (std::uint64_t i = 0; i < count; ++i) {
            std::int32_t v[3];
            std::memcpy(v, bytes.data() + 24 + i * 12, 12);
            observable_[i] = Index3(v[0], v[1], v[2]);
          }
          from_cache_ = true;
        }
      }
    }
  }
  if (!from_cache_) {
    const int n_az = static_cast<int>(std::ceil(2 * std::numbers::pi / params.ray_step_rad));
    const int n_el = static_cast<int>(std::floor(params.fov_v_rad / params.ray_step_rad)) + 1;
    std::vector<Eigen::Vector3d> dirs;
    dirs.reserve(static_cast<std::size_t>(n_az) * n_el);
    for (int e = 0; e < n_el; ++e) {
      const double el = -params.fov_v_rad / 2 + (n_el > 1 ? e * params.fov_v_rad / (n_el - 1) : params.fov_v_rad / 2);
      for (int a = 0; a < n_az; ++a) {
        const double az = a * 2 * std::numbers::pi / n_az;
        dirs.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      }
    }
    const double res = params.resolution_m;
    auto cast_pose = [&](std::size_t pi, std::vector<Index3>& out) {
      const Eigen::Vector3d& o = poses[pi];
      for (const auto& d : dirs) {
        const double t = tracer.cast(o, d, params.sensor_range_m);
        if (!std::isfinite(t)) continue;
        const Eigen::Vector3d p = o + d * (t + 1e-4);
        out.emplace_back(static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
                         static_cast<int>(std::floor(p.z() / res)));
      }
      // Keep the per-thread lists short: one pose hits each voxel many times.
      std::sort(out.begin(), out.end(), lexLess);
      out.erase(std::unique(out.begin(), out.end()), out.end());
    };
    std::vector<std::vector<Index3>> per_pose(poses.size());
    if (threaded) {
      parallelFor(tbb::blocked_range<std::size_t>(0, poses.size(), 1),
                  [&](const tbb::blocked_range<std::size_t>& r) {
                    for (std::size_t i = r.begin(); i != r.end(); ++i) cast_pose(i, per_pose[i]);
                  });
    } else {
      for (std::size_t i = 0; i < poses.size(); ++i) cast_pose(i, per_pose[i]);
    }
    for (auto& v : per_pose) {
      observable_.insert(observable_.end(), v.begin(), v.end());
      std::vector<Index3>().swap(v);
    }
    std::sort(observable_.begin(), observable_.end(), lexLess);
    observable_.erase(std::unique(observable_.begin(), observable_.end()), observable_.end());
    if (!cache_path.empty()) {
      std::string bytes(24 + observable_.size() * 12, '\0');
      std::memcpy(bytes.data(), kCacheMagic, 8);
      const std::uint64_t count = observable_.size();
      std::memcpy(bytes.data() + 8, &key, 8);
      std::memcpy(bytes.data() + 16, &count, 8);
      for (std::size_t i = 0; i < observable_.size(); ++i) {
        const std::int32_t v[3] = {observable_[i].x(), observable_[i].y(), observable_[i].z()};
        std::memcpy(bytes.data() + 24 + i * 12, v, 12);
      }
      std::error_code ec;
      std::filesystem::create_directories(params.cache_dir, ec);
      writeFileAtomic(cache_path, bytes);
    }
  }
  compute_ms_ = msSince(t0);
}

}  // namespace surfront
