#include <surfront/sim/world.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include <surfront/core/error.h>

namespace surfront {

void TriangleMesh::append(const TriangleMesh& other, const Eigen::Isometry3d& pose, const Eigen::Vector3d& scale) {
  const auto base = static_cast<std::uint32_t>(vertices.size());
  vertices.reserve(vertices.size() + other.vertices.size());
  for (const Eigen::Vector3f& v : other.vertices) {
    vertices.push_back((pose * (v.cast<double>().cwiseProduct(scale))).cast<float>());
  }
  // A mirroring scale turns the triangles inside out; swapping two corners keeps them outward.
  const bool mirrored = scale.x() * scale.y() * scale.z() < 0.0;
  triangles.reserve(triangles.size() + other.triangles.size());
  for (const auto& t : other.triangles) {
    if (mirrored) {
      triangles.push_back({base + t[0], base + t[2], base + t[1]});
    } else {
      triangles.push_back({base + t[0], base + t[1], base + t[2]});
    }
  }
}

Eigen::AlignedBox3d TriangleMesh::bounds() const {
  Eigen::AlignedBox3d b;  // empty
  for (const auto& t : triangles) {
    for (const std::uint32_t i : t) b.extend(vertices[i].cast<double>());
  }
  return b;
}

// ---- primitives ------------------------------------------------------------------------------------

namespace {

void requirePositive(double v, const char* what) {
  if (!(v > 0.0) || !std::isfinite(v)) {
    throw ParameterError(std::string(what) + " must be a positive finite number (got " + std::to_string(v) + ")");
  }
}

void requireAtLeast(int v, int min, const char* what) {
  if (v < min) {
    throw ParameterError(std::string(what) + " must be at least " + std::to_string(min) + " (got " +
                         std::to_string(v) + ")");
  }
}

Eigen::Vector3f vec(double x, double y, double z) {
  return Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
}

// Side wall between two rings of n vertices starting at `lower` and `upper`, ordered counter-clockwise
// seen from +z: quads (lower_i, lower_i+1, upper_i+1, upper_i) face away from the axis.
void ringBand(TriangleMesh& m, std::uint32_t lower, std::uint32_t upper, int n) {
  for (int i = 0; i < n; ++i) {
    const auto a = static_cast<std::uint32_t>(i), b = static_cast<std::uint32_t>((i + 1) % n);
    m.triangles.push_back({lower + a, lower + b, upper + b});
    m.triangles.push_back({lower + a, upper + b, upper + a});
  }
}

// Fan from `centre` to a counter-clockwise ring: facing +z (`up`) or -z.
void ringFan(TriangleMesh& m, std::uint32_t centre, std::uint32_t ring, int n, bool up) {
  for (int i = 0; i < n; ++i) {
    const auto a = static_cast<std::uint32_t>(i), b = static_cast<std::uint32_t>((i + 1) % n);
    if (up) {
      m.triangles.push_back({centre, ring + a, ring + b});
    } else {
      m.triangles.push_back({centre, ring + b, ring + a});
    }
  }
}

void addRing(TriangleMesh& m, double radius, double z, int n) {
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * std::numbers::pi * i / n;
    m.vertices.push_back(vec(radius * std::cos(a), radius * std::sin(a), z));
  }
}

}  // namespace

TriangleMesh makeBoxMesh(const Eigen::Vector3d& size) {
  requirePositive(size.x(), "box size x");
  requirePositive(size.y(), "box size y");
  requirePositive(size.z(), "box size z");
  TriangleMesh m;
  const Eigen::Vector3d h = size / 2.0;
  for (int i = 0; i < 8; ++i) {  // corner i has +x when bit 0 is set, +y for bit 1, +z for bit 2
    m.vertices.push_back(vec((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z()));
  }
  m.triangles = {{0, 2, 1}, {1, 2, 3},   // -z
                 {4, 5, 6}, {5, 7, 6},   // +z
                 {0, 1, 5}, {0, 5, 4},   // -y
                 {2, 7, 3}, {2, 6, 7},   // +y
                 {0, 4, 6}, {0, 6, 2},   // -x
                 {1, 3, 7}, {1, 7, 5}};  // +x
  return m;
}

TriangleMesh makeCylinderMesh(double radius, double length, int segments) {
  requirePositive(radius, "cylinder radius");
  requirePositive(length, "cylinder length");
  requireAtLeast(segments, 3, "cylinder segments");
  TriangleMesh m;
  const auto n = static_cast<std::uint32_t>(segments);
  addRing(m, radius, -length / 2.0, segments);  // 0 .. n-1
  addRing(m, radius, length / 2.0, segments);   // n .. 2n-1
  m.vertices.push_back(vec(0, 0, -length / 2.0));
  m.vertices.push_back(vec(0, 0, length / 2.0));
  ringBand(m, 0, n, segments);
  ringFan(m, 2 * n, 0, segments, false);
  ringFan(m, 2 * n + 1, n, segments, true);
  return m;
}

TriangleMesh makeSphereMesh(double radius, int rings, int segments) {
  requirePositive(radius, "sphere radius");
  requireAtLeast(rings, 2, "sphere rings");
  requireAtLeast(segments, 3, "sphere segments");
  TriangleMesh m;
  m.vertices.push_back(vec(0, 0, radius));   // 0: north pole
  m.vertices.push_back(vec(0, 0, -radius));  // 1: south pole
  for (int k = 1; k < rings; ++k) {          // ring k at polar angle pi k / rings from +z
    const double polar = std::numbers::pi * k / rings;
    addRing(m, radius * std::sin(polar), radius * std::cos(polar), segments);
  }
  const auto n = static_cast<std::uint32_t>(segments);
  auto ring = [n](int k) { return 2 + static_cast<std::uint32_t>(k - 1) * n; };
  ringFan(m, 0, ring(1), segments, true);
  for (int k = 1; k + 1 < rings; ++k) ringBand(m, ring(k + 1), ring(k), segments);
  ringFan(m, 1, ring(rings - 1), segments, false);
  return m;
}

TriangleMesh makeConeMesh(double radius, double height, int segments) {
  requirePositive(radius, "cone radius");
  requirePositive(height, "cone height");
  requireAtLeast(segments, 3, "cone segments");
  TriangleMesh m;
  const auto n = static_cast<std::uint32_t>(segments);
  m.vertices.push_back(vec(0, 0, 0));  // 0: base centre
  addRing(m, radius, 0.0, segments);   // 1 .. n
  m.vertices.push_back(vec(0, 0, height));
  ringFan(m, 0, 1, segments, false);
  for (std::uint32_t i = 0; i < n; ++i) m.triangles.push_back({1 + i, 1 + (i + 1) % n, n + 1});
  return m;
}

// ---- clearance -------------------------------------------------------------------------------------

bool hasClearance(const TriangleMesh& mesh, const Eigen::Vector2d& xy, double radius_m, double z_lo, double z_hi) {
  const double r2 = radius_m * radius_m;
  // Clipping a triangle to the band z_lo <= z <= z_hi leaves a convex polygon of at most 5 corners.
  std::array<Eigen::Vector3d, 8> poly, next;
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
                          c = mesh.vertices[t[2]].cast<double>();
    if (std::max({a.z(), b.z(), c.z()}) < z_lo || std::min({a.z(), b.z(), c.z()}) > z_hi) continue;
    if (std::max({a.x(), b.x(), c.x()}) < xy.x() - radius_m || std::min({a.x(), b.x(), c.x()}) > xy.x() + radius_m ||
        std::max({a.y(), b.y(), c.y()}) < xy.y() - radius_m || std::min({a.y(), b.y(), c.y()}) > xy.y() + radius_m) {
      continue;
    }
    int count = 3;
    poly[0] = a, poly[1] = b, poly[2] = c;
    auto clip = [&](double level, double sign) {  // keeps sign * (z - level) <= 0
      int out = 0;
      for (int i = 0; i < count; ++i) {
        const Eigen::Vector3d& p = poly[i];
        const Eigen::Vector3d& q = poly[(i + 1) % count];
        const double dp = sign * (p.z() - level), dq = sign * (q.z() - level);
        if (dp <= 0.0) next[out++] = p;
        if ((dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0)) next[out++] = p + (q - p) * (dp / (dp - dq));
      }
      count = out;
      std::copy_n(next.begin(), out, poly.begin());
    };
    clip(z_hi, 1.0);
    if (count > 0) clip(z_lo, -1.0);
    if (count == 0) continue;
    // The disc touches the shadow when the centre is inside it or near one of its edges.
    bool inside = count >= 3;
    double orientation = 0.0;
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector2d p = poly[i].head<2>(), q = poly[(i + 1) % count].head<2>();
      const Eigen::Vector2d e = q - p, w = xy - p;
      const double len2 = e.squaredNorm();
      const double s = len2 > 0.0 ? std::clamp(w.dot(e) / len2, 0.0, 1.0) : 0.0;
      if ((w - s * e).squaredNorm() < r2) return false;
      const double cross = e.x() * w.y() - e.y() * w.x();
      if (cross != 0.0) {
        if (orientation == 0.0) orientation = cross;
        if (cross * orientation < 0.0) inside = false;
      }
    }
    if (inside && orientation != 0.0) return false;
  }
  return true;
}

// ---- built-in worlds -------------------------------------------------------------------------------

namespace {

// Axis-aligned furniture and walls are all boxes given by corners: the layouts below read as plans.
class Builder {
 public:
  void box(double x0, double y0, double z0, double x1, double y1, double z1) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = Eigen::Vector3d((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2);
    mesh.append(makeBoxMesh(Eigen::Vector3d(x1 - x0, y1 - y0, z1 - z0)), pose);
  }
  // A slab under the footprint whose top is the floor surface z = 0.
  void floor(double x0, double y0, double x1, double y1) { box(x0, y0, -0.05, x1, y1, 0.0); }
  // The four outer walls of thickness `t` inside the footprint.
  void outerWalls(double x0, double y0, double x1, double y1, double height, double t) {
    box(x0, y0, 0, x1, y0 + t, height);
    box(x0, y1 - t, 0, x1, y1, height);
    box(x0, y0 + t, 0, x0 + t, y1 - t, height);
    box(x1 - t, y0 + t, 0, x1, y1 - t, height);
  }
  // A wall along x over [x0, x1] x [y0, y1] with door openings (centre x, full width); a lintel closes
  // each opening above 2.1 m.
  void wallAlongX(double x0, double x1, double y0, double y1, double height, const std::vector<double>& doors,
                  double door_width) {
    double x = x0;
    for (const double c : doors) {
      box(x, y0, 0, c - door_width / 2, y1, height);
      if (height > 2.1) box(c - door_width / 2, y0, 2.1, c + door_width / 2, y1, height);
      x = c + door_width / 2;
    }
    box(x, y0, 0, x1, y1, height);
  }
  // A table: a top of thickness 0.04 m whose upper surface is at `top_z`, on four 0.05 m legs.
  void table(double x0, double y0, double x1, double y1, double top_z, double top_thickness = 0.04) {
    const double leg = 0.05, inset = 0.03, under = top_z - top_thickness;
    box(x0, y0, under, x1, y1, top_z);
    for (const double lx : {x0 + inset, x1 - inset - leg}) {
      for (const double ly : {y0 + inset, y1 - inset - leg}) box(lx, ly, 0, lx + leg, ly + leg, under);
    }
  }
  void add(const TriangleMesh& m, const Eigen::Vector3d& at) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = at;
    mesh.append(m, pose);
  }

  TriangleMesh mesh;
};

World finish(std::string name, Builder&& b, double x0, double y0, double x1, double y1, Eigen::Vector2d start,
             double yaw) {
  World w;
  w.name = std::move(name);
  w.mesh = std::move(b.mesh);
  w.floor_z = 0.0;
  w.start = start;
  w.start_yaw = yaw;
  w.region = Eigen::AlignedBox2d(Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y1));
  return w;
}

}  // namespace

// Plan (x east, y north, metres): corridor y 3.1-4.9 along the whole length; three rooms south of it
// (x 0.1-5.3, 5.4-10.6, 10.7-15.9), two north (x 0.1-7.95, 8.05-15.9), each with one 1.2 m door onto the
// corridor. A 0.3 m robot keeping 0.1 m margin needs 0.8 m: every door and the gaps around the
// furniture near the doors leave more.
World makeOfficeWorld() {
  Builder b;
  const double H = 2.5, t = 0.1, door = 1.2;
  b.floor(0, 0, 16, 8);
  b.outerWalls(0, 0, 16, 8, H, t);
  b.wallAlongX(0.1, 15.9, 3.0, 3.1, H, {2.7, 8.0, 13.3}, door);  // south side of the corridor
  b.wallAlongX(0.1, 15.9, 4.9, 5.0, H, {4.0, 12.0}, door);       // north side
  b.box(5.3, 0.1, 0, 5.4, 3.0, H);                               // partitions between rooms
  b.box(10.6, 0.1, 0, 10.7, 3.0, H);
  b.box(7.95, 5.0, 0, 8.05, 7.9, H);

  const double desk_z = 0.75;
  // South-west room: two desks along the outer wall, a bookshelf on the west wall.
  b.table(1.0, 0.2, 2.2, 0.8, desk_z);
  b.table(3.2, 0.2, 4.4, 0.8, desk_z);
  b.box(0.1, 0.6, 0, 0.5, 2.4, 1.8);
  // South-middle room: a desk in the middle, a shelf on the east wall, a cabinet in the corner.
  b.table(7.4, 0.9, 8.6, 1.5, desk_z);
  b.box(10.2, 0.4, 0, 10.6, 2.4, 2.0);
  b.box(5.5, 0.2, 0, 6.3, 0.7, 1.0);
  // South-east room: two desks pushed together in the corner, a shelf along the outer wall.
  b.table(14.0, 0.2, 15.2, 0.8, desk_z);
  b.table(14.0, 0.8, 15.2, 1.4, desk_z);
  b.box(11.0, 0.1, 0, 13.0, 0.5, 2.0);
  // North-west room: desks along the outer wall, one in the open, a shelf and a cabinet.
  b.table(1.0, 7.2, 2.2, 7.8, desk_z);
  b.table(2.6, 7.2, 3.8, 7.8, desk_z);
  b.table(5.0, 6.0, 6.2, 6.6, desk_z);
  b.box(0.1, 5.4, 0, 0.5, 7.2, 1.8);
  b.box(6.8, 7.3, 0, 7.6, 7.8, 1.1);
  // North-east room: two desks, shelves on the partition and the east wall.
  b.table(11.4, 6.4, 12.6, 7.0, desk_z);
  b.table(13.8, 7.2, 15.0, 7.8, desk_z);
  b.box(15.5, 5.2, 0, 15.9, 7.0, 2.0);
  b.box(8.05, 5.5, 0, 8.45, 7.5, 1.8);
  // A cabinet closes the east end of the corridor.
  b.box(15.5, 3.4, 0, 15.9, 4.6, 1.2);
  return finish("office", std::move(b), 0, 0, 16, 8, Eigen::Vector2d(1.0, 4.0), 0.0);
}

// One open hall, 12 x 15 m. Table A carries the construction cone of the paper's Fig. 8: its base disc
// (0.3 m radius) stands on the 0.8 m top, inside the 0.8 m wide top.
World makeWorkshopWorld() {
  Builder b;
  const double H = 2.5, t = 0.1, table_z = 0.8;
  b.floor(0, 0, 12, 15);
  b.outerWalls(0, 0, 12, 15, H, t);
  b.table(2.2, 3.6, 3.8, 4.4, table_z, 0.05);  // table A, centre (3.0, 4.0)
  b.add(makeConeMesh(0.3, 0.7), Eigen::Vector3d(3.0, 4.0, table_z));
  b.table(7.7, 3.6, 9.3, 4.4, table_z, 0.05);    // table B
  b.table(2.6, 9.7, 3.4, 11.3, table_z, 0.05);   // table C, long side along y
  // Workbench on the east wall: a thick top at 0.9 m and a shelf board near the floor.
  b.table(11.2, 6.0, 11.9, 8.0, 0.9, 0.06);
  b.box(11.25, 6.05, 0.20, 11.85, 7.95, 0.23);
  // Crates, one stacked on another, and a low box.
  b.box(9.2, 10.7, 0, 9.8, 11.3, 0.6);
  b.box(9.25, 10.75, 0.6, 9.75, 11.25, 1.1);
  b.box(10.1, 11.8, 0, 10.9, 12.4, 0.5);
  b.box(6.5, 12.5, 0, 7.1, 13.3, 0.4);
  // A tall shelf on the north wall and a round pillar in the hall.
  b.box(2.0, 14.5, 0, 5.0, 14.9, 2.0);
  b.add(makeCylinderMesh(0.2, H), Eigen::Vector3d(6.0, 7.5, H / 2));
  World w = finish("workshop", std::move(b), 0, 0, 12, 15, Eigen::Vector2d(6.0, 1.5), std::numbers::pi / 2);
  w.landmarks.push_back({"cone", Eigen::AlignedBox3d(Eigen::Vector3d(2.7, 3.7, table_z),
                                                     Eigen::Vector3d(3.3, 4.3, table_z + 0.7))});
  return w;
}

World makeTinyWorld() {
  Builder b;
  b.floor(0, 0, 4, 3);
  b.outerWalls(0, 0, 4, 3, 2.0, 0.1);
  b.box(2.3, 1.3, 0, 2.9, 1.9, 0.8);
  return finish("tiny", std::move(b), 0, 0, 4, 3, Eigen::Vector2d(0.8, 0.8), 0.0);
}

const std::vector<std::string>& builtinWorldNames() {
  static const std::vector<std::string> names = {"office", "workshop", "tiny"};
  return names;
}

World builtinWorld(const std::string& name) {
  if (name == "office") return makeOfficeWorld();
  if (name == "workshop") return makeWorkshopWorld();
  if (name == "tiny") return makeTinyWorld();
  std::string valid;
  for (const std::string& n : builtinWorldNames()) valid += (valid.empty() ? "" : ", ") + n;
  throw ParameterError("unknown world '" + name + "' (built-in worlds: " + valid + ")");
}

}  // namespace surfront
