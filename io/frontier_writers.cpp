#include <surfront/io/frontier_writers.h>

#include <array>
#include <cstring>

#include <surfront/core/atomic_file.h>

namespace surfront {

namespace {

nlohmann::json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

template <class T>
void put(std::string& out, T v) {
  char buf[sizeof(T)];
  std::memcpy(buf, &v, sizeof(T));  // x86-64 and aarch64 are little-endian, as the header declares
  out.append(buf, sizeof(T));
}

// Binary PLY of coloured points plus arrows (base vertex, tip vertex, edge between them).
struct PlyBuilder {
  struct Arrow {
    Eigen::Vector3d base, tip;
  };
  std::vector<std::pair<Eigen::Vector3d, std::array<std::uint8_t, 3>>> points;
  std::vector<Arrow> arrows;

  std::string encode(const std::string& comment) const {
    static constexpr std::uint8_t kBase[3] = {0, 200, 0}, kTip[3] = {255, 0, 255};
    const std::size_t nv = points.size() + 2 * arrows.size();
    std::string out = "ply\nformat binary_little_endian 1.0\ncomment " + comment + "\n";
    out += "element vertex " + std::to_string(nv) + "\n";
    out += "property float x\nproperty float y\nproperty float z\n";
    out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    out += "element edge " + std::to_string(arrows.size()) + "\n";
    out += "property int vertex1\nproperty int vertex2\n";
    out += "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
    out.reserve(out.size() + nv * 15 + arrows.size() * 11);
    auto vertex = [&](const Eigen::Vector3d& p, const std::uint8_t* rgb) {
      put(out, static_cast<float>(p.x()));
      put(out, static_cast<float>(p.y()));
      put(out, static_cast<float>(p.z()));
      out.append(reinterpret_cast<const char*>(rgb), 3);
    };
    for (const auto& [p, rgb] : points) vertex(p, rgb.data());
    for (const Arrow& a : arrows) {
      vertex(a.base, kBase);
      vertex(a.tip, kTip);
    }
    for (std::size_t i = 0; i < arrows.size(); ++i) {
      put(out, static_cast<std::int32_t>(points.size() + 2 * i));
      put(out, static_cast<std::int32_t>(points.size() + 2 * i + 1));
      out.append(reinterpret_cast<const char*>(kTip), 3);
    }
    return out;
  }
};


}  // namespace

nlohmann::json representativeJson(const Representative& r) {
  return {{"id", r.id},
          {"p", vec3(r.p)},
          {"length", r.length},
          {"parent_length", r.parent_length},
          {"corner_1", vec3(r.corner_1)},
          {"corner_2", vec3(r.corner_2)},
          {"parent_corner_1", vec3(r.parent_corner_1)},
          {"parent_corner_2", vec3(r.parent_corner_2)},
          {"f_grad", vec3(r.f_grad)},
          {"n", vec3(r.n)},
          {"s", vec3(r.s)},
          {"is_floor", r.is_floor},
          {"segment", r.segment}};
}

nlohmann::json frontierResultJson(const FrontierResult& result, const VoxelStore& store,
                                  const PipelineParams& params) {
  nlohmann::json j;
  j["method"] = "sf";
  j["resolution"] = store.resolution();
  nlohmann::json reps = nlohmann::json::array();
  for (const auto& r : result.representatives) reps.push_back(representativeJson(r));
  j["representatives"] = std::move(reps);
  nlohmann::json contours = nlohmann::json::array();
  for (std::size_t i = 0; i < result.contours.size(); ++i) {
    const Contour& c = result.contours[i];
    nlohmann::json pts = nlohmann::json::array();
    for (const Index3& v : c.voxels) pts.push_back(vec3(store.centre(v)));
    contours.push_back({{"id", i}, {"closed", c.closed}, {"length_m", c.length_m}, {"points", std::move(pts)}});
  }
  j["contours"] = std::move(contours);
  nlohmann::json segments = nlohmann::json::array();
  for (std::size_t i = 0; i < result.segments.size(); ++i) {
    const Segment& s = result.segments[i];
    segments.push_back({{"id", i}, {"contour", s.contour}, {"begin", s.begin}, {"end", s.end}, {"length_m", s.length_m}});
  }
  j["segments"] = std::move(segments);
  nlohmann::json stages = nlohmann::json::array();
  for (const auto& s : result.stages) stages.push_back({{"name", s.name}, {"count", s.count}, {"ms", s.ms}});
  j["stages"] = std::move(stages);
  j["total_ms"] = result.total_ms;
  j["counts"] = {{"exposed_voxels", result.normals.voxels.size()},
                 {"edge_voxels", result.edges.voxels.size()},
                 {"frontier_voxels", result.frontier.voxels.size()},
                 {"thinned_voxels", result.thinned.voxels.size()},
                 {"contours", result.contours.size()},
                 {"segments", result.segments.size()},
                 {"representatives", result.representatives.size()}};
  nlohmann::json p;
  for (const ParamInfo& info : pipelineParamInfo()) p[info.name] = info.get(params);
  j["params"] = std::move(p);
  return j;
}


std::string encodeFrontierPly(const FrontierResult& result, const VoxelStore& store, double s_length_m) {
  // Class per exposed voxel: 0 surface, 1 edge, 2 frontier, 3 thinned.
  std::vector<std::uint8_t> cls(result.normals.voxels.size(), 0);
  auto mark = [&](const VoxelSet& set, std::uint8_t c) {
    for (const Index3& v : set.voxels) {
      const std::int64_t i = result.normals.index.find(v);
      if (i >= 0 && cls[static_cast<std::size_t>(i)] < c) cls[static_cast<std::size_t>(i)] = c;
    }
  };
  mark(result.edges, 1);
  mark(result.frontier, 2);
  mark(result.thinned, 3);
  static constexpr std::array<std::uint8_t, 3> kColour[4] = {{160, 160, 160}, {255, 200, 0}, {230, 30, 30}, {30, 80, 255}};
  PlyBuilder ply;
  ply.points.reserve(result.normals.voxels.size());
  for (std::size_t i = 0; i < result.normals.voxels.size(); ++i)
    ply.points.emplace_back(store.centre(result.normals.voxels[i]), kColour[cls[i]]);
  for (const auto& r : result.representatives) ply.arrows.push_back({r.p, r.p + s_length_m * r.s});
  return ply.encode("surfront surface frontiers: grey surface, yellow edge, red frontier, blue thinned, "
                    "green representative, magenta tip of its s vector");
}

nlohmann::json freeSpaceResultJson(const FreeSpaceResult& result, const VoxelStore& store,
                                   const FreeSpaceParams& params) {
  nlohmann::json j;
  j["method"] = "ff";
  j["resolution"] = store.resolution();
  nlohmann::json patches = nlohmann::json::array();
  for (const FrontierPatch& p : result.patches)
    patches.push_back({{"id", p.id}, {"p", vec3(p.p)}, {"n", vec3(p.n)}, {"nvx", p.nvx}});
  j["patches"] = std::move(patches);
  nlohmann::json stages = nlohmann::json::array();
  for (const auto& s : result.stages) stages.push_back({{"name", s.name}, {"count", s.count}, {"ms", s.ms}});
  j["stages"] = std::move(stages);
  j["total_ms"] = result.total_ms;
  j["counts"] = {{"free_voxels", store.freeCount()},
                 {"frontier_voxels", result.frontier.size()},
                 {"patches", result.patches.size()}};
  j["params"] = {{"cluster.radius_m", params.cluster.radius_m}};
  return j;
}

std::string encodeFreeSpacePly(const FreeSpaceResult& result, const VoxelStore& store, double n_length_m) {
  PlyBuilder ply;
  ply.points.reserve(result.frontier.size());
  for (const Index3& v : result.frontier) ply.points.emplace_back(store.centre(v), std::array<std::uint8_t, 3>{0, 190, 220});
  for (const FrontierPatch& p : result.patches) ply.arrows.push_back({p.p, p.p + n_length_m * p.n});
  return ply.encode("surfront free-space frontiers: cyan frontier voxel, green patch centroid, magenta tip "
                    "of its normal");
}

void writeFrontierJson(const FrontierResult& result, const VoxelStore& store,
                       const PipelineParams& params, const std::string& path) {
  writeFileAtomic(path, frontierResultJson(result, store, params).dump(1) + "\n");
}

void writeFrontierPly(const FrontierResult& result, const VoxelStore& store, const std::string& path) {
  writeFileAtomic(path, encodeFrontierPly(result, store));
}

}  // namespace surfront
