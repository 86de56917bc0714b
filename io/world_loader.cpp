#include <surfront/io/world_loader.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <tinyxml2.h>

#include <surfront/core/error.h>

namespace surfront {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string extensionOf(const std::string& path) { return lower(fs::path(path).extension().string()); }

std::string trim(const char* text) {
  if (text == nullptr) return {};
  std::string s(text);
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  const auto last = s.find_last_not_of(" \t\r\n");
  return s.substr(first, last - first + 1);
}

bool isFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

bool isDirectory(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

}  // namespace

// ---- mesh files ------------------------------------------------------------------------------------

TriangleMesh loadMesh(const std::string& path) {
  if (!isFile(path)) throw IoError(path, "file not found");
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(
      path, aiProcess_Triangulate | aiProcess_SortByPType | aiProcess_JoinIdenticalVertices |
                aiProcess_ValidateDataStructure);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    throw IoError(path, std::string("cannot read mesh: ") + importer.GetErrorString());
  }
  // Assimp turns every COLLADA scene into +y up (after its <unit> scale, both on the root node);
  // Gazebo keeps +z up, so turn y back into z: (x, y, z) -> (x, -z, y).
  Eigen::Matrix4d root = Eigen::Matrix4d::Identity();
  if (extensionOf(path) == ".dae") {
    root.topLeftCorner<3, 3>() << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  }

  TriangleMesh out;
  struct Item {
    const aiNode* node;
    Eigen::Matrix4d transform;
  };
  std::vector<Item> stack{{scene->mRootNode, root}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    const aiMatrix4x4& a = item.node->mTransformation;
    Eigen::Matrix4d local;
    local << a.a1, a.a2, a.a3, a.a4, a.b1, a.b2, a.b3, a.b4, a.c1, a.c2, a.c3, a.c4, a.d1, a.d2, a.d3, a.d4;
    const Eigen::Matrix4d t = item.transform * local;
    const bool mirrored = t.topLeftCorner<3, 3>().determinant() < 0.0;
    for (unsigned i = 0; i < item.node->mNumMeshes; ++i) {
      if (item.node->mMeshes[i] >= scene->mNumMeshes) continue;
      const aiMesh* m = scene->mMeshes[item.node->mMeshes[i]];
      const auto base = static_cast<std::uint32_t>(out.vertices.size());
      for (unsigned v = 0; v < m->mNumVertices; ++v) {
        const aiVector3D& p = m->mVertices[v];
        const Eigen::Vector4d q = t * Eigen::Vector4d(p.x, p.y, p.z, 1.0);
        out.vertices.push_back(q.head<3>().cast<float>());
      }
      for (unsigned f = 0; f < m->mNumFaces; ++f) {
        const aiFace& face = m->mFaces[f];
        if (face.mNumIndices != 3) continue;
        const unsigned* ix = face.mIndices;
        if (ix[0] >= m->mNumVertices || ix[1] >= m->mNumVertices || ix[2] >= m->mNumVertices) continue;
        if (mirrored) {
          out.triangles.push_back({base + ix[0], base + ix[2], base + ix[1]});
        } else {
          out.triangles.push_back({base + ix[0], base + ix[1], base + ix[2]});
        }
      }
    }
    for (unsigned c = 0; c < item.node->mNumChildren; ++c) stack.push_back({item.node->mChildren[c], t});
  }
  if (out.empty()) throw IoError(path, "mesh has no triangles (only points, lines or no geometry)");
  for (const Eigen::Vector3f& v : out.vertices) {
    if (!v.allFinite()) throw IoError(path, "mesh has a vertex that is not a finite number");
  }
  return out;
}

// ---- world defaults --------------------------------------------------------------------------------

namespace {

// Highest large horizontal surface in the lowest 0.5 m: the top of a floor slab, or the floor plane.
std::optional<double> estimateFloorZ(const TriangleMesh& mesh, const Eigen::AlignedBox3d& bounds) {
  const double z0 = bounds.min().z();
  constexpr double kBand = 0.5, kBin = 0.01;
  const Eigen::Vector3d ext = bounds.sizes();
  const double footprint = ext.x() * ext.y();
  std::vector<double> area(static_cast<std::size_t>(kBand / kBin) + 1, 0.0), area_z(area.size(), 0.0);
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
                          c = mesh.vertices[t[2]].cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    if (len <= 0.0 || std::abs(n.z()) < 0.999 * len) continue;
    const double z = (a.z() + b.z() + c.z()) / 3.0;
    if (z - z0 > kBand) continue;
    const auto bin = static_cast<std::size_t>(std::lround((z - z0) / kBin));
    area[bin] += len / 2.0;
    area_z[bin] += len / 2.0 * z;
  }
  for (std::size_t i = area.size(); i-- > 0;) {
    if (footprint > 0.0 && area[i] >= 0.25 * footprint) return area_z[i] / area[i];
  }
  return std::nullopt;
}

// Whether `p` is inside a closed solid: the first surface straight above it faces up, so it is seen
// from inside. hasClearance sees surfaces only, and misses a point deep inside a tall, wide solid.
bool insideSolid(const TriangleMesh& mesh, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  bool inside = false;
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
                          c = mesh.vertices[t[2]].cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.z() == 0.0) continue;
    // p's vertical projection inside the triangle's shadow (all edge cross products of one sign), then
    // the height of the triangle's plane there.
    auto cross = [&](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
      return (u.x() - p.x()) * (v.y() - p.y()) - (u.y() - p.y()) * (v.x() - p.x());
    };
    const double w0 = cross(b, c), w1 = cross(c, a), w2 = cross(a, b);
    if (!((w0 >= 0 && w1 >= 0 && w2 >= 0) || (w0 <= 0 && w1 <= 0 && w2 <= 0))) continue;
    const double z = a.z() - (n.x() * (p.x() - a.x()) + n.y() * (p.y() - a.y())) / n.z();
    if (z > p.z() && z < best) {
      best = z;
      inside = n.z() > 0.0;
    }
  }
  return inside;
}

// Region, floor and start defaults shared by mesh and SDF worlds.
void finishWorld(World& w, const Eigen::AlignedBox3d& region_bounds, const WorldLoadOptions& options) {
  const Eigen::AlignedBox3d bounds = w.mesh.bounds();
  w.region = Eigen::AlignedBox2d(region_bounds.min().head<2>(), region_bounds.max().head<2>());
  const std::optional<double> found = estimateFloorZ(w.mesh, bounds);
  w.has_floor = found.has_value();
  w.floor_z = options.floor_z ? *options.floor_z : found.value_or(bounds.min().z());
  if (options.add_floor && !w.has_floor) {
    // A slab 0.02 m thick with its top at floor_z, over the geometry's footprint grown by 1 m.
    const Eigen::Vector2d lo = bounds.min().head<2>() - Eigen::Vector2d::Ones(), hi = bounds.max().head<2>() + Eigen::Vector2d::Ones();
    Eigen::Isometry3d at = Eigen::Isometry3d::Identity();
    at.translation() << 0.5 * (lo + hi), w.floor_z - 0.01;
    w.mesh.append(makeBoxMesh(Eigen::Vector3d(hi.x() - lo.x(), hi.y() - lo.y(), 0.02)), at);
    w.has_floor = true;
  }
  if (options.start) {
    w.start = Eigen::Vector2d(options.start->x, options.start->y);
    w.start_yaw = options.start->yaw;
    return;
  }
  const Eigen::Vector2d centre = w.region.center();
  w.start = centre;
  w.start_yaw = 0.0;
  // Triangles in the robot's height band only, so the search below stays cheap on large worlds.
  const double z_lo = w.floor_z + 0.05, z_hi = w.floor_z + 1.5;
  TriangleMesh band;
  band.vertices = w.mesh.vertices;
  for (const auto& t : w.mesh.triangles) {
    const float za = w.mesh.vertices[t[0]].z(), zb = w.mesh.vertices[t[1]].z(), zc = w.mesh.vertices[t[2]].z();
    if (std::max({za, zb, zc}) >= z_lo && std::min({za, zb, zc}) <= z_hi) band.triangles.push_back(t);
  }
  constexpr double kStep = 0.1, kClearance = 0.4;
  const Eigen::Vector2d size = w.region.sizes();
  const int nx = static_cast<int>(size.x() / kStep), ny = static_cast<int>(size.y() / kStep);
  if (nx <= 0 || ny <= 0 || static_cast<double>(nx) * ny > 4e6) return;
  struct Candidate {
    double d2;
    int i, j;
  };
  std::vector<Candidate> candidates;
  candidates.reserve(static_cast<std::size_t>(nx + 1) * (ny + 1));
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const Eigen::Vector2d p = w.region.min() + Eigen::Vector2d(i * kStep, j * kStep);
      candidates.push_back({(p - centre).squaredNorm(), i, j});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    return a.d2 != b.d2 ? a.d2 < b.d2 : (a.j != b.j ? a.j < b.j : a.i < b.i);
  });
  for (const Candidate& c : candidates) {
    const Eigen::Vector2d p = w.region.min() + Eigen::Vector2d(c.i * kStep, c.j * kStep);
    if (hasClearance(band, p, kClearance, z_lo, z_hi) &&
        !insideSolid(w.mesh, Eigen::Vector3d(p.x(), p.y(), z_lo))) {
      w.start = p;
      return;
    }
  }
}

// ---- SDF -------------------------------------------------------------------------------------------

constexpr int kMaxNesting = 32;
constexpr double kMaxCoordinate = 1e6;  // metres; anything larger is a broken file, not a world

using tinyxml2::XMLDocument;
using tinyxml2::XMLElement;

// "<collision 'name'> at line 12"
std::string describe(const XMLElement* e) {
  std::string s(1, '<');
  s += e->Name();
  if (const char* name = e->Attribute("name")) s.append(" '").append(name).append("'");
  return s.append("> at line ").append(std::to_string(e->GetLineNum()));
}

struct PendingPlane {
  Eigen::Isometry3d pose;
  Eigen::Vector3d normal;
  Eigen::Vector2d size;
};

// One SDF document: its path (for errors) and its folder (for relative URIs).
struct Source {
  std::string name;
  fs::path dir;
};

class SdfReader {
 public:
  SdfReader(const fs::path& base_dir, const WorldLoadOptions& options) : options_(options) {
    for (const std::string& p : options.models_paths) models_paths_.emplace_back(p);
    models_paths_.push_back(base_dir / ".." / "models");
    models_paths_.push_back(base_dir / "models");
  }

  World read(const std::string& xml, const Source& src) {
    XMLDocument doc;
    parse(doc, xml, src);
    const XMLElement* sdf = doc.RootElement();
    std::string world_name = fs::path(src.name).stem().string();
    if (const XMLElement* world = sdf->FirstChildElement("world")) {
      if (const char* n = world->Attribute("name")) world_name = n;
      for (const XMLElement* e = world->FirstChildElement(); e != nullptr; e = e->NextSiblingElement()) {
        const std::string tag = e->Name();
        if (tag == "model") model(e, Eigen::Isometry3d::Identity(), nullptr, src, 0);
        if (tag == "include") include(e, Eigen::Isometry3d::Identity(), src, 0);
      }
    } else if (sdf->FirstChildElement("model") != nullptr) {
      for (const XMLElement* e = sdf->FirstChildElement("model"); e != nullptr; e = e->NextSiblingElement("model")) {
        model(e, Eigen::Isometry3d::Identity(), nullptr, src, 0);
      }
    } else {
      throw IoError(src.name, "<sdf> has neither a <world> nor a <model>");
    }

    World w;
    w.name = world_name;
    w.mesh = std::move(mesh_);
    Eigen::AlignedBox3d region = w.mesh.bounds();
    addPlanes(w.mesh, region);
    if (w.mesh.empty()) throw IoError(src.name, "the world has no geometry");
    if (region.isEmpty()) region = w.mesh.bounds();
    for (const Eigen::Vector3f& v : w.mesh.vertices) {
      if (!v.allFinite()) throw IoError(src.name, "a pose or size makes a vertex that is not a finite number");
    }
    finishWorld(w, region, options_);
    return w;
  }

 private:
  static void parse(XMLDocument& doc, const std::string& xml, const Source& src) {
    if (doc.Parse(xml.data(), xml.size()) != tinyxml2::XML_SUCCESS) {
      throw IoError(src.name, std::string("bad XML: ") + doc.ErrorStr());
    }
    const XMLElement* root = doc.RootElement();
    if (root == nullptr || std::string(root->Name()) != "sdf") {
      throw IoError(src.name, "not an SDF file (the root element is not <sdf>)");
    }
  }

  // Whitespace-separated numbers of an element's text; `count` of them, or any count when 0.
  static std::vector<double> numbers(const XMLElement* e, std::size_t count, const Source& src) {
    const std::string text = trim(e->GetText());
    const std::string shown = text.size() <= 60 ? text : text.substr(0, 60) + "...";
    std::vector<double> out;
    const char* p = text.data();
    const char* end = p + text.size();
    while (p < end) {
      while (p < end && std::isspace(static_cast<unsigned char>(*p))) ++p;
      if (p == end) break;
      if (*p == '+') ++p;
      double v = 0.0;
      const auto [next, ec] = std::from_chars(p, end, v);
      if (ec != std::errc() || !std::isfinite(v) || std::abs(v) > kMaxCoordinate ||
          (next < end && !std::isspace(static_cast<unsigned char>(*next)))) {
        throw IoError(src.name, describe(e) + ": '" + shown + "' is not a list of numbers of at most 1e6");
      }
      out.push_back(v);
      p = next;
    }
    if (count != 0 && out.size() != count) {
      throw IoError(src.name, describe(e) + ": expected " + std::to_string(count) + " numbers, got '" + shown + "'");
    }
    return out;
  }

  static double positive(const XMLElement* parent, const char* child, const Source& src,
                         std::optional<double> fallback = std::nullopt) {
    const XMLElement* e = parent->FirstChildElement(child);
    if (e == nullptr) {
      if (fallback) return *fallback;
      throw IoError(src.name, describe(parent) + ": missing <" + child + ">");
    }
    const double v = numbers(e, 1, src)[0];
    if (!(v > 0.0)) throw IoError(src.name, describe(e) + ": must be positive");
    return v;
  }

  // The <pose> child of `e` (identity without one). SDF's rpy is extrinsic x, y, z: R = Rz Ry Rx.
  static Eigen::Isometry3d poseOf(const XMLElement* e, const Source& src) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    const XMLElement* p = e->FirstChildElement("pose");
    if (p == nullptr || trim(p->GetText()).empty()) return pose;
    const char* format = p->Attribute("rotation_format");
    if (format != nullptr && std::string(format) == "quat_xyzw") {
      const std::vector<double> v = numbers(p, 7, src);
      Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      if (q.norm() < 1e-9) throw IoError(src.name, describe(p) + ": the quaternion is zero");
      pose.linear() = q.normalized().toRotationMatrix();
      pose.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
      return pose;
    }
    if (format != nullptr && std::string(format) != "euler_rpy") {
      throw IoError(src.name, describe(p) + ": unknown rotation_format '" + format + "'");
    }
    const std::vector<double> v = numbers(p, 6, src);
    const double k = p->BoolAttribute("degrees", false) ? std::numbers::pi / 180.0 : 1.0;
    pose.linear() = (Eigen::AngleAxisd(v[5] * k, Eigen::Vector3d::UnitZ()) *
                     Eigen::AngleAxisd(v[4] * k, Eigen::Vector3d::UnitY()) *
                     Eigen::AngleAxisd(v[3] * k, Eigen::Vector3d::UnitX()))
                        .toRotationMatrix();
    pose.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return pose;
  }

  static void checkDepth(const XMLElement* e, int depth, const Source& src) {
    if (depth > kMaxNesting) {
      throw IoError(src.name, describe(e) + ": models nested deeper than " + std::to_string(kMaxNesting) +
                                  " levels (an <include> cycle?)");
    }
  }

  // `override_pose`: an <include>'s pose, which replaces the included model's own.
  void model(const XMLElement* e, const Eigen::Isometry3d& parent, const Eigen::Isometry3d* override_pose,
             const Source& src, int depth) {
    checkDepth(e, depth, src);
    const Eigen::Isometry3d pose = parent * (override_pose ? *override_pose : poseOf(e, src));
    for (const XMLElement* c = e->FirstChildElement(); c != nullptr; c = c->NextSiblingElement()) {
      const std::string tag = c->Name();
      if (tag == "link") link(c, pose, src);
      if (tag == "model") model(c, pose, nullptr, src, depth + 1);
      if (tag == "include") include(c, pose, src, depth + 1);
    }
  }

  void link(const XMLElement* e, const Eigen::Isometry3d& model_pose, const Source& src) {
    const Eigen::Isometry3d pose = model_pose * poseOf(e, src);
    const char* preferred = options_.prefer_visual ? "visual" : "collision";
    const char* fallback = options_.prefer_visual ? "collision" : "visual";
    const char* kind = e->FirstChildElement(preferred) != nullptr ? preferred : fallback;
    for (const XMLElement* s = e->FirstChildElement(kind); s != nullptr; s = s->NextSiblingElement(kind)) {
      const XMLElement* g = s->FirstChildElement("geometry");
      if (g == nullptr) throw IoError(src.name, describe(s) + ": no <geometry>");
      geometry(g, pose * poseOf(s, src), src);
    }
  }

  void geometry(const XMLElement* g, const Eigen::Isometry3d& pose, const Source& src) {
    const XMLElement* shape = g->FirstChildElement();
    if (shape == nullptr) throw IoError(src.name, describe(g) + ": no shape in it");
    const std::string tag = shape->Name();
    if (tag == "box") {
      const XMLElement* size = shape->FirstChildElement("size");
      const std::vector<double> v = size ? numbers(size, 3, src) : std::vector<double>{1, 1, 1};
      if (!(v[0] > 0 && v[1] > 0 && v[2] > 0)) throw IoError(src.name, describe(size) + ": sizes must be positive");
      mesh_.append(makeBoxMesh(Eigen::Vector3d(v[0], v[1], v[2])), pose);
    } else if (tag == "cylinder") {
      mesh_.append(makeCylinderMesh(positive(shape, "radius", src, 1.0), positive(shape, "length", src, 1.0)), pose);
    } else if (tag == "sphere") {
      mesh_.append(makeSphereMesh(positive(shape, "radius", src, 1.0)), pose);
    } else if (tag == "capsule") {
      const double r = positive(shape, "radius", src, 0.5), l = positive(shape, "length", src, 1.0);
      mesh_.append(makeCylinderMesh(r, l), pose);
      for (const double z : {-l / 2, l / 2}) {
        mesh_.append(makeSphereMesh(r), pose * Eigen::Translation3d(0, 0, z));
      }
    } else if (tag == "ellipsoid") {
      const XMLElement* radii = shape->FirstChildElement("radii");
      const std::vector<double> v = radii ? numbers(radii, 3, src) : std::vector<double>{1, 1, 1};
      if (!(v[0] > 0 && v[1] > 0 && v[2] > 0)) throw IoError(src.name, describe(radii) + ": radii must be positive");
      mesh_.append(makeSphereMesh(1.0), pose, Eigen::Vector3d(v[0], v[1], v[2]));
    } else if (tag == "mesh") {
      meshShape(shape, pose, src);
    } else if (tag == "plane") {
      const XMLElement* n = shape->FirstChildElement("normal");
      const XMLElement* s = shape->FirstChildElement("size");
      const std::vector<double> nv = n ? numbers(n, 3, src) : std::vector<double>{0, 0, 1};
      const std::vector<double> sv = s ? numbers(s, 2, src) : std::vector<double>{1, 1};
      const Eigen::Vector3d normal(nv[0], nv[1], nv[2]);
      if (normal.norm() < 1e-9) throw IoError(src.name, describe(n) + ": the normal is zero");
      if (!(sv[0] > 0 && sv[1] > 0)) throw IoError(src.name, describe(s) + ": sizes must be positive");
      planes_.push_back({pose, normal.normalized(), Eigen::Vector2d(sv[0], sv[1])});
    } else if (tag == "empty") {
      // no geometry, by definition
    } else if (tag == "heightmap" || tag == "polyline" || tag == "image") {
      throw IoError(src.name, describe(shape) + ": unsupported geometry (box, cylinder, sphere, capsule, "
                                                "ellipsoid, mesh, plane and empty are read)");
    } else {
      throw IoError(src.name, describe(shape) + ": unknown geometry");
    }
  }

  void meshShape(const XMLElement* e, const Eigen::Isometry3d& pose, const Source& src) {
    const XMLElement* u = e->FirstChildElement("uri");
    const std::string uri = u ? trim(u->GetText()) : std::string();
    if (uri.empty()) throw IoError(src.name, describe(e) + ": no <uri>");
    Eigen::Vector3d scale = Eigen::Vector3d::Ones();
    if (const XMLElement* s = e->FirstChildElement("scale")) {
      const std::vector<double> v = numbers(s, 3, src);
      scale = Eigen::Vector3d(v[0], v[1], v[2]);
      if (scale.x() == 0.0 || scale.y() == 0.0 || scale.z() == 0.0) {
        throw IoError(src.name, describe(s) + ": a scale of zero");
      }
    }
    const std::string where = describe(e) + ": uri '" + uri + "'";
    const fs::path file = resolveFile(uri, src, where, false);
    const std::string key = file.lexically_normal().string();
    auto it = cache_.find(key);
    if (it == cache_.end()) {
      try {
        it = cache_.emplace(key, loadMesh(key)).first;
      } catch (const IoError& err) {
        throw IoError(src.name, where + ": " + err.what());
      }
    }
    mesh_.append(it->second, pose, scale);
  }

  // model://NAME/rest against the models paths, file:// and plain paths against the source's folder.
  // With `want_dir` a folder is what is looked for (an <include>'s model), else a file.
  fs::path resolveFile(const std::string& uri, const Source& src, const std::string& where, bool want_dir) const {
    auto exists = [want_dir](const fs::path& p) { return want_dir ? isDirectory(p) || isFile(p) : isFile(p); };
    if (uri.rfind("model://", 0) == 0) {
      const std::string rest = uri.substr(8);
      std::string searched;
      for (const fs::path& dir : models_paths_) {
        const fs::path p = dir / rest;
        if (exists(p)) return p;
        searched += (searched.empty() ? "" : ", ") + dir.lexically_normal().string();
      }
      throw IoError(src.name, where + ": " + (want_dir ? "model" : "file") + " not found (models paths: " +
                                  searched + ")");
    }
    if (uri.find("://") != std::string::npos && uri.rfind("file://", 0) != 0) {
      throw IoError(src.name, where + ": unsupported URI scheme (model://, file:// and paths are read)");
    }
    fs::path p = uri.rfind("file://", 0) == 0 ? fs::path(uri.substr(7)) : fs::path(uri);
    if (p.is_relative()) p = src.dir / p;
    if (!exists(p)) throw IoError(src.name, where + ": file not found (" + p.lexically_normal().string() + ")");
    return p;
  }

  void include(const XMLElement* e, const Eigen::Isometry3d& parent, const Source& src, int depth) {
    checkDepth(e, depth, src);
    const XMLElement* u = e->FirstChildElement("uri");
    std::string uri = u ? trim(u->GetText()) : std::string();
    if (uri.empty()) throw IoError(src.name, describe(e) + ": no <uri>");
    const std::string where = describe(e) + ": uri '" + uri + "'";
    while (uri.size() > 1 && uri.back() == '/') uri.pop_back();

    // A Fuel URL: look for a local copy of the model by name; the two standard ones are built in.
    std::string builtin;
    if (uri.rfind("http://", 0) == 0 || uri.rfind("https://", 0) == 0) {
      const auto at = lower(uri).find("/models/");
      if (at == std::string::npos) throw IoError(src.name, where + ": not a Fuel model URL (no /models/)");
      std::string name = uri.substr(at + 8);
      name = name.substr(0, name.find('/'));
      std::string underscored = lower(name);
      std::replace(underscored.begin(), underscored.end(), ' ', '_');
      for (const std::string& candidate : {name, underscored}) {
        for (const fs::path& dir : models_paths_) {
          if (isDirectory(dir / candidate)) {
            uri = "model://" + candidate;
            break;
          }
        }
        if (uri.rfind("model://", 0) == 0) break;
      }
      if (uri.rfind("model://", 0) != 0) builtin = underscored;
    } else if (uri.rfind("model://", 0) == 0) {
      const std::string name = uri.substr(8);
      const bool found = std::any_of(models_paths_.begin(), models_paths_.end(),
                                     [&](const fs::path& d) { return isDirectory(d / name) || isFile(d / name); });
      if (!found && (name == "ground_plane" || name == "sun")) builtin = name;
    }
    const XMLElement* pose_el = e->FirstChildElement("pose");
    const Eigen::Isometry3d include_pose = poseOf(e, src);
    if (builtin == "sun") return;  // a light: no geometry
    if (builtin == "ground_plane") {
      planes_.push_back({parent * include_pose, Eigen::Vector3d::UnitZ(), Eigen::Vector2d(100, 100)});
      return;
    }
    if (!builtin.empty()) throw IoError(src.name, where + ": model not found in the models paths");

    fs::path target = resolveFile(uri, src, where, true);
    if (isDirectory(target)) target = modelFile(target, src, where);
    std::string xml;
    {
      std::ifstream in(target, std::ios::binary);
      if (!in) throw IoError(src.name, where + ": cannot open " + target.string());
      std::ostringstream s;
      s << in.rdbuf();
      xml = s.str();
    }
    const std::string key = target.lexically_normal().string();
    if (std::find(include_stack_.begin(), include_stack_.end(), key) != include_stack_.end()) {
      throw IoError(src.name, where + ": include cycle (" + key + " includes itself)");
    }
    // Errors inside the included file name it, and are prefixed with this include: the chain reads
    // from the world down to the element at fault.
    include_stack_.push_back(key);
    try {
      const Source inner{target.string(), target.parent_path()};
      XMLDocument doc;
      parse(doc, xml, inner);
      const XMLElement* m = doc.RootElement()->FirstChildElement("model");
      if (m == nullptr) throw IoError(inner.name, "an included file must hold a <model>");
      model(m, parent, pose_el != nullptr ? &include_pose : nullptr, inner, depth + 1);
    } catch (const IoError& err) {
      throw IoError(src.name, where + ": " + err.what());
    }
    include_stack_.pop_back();
  }

  // A model folder's SDF file: the highest-version <sdf> entry of model.config, else model.sdf.
  static fs::path modelFile(const fs::path& dir, const Source& src, const std::string& where) {
    const fs::path config = dir / "model.config";
    if (isFile(config)) {
      XMLDocument doc;
      if (doc.LoadFile(config.string().c_str()) != tinyxml2::XML_SUCCESS) {
        throw IoError(config.string(), std::string("bad XML: ") + doc.ErrorStr());
      }
      const XMLElement* root = doc.RootElement();
      std::string best;
      std::pair<int, int> best_version{-1, -1};
      for (const XMLElement* s = root ? root->FirstChildElement("sdf") : nullptr; s != nullptr;
           s = s->NextSiblingElement("sdf")) {
        const std::string file = trim(s->GetText());
        if (file.empty()) continue;
        std::pair<int, int> version{0, 0};
        if (const char* v = s->Attribute("version")) {
          std::istringstream in(v);
          char dot = 0;
          in >> version.first >> dot >> version.second;
        }
        if (version > best_version) best_version = version, best = file;
      }
      if (!best.empty()) {
        if (!isFile(dir / best)) throw IoError(src.name, where + ": " + (dir / best).string() + " not found");
        return dir / best;
      }
    }
    if (isFile(dir / "model.sdf")) return dir / "model.sdf";
    throw IoError(src.name, where + ": " + dir.string() + " has neither model.config nor model.sdf");
  }

  // Planes become thin slabs under them; horizontal ones clipped to the rest of the world.
  void addPlanes(TriangleMesh& mesh, const Eigen::AlignedBox3d& others) const {
    if (options_.skip_ground_plane) return;
    constexpr double kThickness = 0.02, kMargin = 1.0;
    for (const PendingPlane& p : planes_) {
      const Eigen::Quaterniond to_normal = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), p.normal);
      const Eigen::Isometry3d frame = p.pose * to_normal;
      const Eigen::Vector3d n = frame.linear().col(2);
      if (std::abs(n.z()) > 0.999 && !others.isEmpty()) {
        Eigen::AlignedBox2d rect;
        for (const double sx : {-0.5, 0.5}) {
          for (const double sy : {-0.5, 0.5}) {
            rect.extend((frame * Eigen::Vector3d(sx * p.size.x(), sy * p.size.y(), 0)).head<2>());
          }
        }
        const Eigen::AlignedBox2d keep(others.min().head<2>() - Eigen::Vector2d::Constant(kMargin),
                                       others.max().head<2>() + Eigen::Vector2d::Constant(kMargin));
        rect = rect.intersection(keep);
        if (rect.isEmpty()) continue;
        const double z = frame.translation().z(), lo = n.z() > 0 ? z - kThickness : z;
        Eigen::Isometry3d at = Eigen::Isometry3d::Identity();
        at.translation() << rect.center(), lo + kThickness / 2;
        mesh.append(makeBoxMesh(Eigen::Vector3d(rect.sizes().x(), rect.sizes().y(), kThickness)), at);
      } else {
        mesh.append(makeBoxMesh(Eigen::Vector3d(p.size.x(), p.size.y(), kThickness)),
                    frame * Eigen::Translation3d(0, 0, -kThickness / 2));
      }
    }
  }

  const WorldLoadOptions& options_;
  std::vector<fs::path> models_paths_;
  std::map<std::string, TriangleMesh> cache_;
  TriangleMesh mesh_;
  std::vector<PendingPlane> planes_;
  std::vector<std::string> include_stack_;  // files of the <include>s being read, outermost first
};

}  // namespace

World loadSdfWorldFromString(const std::string& xml, const std::string& base_dir, const WorldLoadOptions& options,
                             const std::string& source_name) {
  SdfReader reader(base_dir, options);
  return reader.read(xml, Source{source_name, fs::path(base_dir)});
}

namespace {

// A folder given as a world (a Gazebo world package, say): an IoError that names the world files in
// it and in its worlds/ subfolder, for the user to pick one.
[[noreturn]] void throwFolderGiven(const std::string& path) {
  std::vector<std::string> found;
  for (const fs::path& dir : {fs::path(path), fs::path(path) / "worlds"}) {
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string ext = extensionOf(it->path().string());
      if ((ext == ".world" || ext == ".sdf") && isFile(it->path())) {
        found.push_back(it->path().lexically_relative(path).string());
      }
    }
  }
  std::sort(found.begin(), found.end());
  std::string list;
  for (const std::string& f : found) list += (list.empty() ? "" : ", ") + f;
  throw IoError(path, found.empty() ? "is a folder, not a world file, and holds no .world or .sdf file (nor does its "
                                      "worlds/ subfolder)"
                                    : "is a folder, not a world file; the world files in it: " + list);
}

}  // namespace

World loadWorld(const std::string& path, const WorldLoadOptions& options) {
  if (isDirectory(path)) throwFolderGiven(path);
  const std::string ext = extensionOf(path);
  if (ext == ".world" || ext == ".sdf") {
    std::ifstream in(path, std::ios::binary);
    if (!isFile(path) || !in) throw IoError(path, "file not found or not readable");
    std::ostringstream s;
    s << in.rdbuf();
    return loadSdfWorldFromString(s.str(), fs::path(path).parent_path().string(), options, path);
  }
  World w;
  w.name = fs::path(path).stem().string();
  w.mesh = loadMesh(path);
  finishWorld(w, w.mesh.bounds(), options);
  return w;
}

World loadMissionWorld(const std::string& name, WorldLoadOptions options) {
  for (const auto& b : builtinWorldNames()) {
    if (b != name) continue;
    World w = builtinWorld(name);
    if (options.start) {
      w.start = Eigen::Vector2d(options.start->x, options.start->y);
      w.start_yaw = options.start->yaw;
    }
    return w;
  }
  std::error_code ec;
  if (!fs::exists(name, ec)) {
    std::string names;
    for (const auto& b : builtinWorldNames()) names += (names.empty() ? "" : ", ") + b;
    throw IoError(name, "the world is neither a built-in world (" + names + ") nor a file");
  }
  options.skip_ground_plane = false;
  World w = loadWorld(name, options);
  if (!w.has_floor) {
    throw IoError(name, "the world has no floor (no horizontal surface under a quarter of its footprint in its "
                        "lowest 0.5 m): the sensor would map no ground to drive on; add a ground plane or floor to "
                        "the world, or have one added (surfront explore --add-floor)");
  }
  return w;
}

}  // namespace surfront
