#include <surfront/io/scan_graph.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <unordered_set>

#include <octomap/octomap_types.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>

namespace surfront {
namespace {

constexpr std::size_t kVectorBytes = 4 + 3 * 8;                    // Vector3::writeBinary
constexpr std::size_t kPoseBytes = kVectorBytes + 4 + 4 * 8;       // + Quaternion::writeBinary
constexpr std::size_t kEdgeBytes = 4 + 4 + kPoseBytes + 8;         // ids, constraint, weight

// Reads the graph's fields front to back, naming the offset of what is wrong.
class Cursor {
 public:
  Cursor(std::string_view bytes, const std::string& path) : bytes_(bytes), path_(path) {}

  [[nodiscard]] std::size_t offset() const { return at_; }
  [[nodiscard]] std::size_t left() const { return bytes_.size() - at_; }

  [[noreturn]] void fail(const std::string& what) const {
    throw IoError(path_, "not a valid OctoMap scan graph: " + what + " (byte " + std::to_string(at_) + ")");
  }
  void need(std::size_t n, const std::string& what) const {
    if (left() < n) fail("truncated in " + what);
  }
  std::uint32_t u32(const std::string& what) {
    need(4, what);
    std::uint32_t v = 0;
    std::memcpy(&v, bytes_.data() + at_, 4);
    at_ += 4;
    return v;
  }
  double f64() {
    double v = 0;
    std::memcpy(&v, bytes_.data() + at_, 8);
    at_ += 8;
    return v;
  }
  // A Vector3 as OctoMap's Vector3::readBinary reads it: an int32 it skips, then each coordinate a
  // float64 narrowed to float, which must be finite here.
  octomap::point3d vector(const std::string& what) {
    need(kVectorBytes, what);
    at_ += 4;
    octomap::point3d v;
    for (unsigned i = 0; i < 3; ++i) {
      v(i) = static_cast<float>(f64());
      if (!std::isfinite(v(i))) fail(what + " has a coordinate that is not finite");
    }
    return v;
  }
  // A Pose6D as Pose6D::readBinary reads it: the translation, then the quaternion (w, x, y, z) read
  // as a Vector3 is; the rotation must be a unit quaternion within 1e-2.
  octomap::pose6d pose(const std::string& what) {
    need(kPoseBytes, what);
    const octomap::point3d t = vector(what + "'s translation");
    at_ += 4;
    octomath::Quaternion q;
    double norm2 = 0.0;
    for (unsigned i = 0; i < 4; ++i) {
      q(i) = static_cast<float>(f64());
      if (!std::isfinite(q(i))) fail(what + "'s rotation is not finite");
      norm2 += static_cast<double>(q(i)) * q(i);
    }
    if (std::abs(std::sqrt(norm2) - 1.0) > 1e-2) fail(what + "'s rotation is not a unit quaternion");
    return octomap::pose6d(t, q);
  }

 private:
  std::string_view bytes_;
  const std::string& path_;
  std::size_t at_ = 0;
};

}  // namespace

std::vector<GraphScan> parseScanGraph(std::string_view bytes, const std::string& path, ScanGraphInfo* info) {
  Cursor c(bytes, path);
  ScanGraphInfo counts;
  if (bytes.empty()) c.fail("the file is empty");
  counts.nodes = c.u32("the node count");
  // Each node takes at least a point count, one point, a pose and an id.
  if (counts.nodes > c.left() / (4 + kVectorBytes + kPoseBytes + 4)) {
    c.fail("the node count " + std::to_string(counts.nodes) + " is more than the file can hold");
  }
  if (counts.nodes == 0) c.fail("the graph has no scans");
  std::vector<GraphScan> scans(counts.nodes);
  std::unordered_set<std::uint32_t> ids;
  for (std::size_t n = 0; n < counts.nodes; ++n) {
    const std::string node = "scan " + std::to_string(n);
    const std::uint32_t points = c.u32(node + "'s point count");
    if (points == 0) c.fail(node + " has no points");
    if (points > c.left() / kVectorBytes) {
      c.fail(node + "'s point count " + std::to_string(points) + " is more than the file holds");
    }
    GraphScan& s = scans[n];
    s.cloud.reserve(points);
    for (std::uint32_t p = 0; p < points; ++p) s.cloud.push_back(c.vector(node + "'s point " + std::to_string(p)));
    counts.points += points;
    const octomap::pose6d frame_origin = c.pose(node + "'s pose");
    s.id = c.u32(node + "'s id");
    ids.insert(s.id);
    // graph2tree's transform, step for step (its float rounding included).
    const octomap::point3d sensor_origin = frame_origin.inv().transform(frame_origin.trans());
    s.cloud.transform(frame_origin);
    s.origin = frame_origin.transform(sensor_origin);
  }
  counts.edges = c.u32("the edge count");
  if (counts.edges > c.left() / kEdgeBytes) {
    c.fail("the edge count " + std::to_string(counts.edges) + " is more than the file holds");
  }
  for (std::size_t e = 0; e < counts.edges; ++e) {
    const std::string edge = "edge " + std::to_string(e);
    for (const char* end : {"first", "second"}) {
      const std::uint32_t id = c.u32(edge);
      if (ids.count(id) == 0) c.fail(edge + "'s " + end + " node id " + std::to_string(id) + " is not a scan's");
    }
    (void)c.pose(edge + "'s constraint");
    c.need(8, edge + "'s weight");
    (void)c.f64();
  }
  if (c.left() != 0) c.fail(std::to_string(c.left()) + " bytes follow the last edge");
  if (info != nullptr) *info = counts;
  return scans;
}

std::vector<GraphScan> readScanGraph(const std::string& path, ScanGraphInfo* info) {
  return parseScanGraph(readFile(path), path, info);
}

namespace {

void put(std::string& out, const void* p, std::size_t n) { out.append(static_cast<const char*>(p), n); }
void putU32(std::string& out, std::uint32_t v) { put(out, &v, 4); }
// Vector3::writeBinary and Quaternion::writeBinary: the element count as an int32, then each element
// widened to float64.
template <int N, class V>
void putVector(std::string& out, const V& v) {
  const int n = N;
  put(out, &n, 4);
  for (int i = 0; i < N; ++i) {
    const double x = v(static_cast<unsigned>(i));
    put(out, &x, 8);
  }
}
void putPose(std::string& out, const octomap::pose6d& p) {
  putVector<3>(out, p.trans());
  putVector<4>(out, p.rot());
}

}  // namespace

std::string encodeScanGraph(const std::vector<SensorScan>& scans) {
  std::string out;
  std::size_t points = 0;
  for (const SensorScan& s : scans) points += s.cloud.size();
  out.reserve(8 + points * kVectorBytes + scans.size() * (8 + kPoseBytes + kEdgeBytes));
  putU32(out, static_cast<std::uint32_t>(scans.size()));
  for (std::size_t n = 0; n < scans.size(); ++n) {
    putU32(out, static_cast<std::uint32_t>(scans[n].cloud.size()));
    for (const octomap::point3d& p : scans[n].cloud) putVector<3>(out, p);
    putPose(out, scans[n].pose);
    putU32(out, static_cast<std::uint32_t>(n));
  }
  putU32(out, scans.empty() ? 0U : static_cast<std::uint32_t>(scans.size() - 1));
  for (std::size_t n = 1; n < scans.size(); ++n) {
    putU32(out, static_cast<std::uint32_t>(n - 1));
    putU32(out, static_cast<std::uint32_t>(n));
    putPose(out, scans[n - 1].pose.inv() * scans[n].pose);
    const double weight = 1.0;
    put(out, &weight, 8);
  }
  return out;
}

void writeScanGraph(const std::vector<SensorScan>& scans, const std::string& path) {
  writeFileAtomic(path, encodeScanGraph(scans));
}

}  // namespace surfront
