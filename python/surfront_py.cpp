// The `surfront` Python module: numpy in, numpy out. Maps, surface and free-space
// frontiers, batched castRay, next best views, missions and the live map, with the engine's errors as
// Python exceptions (OSError, ValueError, surfront.LimitError, surfront.Error). The engine runs with
// the GIL released; each Map serialises the engine work on it with its own mutex.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <octomap/OcTree.h>
#include <octomap/Pointcloud.h>
#include <tbb/global_control.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/io/frontier_writers.h>
#include <surfront/io/mission_writers.h>
#include <surfront/io/nbv_writers.h>
#include <surfront/io/world_loader.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/free_space_tracker.h>
#include <surfront/kernels/frontier_tracker.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/live_map.h>
#include <surfront/map/octomap_io.h>
#include <surfront/map/voxel_store.h>
#include <surfront/planner/planner.h>
#include <surfront/sim/ground_truth.h>
#include <surfront/sim/mapper.h>
#include <surfront/sim/mission.h>
#include <surfront/sim/world.h>
#include <surfront/visibility/embree_ray_caster.h>
#include <surfront/visibility/exact_ray_caster.h>
#include <surfront/visibility/visibility.h>

namespace py = pybind11;
using namespace pybind11::literals;

namespace surfront::python {
namespace {

PyObject* g_error = nullptr;        // surfront.Error
PyObject* g_limit_error = nullptr;  // surfront.LimitError

// ---------------------------------------------------------------------------------------------------
// JSON -> Python

py::object toPython(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null: return py::none();
    case nlohmann::json::value_t::boolean: return py::bool_(j.get<bool>());
    case nlohmann::json::value_t::number_integer: return py::int_(j.get<std::int64_t>());
    case nlohmann::json::value_t::number_unsigned: return py::int_(j.get<std::uint64_t>());
    case nlohmann::json::value_t::number_float: return py::float_(j.get<double>());
    case nlohmann::json::value_t::string: return py::str(j.get_ref<const std::string&>());
    case nlohmann::json::value_t::array: {
      py::list l(j.size());
      for (std::size_t i = 0; i < j.size(); ++i) l[i] = toPython(j[i]);
      return l;
    }
    case nlohmann::json::value_t::object: {
      py::dict d;
      for (auto it = j.begin(); it != j.end(); ++it) d[py::str(it.key())] = toPython(it.value());
      return d;
    }
    default: return py::none();
  }
}

// ---------------------------------------------------------------------------------------------------
// numpy helpers

template <class T>
py::array_t<T> makeArray(std::size_t n, std::size_t cols = 0) {
  if (cols == 0) return py::array_t<T>(static_cast<py::ssize_t>(n));
  return py::array_t<T>({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(cols)});
}

py::array_t<double> vec3Array(const std::vector<Eigen::Vector3d>& v) {
  auto a = makeArray<double>(v.size(), 3);
  auto m = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < v.size(); ++i)
    for (int k = 0; k < 3; ++k) m(static_cast<py::ssize_t>(i), k) = v[i][k];
  return a;
}

py::array_t<double> centresArray(const VoxelStore& store, const std::vector<Index3>& voxels) {
  auto a = makeArray<double>(voxels.size(), 3);
  double* out = a.mutable_data();
  {
    py::gil_scoped_release nogil;
    for (std::size_t i = 0; i < voxels.size(); ++i) {
      const Eigen::Vector3d c = store.centre(voxels[i]);
      out[3 * i] = c.x();
      out[3 * i + 1] = c.y();
      out[3 * i + 2] = c.z();
    }
  }
  return a;
}

// A float (N, 3) view of a Python argument: float32 and float64 arrays are read in place (any strides);
// integer arrays and sequences are converted to float64 (they hold no NaN to hide). Anything else, or
// another shape, is a ValueError naming the argument and the shape it needs.
struct Points {
  py::array array;  // keeps the data alive
  const char* data = nullptr;
  py::ssize_t rows = 0, stride0 = 0, stride1 = 0;
  bool is_float = false;  // float32 (else float64)

  [[nodiscard]] double at(py::ssize_t i, int k) const {
    const char* p = data + i * stride0 + k * stride1;
    return is_float ? static_cast<double>(*reinterpret_cast<const float*>(p)) : *reinterpret_cast<const double*>(p);
  }
};

std::string describe(const py::handle& obj) {
  if (py::isinstance<py::array>(obj)) {
    const auto a = py::reinterpret_borrow<py::array>(obj);
    std::string shape = "(";
    for (py::ssize_t d = 0; d < a.ndim(); ++d) shape += (d ? ", " : "") + std::to_string(a.shape(d));
    if (a.ndim() == 1) shape += ",";
    shape += ")";
    return "an array of shape " + shape + " and dtype " + std::string(py::str(a.dtype()));
  }
  return "a " + std::string(py::str(obj.get_type().attr("__name__")));
}

Points points(const py::handle& obj, const char* name, bool allow_single = false) {
  const std::string need = std::string(name) + " must be an (N, 3) array of float32 or float64" +
                           (allow_single ? " (or one point of 3)" : "");
  py::array a;
  if (py::isinstance<py::array>(obj)) {
    a = py::reinterpret_borrow<py::array>(obj);
    const char kind = a.dtype().kind();
    const bool native_float = (a.dtype().is(py::dtype::of<float>()) || a.dtype().is(py::dtype::of<double>()));
    if (!native_float) {
      if (kind == 'i' || kind == 'u' || kind == 'b' || (kind == 'f' && a.itemsize() < 4)) {
        a = py::array_t<double, py::array::forcecast>::ensure(a);
      } else {
        throw py::value_error(need + ", got " + describe(obj));
      }
    }
  } else {
    a = py::array_t<double, py::array::forcecast>::ensure(obj);
    if (!a) {
      PyErr_Clear();
      throw py::value_error(need + ", got " + describe(obj));
    }
  }
  if (allow_single && a.ndim() == 1 && a.shape(0) == 3) a = a.attr("reshape")(1, 3);
  if (a.ndim() != 2 || a.shape(1) != 3) throw py::value_error(need + ", got " + describe(a));
  Points p;
  p.array = a;
  p.data = static_cast<const char*>(a.data());
  p.rows = a.shape(0);
  p.stride0 = a.strides(0);
  p.stride1 = a.strides(1);
  p.is_float = a.dtype().is(py::dtype::of<float>());
  return p;
}

// The first row of `p` holding a NaN or an infinity, or -1 (in parallel, GIL released by the caller).
py::ssize_t firstNonFinite(const Points& p) {
  std::atomic<py::ssize_t> first{std::numeric_limits<py::ssize_t>::max()};
  parallelFor(tbb::blocked_range<py::ssize_t>(0, p.rows, 16384), [&](const tbb::blocked_range<py::ssize_t>& r) {
    for (py::ssize_t i = r.begin(); i != r.end(); ++i) {
      if (!std::isfinite(p.at(i, 0)) || !std::isfinite(p.at(i, 1)) || !std::isfinite(p.at(i, 2))) {
        py::ssize_t cur = first.load();
        while (i < cur && !first.compare_exchange_weak(cur, i)) {
        }
        return;
      }
    }
  });
  const py::ssize_t f = first.load();
  return f == std::numeric_limits<py::ssize_t>::max() ? -1 : f;
}

void requireFinite(const Points& p, const char* name) {
  py::ssize_t bad;
  {
    py::gil_scoped_release nogil;
    bad = firstNonFinite(p);
  }
  if (bad >= 0) {
    throw py::value_error(std::string(name) + " row " + std::to_string(bad) +
                          " holds a NaN or an infinity (" + std::to_string(p.at(bad, 0)) + ", " +
                          std::to_string(p.at(bad, 1)) + ", " + std::to_string(p.at(bad, 2)) + ")");
  }
}

Eigen::Vector3d point3(const py::handle& obj, const char* name) {
  const Points p = points(obj, name, true);
  if (p.rows != 1) throw py::value_error(std::string(name) + " must be one point of 3 numbers, got " + describe(obj));
  requireFinite(p, name);
  return Eigen::Vector3d(p.at(0, 0), p.at(0, 1), p.at(0, 2));
}

// "name=value" for a params dict entry: bools as true/false, numbers in Python's round-trip repr,
// strings as they are.
std::string assignment(const py::handle& key, const py::handle& value) {
  if (!py::isinstance<py::str>(key)) throw py::value_error("params keys must be parameter names (str), got " + describe(key));
  std::string text;
  if (py::isinstance<py::bool_>(value)) text = value.cast<bool>() ? "true" : "false";
  else if (py::isinstance<py::str>(value)) text = value.cast<std::string>();
  else if (py::isinstance<py::int_>(value) || py::isinstance<py::float_>(value) ||
           PyNumber_Check(value.ptr()))
    text = py::repr(py::float_(py::reinterpret_borrow<py::object>(value))).cast<std::string>();
  else
    throw py::value_error("parameter '" + key.cast<std::string>() + "': value must be a number, bool or str, got " +
                          describe(value));
  return key.cast<std::string>() + "=" + text;
}

template <class Params, class Setter>
void applyParams(Params& params, const std::optional<py::dict>& dict, Setter&& set) {
  if (!dict) return;
  for (auto [k, v] : *dict) set(params, assignment(k, v));
}

std::size_t parseMemory(const py::object& obj) {
  if (py::isinstance<py::bool_>(obj)) throw py::value_error("max_memory must be a byte count (int) or a size such as '4G'");
  if (py::isinstance<py::int_>(obj)) {
    const long long v = obj.cast<long long>();
    if (v <= 0) throw py::value_error("max_memory must be positive, got " + std::to_string(v));
    return static_cast<std::size_t>(v);
  }
  if (py::isinstance<py::str>(obj)) {
    const std::string s = obj.cast<std::string>();
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    double mul = 1;
    std::string suffix(end);
    if (suffix == "K" || suffix == "k") mul = 1024.0;
    else if (suffix == "M" || suffix == "m") mul = 1024.0 * 1024;
    else if (suffix == "G" || suffix == "g") mul = 1024.0 * 1024 * 1024;
    else if (suffix == "T" || suffix == "t") mul = 1024.0 * 1024 * 1024 * 1024;
    else if (!suffix.empty() && suffix != "B") end = nullptr;
    if (end == nullptr || end == s.c_str() || !std::isfinite(v) || v <= 0)
      throw py::value_error("max_memory: expected a size such as 4G, 512M or 1000000, got '" + s + "'");
    return static_cast<std::size_t>(v * mul);
  }
  throw py::value_error("max_memory must be a byte count (int) or a size such as '4G', got " + describe(obj));
}

// ---------------------------------------------------------------------------------------------------
// Map

// A map and what is built on it lazily. `store` is owned through `owner` (a VoxelStore or a LiveMap's
// state). Engine work takes `mutex` with the GIL released.
struct MapData {
  std::shared_ptr<void> owner;
  VoxelStore* store = nullptr;
  std::string tree_type = "OcTree";
  double load_ms = 0.0, convert_ms = 0.0;
  std::mutex mutex;
  std::unique_ptr<ExactRayCaster> exact;
  std::unique_ptr<Visibility> scene;
  std::uint64_t scene_version = 0;
  std::unique_ptr<EmbreeRayCaster> embree;

  const VoxelStore& s() const { return *store; }
  // Callers hold `mutex`.
  const ExactRayCaster& exactCaster() {
    if (!exact) exact = std::make_unique<ExactRayCaster>(*store);
    else exact->update();
    return *exact;
  }
  const EmbreeRayCaster& embreeCaster() {
    if (!scene) {
      scene = std::make_unique<Visibility>(*store);
      scene_version = store->version();
      embree = std::make_unique<EmbreeRayCaster>(*store, *scene);
    } else if (scene_version != store->version()) {
      scene->update(*store);
      scene_version = store->version();
    }
    return *embree;
  }
};
using MapPtr = std::shared_ptr<MapData>;

MapPtr wrapStore(VoxelStore store) {
  auto owned = std::make_shared<VoxelStore>(std::move(store));
  auto d = std::make_shared<MapData>();
  d->store = owned.get();
  d->owner = owned;
  return d;
}

MapPtr loadMapPy(const std::filesystem::path& path, const py::object& max_memory, bool threaded) {
  LoadOptions lo;
  lo.max_memory_bytes = parseMemory(max_memory);
  std::optional<LoadedMap> m;
  {
    py::gil_scoped_release nogil;
    m.emplace(loadMap(path.string(), lo, threaded));
  }
  auto d = wrapStore(std::move(m->store));
  d->tree_type = m->tree_type;
  d->load_ms = m->load_ms;
  d->convert_ms = m->convert_ms;
  return d;
}

MapPtr fromPoints(const py::object& occupied, const py::object& free, double resolution) {
  if (!std::isfinite(resolution) || resolution < 0.001 || resolution > 10.0)
    throw py::value_error("resolution must be in [0.001, 10] m, got " + std::to_string(resolution));
  const Points occ = points(occupied, "occupied");
  requireFinite(occ, "occupied");
  std::optional<Points> fr;
  if (!free.is_none()) {
    fr = points(free, "free");
    requireFinite(*fr, "free");
  }
  VoxelStore store(resolution);
  auto index = [&](const Points& p, py::ssize_t i, const char* name) {
    bool inside = true;
    for (int k = 0; k < 3; ++k) inside = inside && std::abs(std::floor(p.at(i, k) / resolution)) < kOctomapKeyOffset;
    if (!inside)
      throw py::value_error(std::string(name) + " row " + std::to_string(i) +
                            " lies outside OctoMap's key range (|coordinate| < 32768 voxels)");
    return store.indexOf(Eigen::Vector3d(p.at(i, 0), p.at(i, 1), p.at(i, 2)));
  };
  std::vector<Index3> fv, ov;
  if (fr) {
    fv.reserve(static_cast<std::size_t>(fr->rows));
    for (py::ssize_t i = 0; i < fr->rows; ++i) fv.push_back(index(*fr, i, "free"));
  }
  ov.reserve(static_cast<std::size_t>(occ.rows));
  for (py::ssize_t i = 0; i < occ.rows; ++i) ov.push_back(index(occ, i, "occupied"));
  {
    py::gil_scoped_release nogil;
    for (const Index3& v : fv) store.setState(v, VoxelState::kFree);
    for (const Index3& v : ov) store.setState(v, VoxelState::kOccupied);  // occupied wins
    store.refreshExposed();
  }
  return wrapStore(std::move(store));
}

enum class Which { kOccupied, kFree };

py::array_t<double> voxelCentres(const MapPtr& d, Which which) {
  std::vector<Eigen::Vector3d> out;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    const VoxelStore& s = d->s();
    out.reserve(which == Which::kOccupied ? s.occupiedCount() : s.freeCount());
    for (const VoxelBlock& b : s.blocks()) {
      BlockMask m = b.occupied;
      if (which == Which::kFree)
        for (int w = 0; w < kMaskWords; ++w) m.words[w] = b.known.words[w] & ~b.occupied.words[w];
      m.forEachSet([&](int local) { out.push_back(s.centre(b.voxelIndex(local))); });
    }
  }
  return vec3Array(out);
}

py::array_t<double> exposedCentres(const MapPtr& d) {
  std::vector<Index3> v;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    v = d->s().exposedVoxels();
  }
  return centresArray(d->s(), v);
}

py::tuple bounds(const MapPtr& d) {
  Index3 lo, hi;
  const double r = d->s().resolution();
  if (!d->s().knownBounds(&lo, &hi)) return py::make_tuple(py::make_tuple(0.0, 0.0, 0.0), py::make_tuple(0.0, 0.0, 0.0));
  return py::make_tuple(py::make_tuple(lo.x() * r, lo.y() * r, lo.z() * r),
                        py::make_tuple((hi.x() + 1) * r, (hi.y() + 1) * r, (hi.z() + 1) * r));
}

py::dict counts(const MapPtr& d) {
  const VoxelStore& s = d->s();
  py::dict c;
  c["occupied_voxels"] = s.occupiedCount();
  c["free_voxels"] = s.freeCount();
  c["known_voxels"] = s.knownCount();
  c["exposed_voxels"] = s.exposedVoxels().size();
  c["blocks"] = s.blockCount();
  c["memory_bytes"] = s.memoryBytes();
  return c;
}

// ---------------------------------------------------------------------------------------------------
// Frontiers

struct Frontiers {
  std::string method;
  py::object p, n, s, f_grad, length, parent_length, is_floor, segment, nvx;
  py::dict stages, stage_counts, counts;
  double total_ms = 0.0;
  // What to_dict() needs.
  std::shared_ptr<const FrontierResult> sf;
  std::shared_ptr<const FreeSpaceResult> ff;
  PipelineParams sf_params;
  FreeSpaceParams ff_params;
  MapPtr map;
};

void fillStages(Frontiers& f, const std::vector<StageRecord>& stages) {
  for (const StageRecord& r : stages) {
    f.stages[py::str(r.name)] = r.ms;
    f.stage_counts[py::str(r.name)] = r.count;
  }
}

Frontiers makeSurfaceFrontiers(std::shared_ptr<const FrontierResult> r, const PipelineParams& params, MapPtr map) {
  Frontiers f;
  f.method = "sf";
  const auto& reps = r->representatives;
  const std::size_t n = reps.size();
  auto p = makeArray<double>(n, 3), nn = makeArray<double>(n, 3), s = makeArray<double>(n, 3),
       g = makeArray<double>(n, 3);
  auto len = makeArray<double>(n), plen = makeArray<double>(n);
  auto fl = makeArray<bool>(n);
  auto seg = makeArray<std::int64_t>(n);
  auto pm = p.mutable_unchecked<2>(), nm = nn.mutable_unchecked<2>(), sm = s.mutable_unchecked<2>(),
       gm = g.mutable_unchecked<2>();
  auto lm = len.mutable_unchecked<1>(), plm = plen.mutable_unchecked<1>();
  auto flm = fl.mutable_unchecked<1>();
  auto sgm = seg.mutable_unchecked<1>();
  for (std::size_t i = 0; i < n; ++i) {
    const auto ii = static_cast<py::ssize_t>(i);
    for (int k = 0; k < 3; ++k) {
      pm(ii, k) = reps[i].p[k];
      nm(ii, k) = reps[i].n[k];
      sm(ii, k) = reps[i].s[k];
      gm(ii, k) = reps[i].f_grad[k];
    }
    lm(ii) = reps[i].length;
    plm(ii) = reps[i].parent_length;
    flm(ii) = reps[i].is_floor;
    sgm(ii) = reps[i].segment;
  }
  f.p = p; f.n = nn; f.s = s; f.f_grad = g; f.length = len; f.parent_length = plen; f.is_floor = fl; f.segment = seg;
  f.nvx = py::none();
  fillStages(f, r->stages);
  f.total_ms = r->total_ms;
  f.counts["exposed_voxels"] = r->normals.voxels.size();
  f.counts["edge_voxels"] = r->edges.voxels.size();
  f.counts["frontier_voxels"] = r->frontier.voxels.size();
  f.counts["thinned_voxels"] = r->thinned.voxels.size();
  f.counts["contours"] = r->contours.size();
  f.counts["segments"] = r->segments.size();
  f.counts["representatives"] = n;
  f.sf = std::move(r);
  f.sf_params = params;
  f.map = std::move(map);
  return f;
}

Frontiers makeFreeSpaceFrontiers(std::shared_ptr<const FreeSpaceResult> r, const FreeSpaceParams& params, MapPtr map) {
  Frontiers f;
  f.method = "ff";
  const std::size_t n = r->patches.size();
  auto p = makeArray<double>(n, 3), nn = makeArray<double>(n, 3);
  auto nvx = makeArray<std::int64_t>(n);
  auto pm = p.mutable_unchecked<2>(), nm = nn.mutable_unchecked<2>();
  auto vm = nvx.mutable_unchecked<1>();
  for (std::size_t i = 0; i < n; ++i) {
    const auto ii = static_cast<py::ssize_t>(i);
    for (int k = 0; k < 3; ++k) {
      pm(ii, k) = r->patches[i].p[k];
      nm(ii, k) = r->patches[i].n[k];
    }
    vm(ii) = r->patches[i].nvx;
  }
  f.p = p; f.n = nn; f.nvx = nvx;
  f.s = f.f_grad = f.length = f.parent_length = f.is_floor = f.segment = py::none();
  fillStages(f, r->stages);
  f.total_ms = r->total_ms;
  f.counts["free_voxels"] = map->s().freeCount();
  f.counts["frontier_voxels"] = r->frontier.size();
  f.counts["patches"] = n;
  f.ff = std::move(r);
  f.ff_params = params;
  f.map = std::move(map);
  return f;
}

PipelineParams pipelineParams(const std::optional<py::dict>& params) {
  PipelineParams p;
  applyParams(p, params, [](PipelineParams& q, const std::string& a) { setPipelineParam(q, a); });
  p.validate();
  return p;
}

FreeSpaceParams freeSpaceParams(const std::optional<py::dict>& params) {
  FreeSpaceParams p;
  if (!params) return p;
  for (auto [k, v] : *params) {
    const std::string name = py::isinstance<py::str>(k) ? k.cast<std::string>() : std::string();
    if (name != "cluster.radius_m" && name != "ff.radius_m")
      throw py::value_error("unknown parameter '" + (name.empty() ? std::string(py::str(k)) : name) +
                            "' for method 'ff' (its one parameter is 'cluster.radius_m')");
    const std::string a = assignment(k, v);
    const double x = std::strtod(a.c_str() + a.find('=') + 1, nullptr);
    p.cluster.radius_m = x;
  }
  return p;
}

Frontiers frontiersPy(const MapPtr& d, const std::string& method, const std::optional<py::dict>& params, bool threaded) {
  if (method == "sf") {
    const PipelineParams p = pipelineParams(params);
    std::shared_ptr<FrontierResult> r;
    {
      py::gil_scoped_release nogil;
      std::lock_guard lock(d->mutex);
      r = std::make_shared<FrontierResult>(Pipeline(p).run(d->s(), threaded));
    }
    return makeSurfaceFrontiers(std::move(r), p, d);
  }
  if (method == "ff") {
    const FreeSpaceParams p = freeSpaceParams(params);
    std::shared_ptr<FreeSpaceResult> r;
    {
      py::gil_scoped_release nogil;
      std::lock_guard lock(d->mutex);
      r = std::make_shared<FreeSpaceResult>(runFreeSpacePipeline(d->s(), p, threaded));
    }
    return makeFreeSpaceFrontiers(std::move(r), p, d);
  }
  throw py::value_error("method must be 'sf' or 'ff', got '" + method + "'");
}

py::object frontiersToDict(const Frontiers& f) {
  if (f.sf) return toPython(frontierResultJson(*f.sf, f.map->s(), f.sf_params));
  return toPython(freeSpaceResultJson(*f.ff, f.map->s(), f.ff_params));
}

py::array_t<double> frontierVoxels(const Frontiers& f, const std::string& stage) {
  if (f.sf) {
    if (stage == "exposed") return centresArray(f.map->s(), f.sf->normals.voxels);
    if (stage == "edges") return centresArray(f.map->s(), f.sf->edges.voxels);
    if (stage == "frontier") return centresArray(f.map->s(), f.sf->frontier.voxels);
    if (stage == "thinned") return centresArray(f.map->s(), f.sf->thinned.voxels);
    throw py::value_error("stage must be 'exposed', 'edges', 'frontier' or 'thinned', got '" + stage + "'");
  }
  if (stage == "frontier") return centresArray(f.map->s(), f.ff->frontier);
  throw py::value_error("method 'ff' has only the stage 'frontier', got '" + stage + "'");
}

py::list frontierContours(const Frontiers& f) {
  py::list out;
  if (!f.sf) return out;
  for (const Contour& c : f.sf->contours) out.append(centresArray(f.map->s(), c.voxels));
  return out;
}

// ---------------------------------------------------------------------------------------------------
// cast_rays

// The arrays of a cast_rays call as a RayBatchView: float32 and float64 arrays are read in place,
// anything else (and data whose strides are no whole elements, or that is misaligned) from a
// converted copy, which the struct holds with the caller's arrays.
struct RayArrays {
  Points origins;
  Points directions;
  py::object ranges;  // the (N,) max_range array read (null for a scalar)
  py::array copies[2];
  RayBatchView view;
};

// `p`'s rows as RayPoints: in place where they can be, else from a C-contiguous copy held in `copy`.
RayPoints rayPoints(const Points& p, py::array* copy) {
  const py::ssize_t item = p.is_float ? 4 : 8;
  const char* data = p.data;
  py::ssize_t row = p.stride0, coord = p.stride1;
  if (reinterpret_cast<std::uintptr_t>(data) % item != 0 || row % item != 0 || coord % item != 0) {
    *copy = py::array(p.array.attr("astype")(p.is_float ? py::dtype::of<float>() : py::dtype::of<double>(),
                                             "order"_a = "C"));
    data = static_cast<const char*>(copy->data());
    row = 3 * item;
    coord = item;
  }
  RayPoints r;
  if (p.is_float) {
    r.f32 = reinterpret_cast<const float*>(data);
  } else {
    r.f64 = reinterpret_cast<const double*>(data);
  }
  r.row_stride = row / item;
  r.coord_stride = coord / item;
  return r;
}

// Reads origins, directions and max_range, checking shapes and dtypes (ValueError naming the
// argument) and a NaN scalar max_range; the values are checked by checkRayValues.
RayArrays rayArrays(const py::object& origins, const py::object& directions, const py::object& max_range) {
  RayArrays a;
  a.origins = points(origins, "origins");
  a.directions = points(directions, "directions");
  if (a.origins.rows != a.directions.rows)
    throw py::value_error("origins and directions must have the same number of rows, got " +
                          std::to_string(a.origins.rows) + " and " + std::to_string(a.directions.rows));
  const py::ssize_t n = a.origins.rows;
  RayBatchView& v = a.view;
  v.count = static_cast<std::size_t>(n);
  v.origins = rayPoints(a.origins, &a.copies[0]);
  v.directions = rayPoints(a.directions, &a.copies[1]);
  auto nan_scalar = [] { return py::value_error("max_range is NaN (use -1 or inf for no limit)"); };
  if (py::isinstance<py::float_>(max_range) || py::isinstance<py::int_>(max_range)) {
    v.max_range = max_range.cast<double>();
    if (std::isnan(v.max_range)) throw nan_scalar();
    return a;
  }
  const std::string need = "max_range must be a number or an (N,) float array, got " + describe(max_range);
  if (py::isinstance<py::array>(max_range)) {
    const char kind = py::reinterpret_borrow<py::array>(max_range).dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u') throw py::value_error(need);
  }
  // float64 arrays stay as they are (any strides); other numbers are converted.
  auto r = py::array_t<double, py::array::forcecast>::ensure(max_range);
  if (!r) {
    PyErr_Clear();
    throw py::value_error(need);
  }
  if (r.ndim() == 0) {
    v.max_range = *r.data();
    if (std::isnan(v.max_range)) throw nan_scalar();
    return a;
  }
  if (r.ndim() != 1 || r.shape(0) != n)
    throw py::value_error("max_range must be a number or an (N,) array with N = " + std::to_string(n) +
                          " (the rows of origins), got " + describe(max_range));
  if (reinterpret_cast<std::uintptr_t>(r.data()) % sizeof(double) != 0 || r.strides(0) % sizeof(double) != 0)
    r = py::array_t<double, py::array::forcecast>(r.attr("astype")(py::dtype::of<double>(), "order"_a = "C"));
  v.max_ranges = r.data();
  v.max_range_stride = r.strides(0) / static_cast<py::ssize_t>(sizeof(double));
  a.ranges = r;
  return a;
}

// The ValueError of a batch's bad origin (the first row holding one) or else its bad direction.
[[noreturn]] void throwRayValues(const RayBatchError& e) {
  const bool origin = e.badOrigin() != RayBatchError::kNone;
  throw py::value_error(std::string(origin ? "origins" : "directions") + " row " +
                        std::to_string(origin ? e.badOrigin() : e.badDirection()) +
                        " holds a NaN or an infinity (or a value beyond float32's range)");
}

// The first ray whose max_range is NaN, or -1 (in parallel; GIL released by the caller).
py::ssize_t firstNanRange(const RayBatchView& v) {
  if (v.max_ranges == nullptr) return -1;
  std::atomic<py::ssize_t> first{std::numeric_limits<py::ssize_t>::max()};
  parallelFor(tbb::blocked_range<std::size_t>(0, v.count, 16384), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      if (std::isnan(v.maxRange(i))) {
        py::ssize_t cur = first.load();
        while (static_cast<py::ssize_t>(i) < cur && !first.compare_exchange_weak(cur, static_cast<py::ssize_t>(i))) {
        }
        return;
      }
    }
  });
  const py::ssize_t f = first.load();
  return f == std::numeric_limits<py::ssize_t>::max() ? -1 : f;
}

// ValueError for a NaN max_range row, or for the NaN or infinite coordinates that the casters reject
// (origins before directions before max_range) when `check_points`; cast_rays leaves those to castRays,
// which finds them in its own pass over the rays.
void checkRayValues(const RayBatchView& v, bool check_points) {
  py::ssize_t bad_range;
  {
    py::gil_scoped_release nogil;
    bad_range = firstNanRange(v);
  }
  if (check_points || bad_range >= 0) {
    try {
      py::gil_scoped_release nogil;
      checkRayBatch(v);
    } catch (const RayBatchError& e) {
      throwRayValues(e);
    }
  }
  if (bad_range >= 0)
    throw py::value_error("max_range row " + std::to_string(bad_range) + " is NaN (use -1 or inf for no limit)");
}

// The arguments packed into castRay queries, checked as cast_rays checks them.
std::vector<RayQuery> rayQueries(const py::object& origins, const py::object& directions, const py::object& max_range) {
  const RayArrays a = rayArrays(origins, directions, max_range);
  checkRayValues(a.view, true);
  const RayBatchView& v = a.view;
  std::vector<RayQuery> q(v.count);
  py::gil_scoped_release nogil;
  parallelFor(tbb::blocked_range<std::size_t>(0, v.count, 8192), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) q[i] = {v.origins.at(i), v.directions.at(i), v.maxRange(i)};
  });
  return q;
}

py::tuple answersToArrays(const std::vector<RayAnswer>& a) {
  const std::size_t n = a.size();
  auto hit = makeArray<bool>(n);
  auto end = makeArray<float>(n, 3);
  bool* h = hit.mutable_data();
  float* e = end.mutable_data();
  {
    py::gil_scoped_release nogil;
    parallelFor(tbb::blocked_range<std::size_t>(0, n, 16384), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        h[i] = a[i].hit;
        e[3 * i] = a[i].end.x();
        e[3 * i + 1] = a[i].end.y();
        e[3 * i + 2] = a[i].end.z();
      }
    });
  }
  return py::make_tuple(hit, end);
}

void checkBackend(const std::string& backend, bool ignore_unknown) {
  if (backend != "exact" && backend != "embree")
    throw py::value_error("backend must be 'exact' or 'embree', got '" + backend + "'");
  if (backend == "embree" && !ignore_unknown)
    throw py::value_error("backend 'embree' answers occupancy-only queries: it needs ignore_unknown=True");
}

// cast_rays: the rays read in place from the arrays, the answers written into the arrays returned.
py::tuple castRaysPy(const MapPtr& d, const py::object& origins, const py::object& directions,
                     const py::object& max_range, bool ignore_unknown, const std::string& backend) {
  checkBackend(backend, ignore_unknown);
  const RayArrays a = rayArrays(origins, directions, max_range);
  checkRayValues(a.view, false);
  auto hit = makeArray<bool>(a.view.count);
  auto end = makeArray<float>(a.view.count, 3);
  RayAnswerView answers;
  answers.hit = hit.mutable_data();
  answers.end = end.mutable_data();
  try {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    if (backend == "embree") {
      d->embreeCaster().castRays(a.view, answers, ignore_unknown);
    } else {
      d->exactCaster().castRays(a.view, answers, ignore_unknown);
    }
  } catch (const RayBatchError& e) {
    throwRayValues(e);
  }
  return py::make_tuple(hit, end);
}

py::tuple castRayPy(const MapPtr& d, const py::object& origin, const py::object& direction, double max_range,
                    bool ignore_unknown) {
  const Eigen::Vector3d o = point3(origin, "origin"), dir = point3(direction, "direction");
  if (std::isnan(max_range)) throw py::value_error("max_range is NaN (use -1 or inf for no limit)");
  octomap::point3d end(0, 0, 0);
  bool hit;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    hit = d->exactCaster().castRay(octomap::point3d(o.x(), o.y(), o.z()), octomap::point3d(dir.x(), dir.y(), dir.z()),
                                   end, ignore_unknown, max_range);
  }
  return py::make_tuple(hit, py::make_tuple(end.x(), end.y(), end.z()));
}

// OctoMap's own OcTree::castRay, ray by ray, on `tree` (the reference the tests compare with).
py::tuple octreeCast(const octomap::OcTree& tree, const std::vector<RayQuery>& q, bool ignore_unknown) {
  std::vector<RayAnswer> a(q.size());
  {
    py::gil_scoped_release nogil;
    parallelFor(tbb::blocked_range<std::size_t>(0, q.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        octomap::point3d end(0, 0, 0);
        a[i].hit = tree.castRay(toPoint3d(q[i].origin), toPoint3d(q[i].direction), end, ignore_unknown, q[i].max_range);
        a[i].end = toEigen(end);
      }
    });
  }
  return answersToArrays(a);
}

py::tuple octomapCastRaysMap(const MapPtr& d, const py::object& origins, const py::object& directions,
                             const py::object& max_range, bool ignore_unknown) {
  const std::vector<RayQuery> q = rayQueries(origins, directions, max_range);
  std::unique_ptr<octomap::OcTree> tree;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    tree = toOctree(d->s());
  }
  return octreeCast(*tree, q, ignore_unknown);
}

py::tuple octomapCastRaysFile(const std::filesystem::path& path, const py::object& origins,
                              const py::object& directions, const py::object& max_range, bool ignore_unknown) {
  const std::vector<RayQuery> q = rayQueries(origins, directions, max_range);
  std::unique_ptr<octomap::AbstractOccupancyOcTree> t;
  {
    py::gil_scoped_release nogil;
    t = readOctree(path.string());
  }
  const auto* tree = dynamic_cast<const octomap::OcTree*>(t.get());
  if (tree == nullptr) throw py::value_error(path.string() + ": not an OcTree (" + t->getTreeType() + ")");
  return octreeCast(*tree, q, ignore_unknown);
}

// Seconds per castRays call on queries packed beforehand (the C++ side of the throughput comparison):
// the best of `repeats`.
double cxxCastRaysSeconds(const MapPtr& d, const py::object& origins, const py::object& directions,
                          const py::object& max_range, bool ignore_unknown, const std::string& backend, int repeats) {
  checkBackend(backend, ignore_unknown);
  const std::vector<RayQuery> q = rayQueries(origins, directions, max_range);
  py::gil_scoped_release nogil;
  std::lock_guard lock(d->mutex);
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < std::max(1, repeats); ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<RayAnswer> a = backend == "embree" ? d->embreeCaster().castRays(q, ignore_unknown)
                                                   : d->exactCaster().castRays(q, ignore_unknown);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::min(best, s);
    if (a.size() != q.size()) std::abort();
  }
  return best;
}

// ---------------------------------------------------------------------------------------------------
// next best view

py::dict nextBestView(const MapPtr& d, const py::object& pose, const std::string& method, std::uint64_t seed,
                      const std::optional<py::dict>& params, const std::optional<py::dict>& pipeline_params,
                      bool threaded) {
  if (method != "sf" && method != "ff") throw py::value_error("method must be 'sf' or 'ff', got '" + method + "'");
  std::vector<double> v;
  try {
    v = pose.cast<std::vector<double>>();
  } catch (const py::cast_error&) {
    throw py::value_error("pose must be 4 numbers (x, y, z, yaw): metres and radians, got " + describe(pose));
  }
  if (v.size() != 4) throw py::value_error("pose must be 4 numbers (x, y, z, yaw), got " + std::to_string(v.size()));
  for (double x : v)
    if (!std::isfinite(x)) throw py::value_error("pose holds a NaN or an infinity");
  RobotPose rp;
  rp.position_m = Eigen::Vector3d(v[0], v[1], v[2]);
  rp.yaw_rad = v[3];
  NbvParams np;
  applyParams(np, params, [](NbvParams& q, const std::string& a) { setNbvParam(q, a); });
  np.validate();
  const PipelineParams pp = pipelineParams(pipeline_params);
  nlohmann::json j;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(d->mutex);
    NbvDecision dec = decideNextBestView(d->s(), rp, method == "sf" ? NbvMethod::kSurface : NbvMethod::kFreeSpace,
                                         np, seed, threaded, pp);
    const std::vector<ViewTarget> targets = method == "sf" ? representativeTargets(d->s(), dec.frontiers.representatives)
                                                           : patchTargets(dec.free_space.patches);
    j = nbvResultJson(dec.plan, targets, rp, np, method, seed);
    j["timings_ms"]["detection"] = dec.detection_ms;
    j["timings_ms"]["decision"] = dec.total_ms;
  }
  py::dict out = toPython(j);
  // numpy arrays where the content is one: view positions, the best view's path, the targets.
  py::module_ np_mod = py::module_::import("numpy");
  auto asArray = [&](const py::object& o, int cols) {
    py::object a = np_mod.attr("asarray")(o, "dtype"_a = "float64");
    return a.attr("reshape")(-1, cols);
  };
  py::list positions, yaws;
  for (auto view : out["views"].cast<py::list>()) {
    py::dict vd = view.cast<py::dict>();
    vd["position"] = np_mod.attr("asarray")(vd["position"], "dtype"_a = "float64");
    if (vd.contains("path")) vd["path"] = asArray(vd["path"], 2);
    positions.append(vd["position"]);
    yaws.append(vd["yaw"]);
  }
  out["positions"] = asArray(positions, 3);
  out["yaws"] = np_mod.attr("asarray")(yaws, "dtype"_a = "float64");
  py::list views = out["views"].cast<py::list>();
  out["path"] = views.size() > 0 ? views[0].cast<py::dict>()["path"] : asArray(py::list(), 2);
  py::list rp_list;
  for (auto r : out["representatives"].cast<py::list>()) rp_list.append(r.cast<py::dict>()["p"]);
  out["target_positions"] = asArray(rp_list, 3);
  return out;
}

// ---------------------------------------------------------------------------------------------------
// missions

struct Mission {
  py::dict summary;
  py::array_t<double> trajectory;  // (M, 4): time_s, x, y, yaw
  py::array_t<double> distance, coverage;
  py::object final_map;
  std::string steps_csv, trajectory_csv;
};

Mission explorePy(const std::string& world_name, const std::string& method, std::uint64_t seed,
                  const std::optional<py::dict>& params, const py::object& progress,
                  const std::optional<std::string>& cache_dir, bool threaded) {
  MissionParams mp;
  mp.method = parseMethod(method);
  mp.seed = seed;
  mp.threaded = threaded;
  applyParams(mp, params, [](MissionParams& q, const std::string& a) { setMissionParam(q, a); });
  mp.validate();
  if (!progress.is_none() && !PyCallable_Check(progress.ptr()))
    throw py::value_error("progress must be None or a callable taking one dict, got " + describe(progress));
  MissionResult result;
  Mapper final_map;
  nlohmann::json summary;
  {
    py::gil_scoped_release nogil;
    const World world = loadMissionWorld(world_name);
    const auto t0 = std::chrono::steady_clock::now();
    const WorldTracer tracer(world.mesh);
    GroundTruthParams gp = mp.groundTruth();
    gp.cache_dir = cache_dir ? *cache_dir : defaultCacheDir();
    const GroundTruth truth(world, tracer, gp, mp.threaded);
    MissionProgress cb;
    if (!progress.is_none()) {
      cb = [&progress](const StepRecord& s, const MissionResult& r) {
        py::gil_scoped_acquire gil;
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
        py::dict d;
        d["step"] = s.step;
        d["coverage"] = s.coverage;
        d["distance_m"] = s.distance_m;
        d["time_s"] = s.time_s;
        d["active_targets"] = s.active_targets;
        d["unresolvable"] = r.unresolvable_count;
        d["views"] = s.views;
        progress(d);
      };
    }
    result = runMission(world, tracer, truth, mp, cb, &final_map);
    summary = missionSummaryJson(result, mp);
    summary["wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  Mission m;
  m.summary = toPython(summary);
  const std::size_t n = result.trajectory.size();
  m.trajectory = makeArray<double>(n, 4);
  m.distance = makeArray<double>(n);
  m.coverage = makeArray<double>(n);
  auto t = m.trajectory.mutable_unchecked<2>();
  auto dm = m.distance.mutable_unchecked<1>();
  auto cm = m.coverage.mutable_unchecked<1>();
  for (std::size_t i = 0; i < n; ++i) {
    const auto ii = static_cast<py::ssize_t>(i);
    const TrajectoryPoint& p = result.trajectory[i];
    t(ii, 0) = p.time_s;
    t(ii, 1) = p.pose.x();
    t(ii, 2) = p.pose.y();
    t(ii, 3) = p.pose.z();
    dm(ii) = p.distance_m;
    cm(ii) = p.coverage;
  }
  m.steps_csv = missionStepsCsv(result, mp);
  m.trajectory_csv = missionTrajectoryCsv(result);
  m.final_map = py::cast(wrapStore(final_map.store()));
  return m;
}

// ---------------------------------------------------------------------------------------------------
// LiveMap

struct LiveState {
  LiveState(double res, bool sf, const PipelineParams& p, const FreeSpaceParams& f)
      : live(res), surface(sf), tracker(p), ff_tracker(f) {}
  LiveMap live;
  bool surface;  // the method: surface frontiers, else the free-space baseline
  SurfaceFrontierTracker tracker;
  FreeSpaceFrontierTracker ff_tracker;
};

struct PyLiveMap {
  std::shared_ptr<LiveState> state;
  MapPtr map;
};

PyLiveMap makeLiveMap(double resolution, const std::optional<py::dict>& params, const std::string& method) {
  if (!std::isfinite(resolution)) throw py::value_error("resolution must be finite");
  if (method != "sf" && method != "ff") throw py::value_error("method must be 'sf' or 'ff', got '" + method + "'");
  const bool sf = method == "sf";
  const PipelineParams p = sf ? pipelineParams(params) : PipelineParams{};
  const FreeSpaceParams f = sf ? FreeSpaceParams{} : freeSpaceParams(params);
  PyLiveMap m;
  m.state = std::make_shared<LiveState>(resolution, sf, p, f);
  m.map = std::make_shared<MapData>();
  m.map->owner = m.state;
  m.map->store = const_cast<VoxelStore*>(&m.state->live.store());
  return m;
}

py::dict insertPointCloud(PyLiveMap& m, const py::object& pts, const py::object& origin, double max_range,
                          bool threaded) {
  const Points p = points(pts, "points");
  requireFinite(p, "points");
  const Eigen::Vector3d o = point3(origin, "origin");
  if (std::isnan(max_range)) throw py::value_error("max_range is NaN (use -1 for no limit)");
  octomap::Pointcloud cloud;
  cloud.reserve(static_cast<std::size_t>(p.rows));
  for (py::ssize_t i = 0; i < p.rows; ++i)
    cloud.push_back(static_cast<float>(p.at(i, 0)), static_cast<float>(p.at(i, 1)), static_cast<float>(p.at(i, 2)));
  InsertStats ins;
  FrontierUpdate u;
  FreeSpaceUpdate fu;
  LiveState& st = *m.state;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(m.map->mutex);
    ins = st.live.insertPointCloud(cloud, octomap::point3d(o.x(), o.y(), o.z()), max_range, threaded);
    if (st.surface) {
      u = st.tracker.update(st.live.store(), threaded);
    } else {
      fu = st.ff_tracker.update(st.live.store(), threaded);
    }
  }
  py::dict d;
  auto ids = [](const std::vector<std::uint64_t>& v) {
    auto a = makeArray<std::uint64_t>(v.size());
    std::copy(v.begin(), v.end(), a.mutable_data());
    return a;
  };
  const std::vector<StageRecord>& stage_list = st.surface ? u.stages : fu.stages;
  d["added"] = ids(st.surface ? u.added : fu.added);
  d["removed"] = ids(st.surface ? u.removed : fu.removed);
  d["full"] = st.surface ? u.full : fu.full;
  d["changed_blocks"] = st.surface ? u.changed_blocks : fu.changed_blocks;
  if (st.surface) {
    d["recomputed_blocks"] = u.recomputed_blocks;
    d["rethinned_voxels"] = u.rethinned_voxels;
    d["recomputed_contours"] = u.recomputed_contours;
    d["representatives"] = st.tracker.result().representatives.size();
  } else {
    d["redetected_blocks"] = fu.redetected_blocks;
    d["reclustered_tiles"] = fu.reclustered_tiles;
    d["patches"] = st.ff_tracker.patchCount();
  }
  py::dict stages, stage_counts;
  for (const StageRecord& r : stage_list) {
    stages[py::str(r.name)] = r.ms;
    stage_counts[py::str(r.name)] = r.count;
  }
  d["stages"] = stages;
  d["stage_counts"] = stage_counts;
  d["frontier_ms"] = st.surface ? u.total_ms : fu.total_ms;
  d["points"] = ins.points;
  d["insert_ms"] = ins.insert_ms;
  d["sync_ms"] = ins.sync.sync_ms + ins.sync.refresh_ms;
  d["changed_voxels"] = ins.sync.changed_voxels;
  return d;
}

py::tuple liveFrontiers(PyLiveMap& m) {
  std::shared_ptr<FrontierResult> r;
  std::shared_ptr<FreeSpaceResult> f;
  std::vector<std::uint64_t> ids;
  MapPtr snap;
  const LiveState& st = *m.state;
  {
    py::gil_scoped_release nogil;
    std::lock_guard lock(m.map->mutex);
    if (st.surface) {
      r = std::make_shared<FrontierResult>(st.tracker.result());
      ids = st.tracker.representativeIds();
    } else {
      f = std::make_shared<FreeSpaceResult>(st.ff_tracker.result());
      ids = st.ff_tracker.patchIds();
    }
    // The frontiers refer to a snapshot of the store, so that later inserts do not change to_dict().
    snap = wrapStore(st.live.store());
  }
  auto a = makeArray<std::uint64_t>(ids.size());
  std::copy(ids.begin(), ids.end(), a.mutable_data());
  if (!st.surface) return py::make_tuple(makeFreeSpaceFrontiers(std::move(f), st.ff_tracker.params(), snap), a);
  return py::make_tuple(makeSurfaceFrontiers(std::move(r), st.tracker.params(), snap), a);
}

// ---------------------------------------------------------------------------------------------------
// parameters and threads

template <class Params>
py::list paramTable(const std::vector<ParamSpec<Params>>& table) {
  const Params defaults{};
  py::list out;
  for (const auto& p : table) {
    py::dict d;
    d["name"] = p.name;
    d["unit"] = p.unit;
    d["min"] = p.min;
    d["max"] = p.max;
    d["integer"] = p.integer;
    d["reason"] = p.reason;
    if (p.choices.empty()) d["default"] = p.get(defaults);
    else {
      d["default"] = paramText(p.get(defaults), p.choices);
      d["choices"] = p.choices;
    }
    out.append(d);
  }
  return out;
}

std::unique_ptr<tbb::global_control> g_threads;

void setNumThreads(int n) {
  if (n < 0) throw py::value_error("threads must be >= 0 (0: all cores), got " + std::to_string(n));
  g_threads.reset();
  if (n > 0) g_threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, n);
}

}  // namespace
}  // namespace surfront::python

PYBIND11_MODULE(_surfront, m) {
  using namespace surfront;
  using namespace surfront::python;
  m.doc() = "surfront: surface-frontier exploration engine (maps, frontiers, batched castRay, next best view, missions)";

  g_error = PyErr_NewExceptionWithDoc("surfront.Error",
                                      "Base of surfront's own errors (other than OSError and ValueError).",
                                      PyExc_RuntimeError, nullptr);
  g_limit_error = PyErr_NewExceptionWithDoc(
      "surfront.LimitError", "A request would exceed a resource limit (the memory budget, max_memory).", g_error, nullptr);
  m.add_object("Error", py::handle(g_error));
  m.add_object("LimitError", py::handle(g_limit_error));
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const IoError& e) {
      // OSError(errno, what, path): Python makes it FileNotFoundError (ENOENT) or PermissionError
      // (EACCES) where that is the cause; EIO for a file that is there but bad.
      std::string what = e.what();
      const std::string prefix = e.path() + ": ";
      if (what.rfind(prefix, 0) == 0) what = what.substr(prefix.size());
      std::error_code ec;
      const std::filesystem::path path(e.path());
      int code = EIO;
      if (!std::filesystem::exists(path, ec)) {
        code = ENOENT;
      } else if (::access(e.path().c_str(), R_OK) != 0) {
        code = EACCES;
      }
      PyErr_SetObject(PyExc_OSError, py::make_tuple(code, what, e.path()).ptr());
    } catch (const ParameterError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const LimitError& e) {
      PyErr_SetString(g_limit_error, e.what());
    } catch (const Error& e) {
      PyErr_SetString(g_error, e.what());
    }
  });

  m.def("load_map", &loadMapPy, "path"_a, "max_memory"_a = py::int_(kDefaultMaxMemoryBytes), "threaded"_a = true,
        R"doc(Load an OctoMap .bt or .ot file into a Map.

path: str or os.PathLike. max_memory: the budget for the expanded map, in bytes (int) or a size
such as "4G" or "512M" (default 4 GiB, as the command line's --max-memory).

Raises OSError (with .filename) for a missing, unreadable or malformed file, surfront.LimitError
when the map would exceed max_memory (before anything is allocated), ValueError for a bad max_memory.)doc");

  py::class_<MapData, MapPtr>(m, "Map", R"doc(A voxel map (surfront's VoxelStore): 8^3 blocks of Unknown, Free and occupied voxels.

Make one with surfront.load_map(path) or Map.from_points(occupied, free, resolution); LiveMap.map,
Mission.final_map are Maps too. Coordinates are metres; voxel centres are (index + 0.5) * resolution.)doc")
      .def_static("from_points", &fromPoints, "occupied"_a, "free"_a = py::none(), "resolution"_a = 0.1,
                  R"doc(A map made from points: the voxels holding `free` points are Free, those holding `occupied`
points occupied (occupied wins), everything else Unknown.

occupied, free: (N, 3) float arrays (metres); free may be None. resolution: voxel edge in metres,
[0.001, 10]. ValueError for a bad shape or dtype, NaN/inf coordinates, points outside OctoMap's key range.)doc")
      .def_property_readonly("resolution", [](const MapPtr& d) { return d->s().resolution(); }, "Voxel edge, metres.")
      .def_property_readonly("bounds", &bounds,
                             "((xmin, ymin, zmin), (xmax, ymax, zmax)): the box of the known voxels, metres "
                             "(voxel faces, as `surfront info`); zeros for an empty map.")
      .def_property_readonly("counts", &counts,
                             "dict: occupied_voxels, free_voxels, known_voxels, exposed_voxels, blocks, memory_bytes.")
      .def_property_readonly("occupied_count", [](const MapPtr& d) { return d->s().occupiedCount(); })
      .def_property_readonly("free_count", [](const MapPtr& d) { return d->s().freeCount(); })
      .def_property_readonly("exposed_count", [](const MapPtr& d) { return d->s().exposedVoxels().size(); })
      .def_property_readonly("block_count", [](const MapPtr& d) { return d->s().blockCount(); })
      .def_property_readonly("tree_type", [](const MapPtr& d) { return d->tree_type; },
                             "The OctoMap tree type the map was read from ('OcTree' for maps made in Python).")
      .def_property_readonly("load_ms", [](const MapPtr& d) { return d->load_ms; })
      .def_property_readonly("convert_ms", [](const MapPtr& d) { return d->convert_ms; })
      .def("occupied", [](const MapPtr& d) { return voxelCentres(d, Which::kOccupied); },
           "(N, 3) float64 array: the centres of the occupied voxels (block order).")
      .def("free", [](const MapPtr& d) { return voxelCentres(d, Which::kFree); },
           "(N, 3) float64 array: the centres of the Free voxels (block order).")
      .def("exposed", &exposedCentres,
           "(N, 3) float64 array: the centres of the exposed voxels (occupied, with a face neighbour not "
           "occupied), in the order the pipeline reads them.")
      .def("save", [](const MapPtr& d, const std::filesystem::path& path) {
             py::gil_scoped_release nogil;
             std::lock_guard lock(d->mutex);
             writeBt(d->s(), path.string());
           }, "path"_a,
           "Write the map as an OctoMap .bt file (atomically). OSError naming the path when it cannot.")
      .def("frontiers", &frontiersPy, "method"_a = "sf", "params"_a = py::none(), "threaded"_a = true,
           R"doc(Detect frontiers: method "sf" (surface frontiers, the seven-stage pipeline) or "ff" (the
free-space baseline: free voxels next to Unknown, clustered into patches).

params: dict keyed by the names `surfront frontiers --set` takes, e.g. {"edges.theta_gap_rad": 0.5}
(see surfront.pipeline_params()); for "ff" only {"cluster.radius_m": r}. ValueError naming the
parameter for an unknown name or a value out of range (never clamped). Returns a Frontiers.)doc")
      .def("cast_rays", &castRaysPy, "origins"_a, "directions"_a, "max_range"_a = -1.0, "ignore_unknown"_a = false,
           "backend"_a = "exact",
           R"doc(OctoMap's OcTree::castRay for every ray, in parallel, with the GIL released.

origins, directions: (N, 3) float32 or float64 arrays, read in place whatever their strides (other
dtypes, and misaligned data, are converted first). Directions need not be unit length. max_range: a
number or an (N,) array, metres (float64 read in place); <= 0 or inf means unlimited.
ignore_unknown: as castRay's ignoreUnknownCells (False: an Unknown cell stops the ray).
backend: "exact" (the same cells and answers as OcTree::castRay) or "embree" (the Embree scene of the
map's surfaces; needs ignore_unknown=True; agrees up to grazing ties, miss ends approximate).

Returns (hit, end), new arrays the casters write into: hit an (N,) bool array (an occupied cell was
hit), end an (N, 3) float32 array (the hit cell's centre; on a miss the cell where the ray stopped;
(0, 0, 0) where castRay leaves end unchanged, e.g. an origin outside the key range or a zero
direction).

ValueError naming the argument and the shape it needs for a bad shape or dtype, and naming the first
row with NaN or infinite coordinates (origins before directions) or a NaN max_range.)doc")
      .def("cast_ray", &castRayPy, "origin"_a, "direction"_a, "max_range"_a = -1.0, "ignore_unknown"_a = false,
           "One ray through ExactRayCaster::castRay: (hit, (x, y, z) end). Same semantics as cast_rays.")
      .def("next_best_view", &nextBestView, "pose"_a, "method"_a = "sf", "seed"_a = 1, "params"_a = py::none(),
           "pipeline_params"_a = py::none(), "threaded"_a = true,
           R"doc(One next-best-view decision for a ground robot whose sensor is at pose = (x, y, z, yaw)
(metres, radians): detection, ground map, path costs, view sampling (Alg. 1), utility.

method: "sf" or "ff". params: the planner's parameters as `surfront nbv --set` names them
(surfront.nbv_params()); pipeline_params: the surface pipeline's. Returns the `surfront nbv --json`
dict (views best first, representatives, timings_ms, counts, params, reason when no view), with each
view's "position" and the best view's "path" as numpy arrays, plus "positions" (V, 3), "yaws" (V,),
"path" (K, 2) and "target_positions" (T, 3). ValueError for a bad pose or parameter.)doc")
      .def("__repr__", [](const MapPtr& d) {
        return "<surfront.Map resolution=" + std::to_string(d->s().resolution()) + " occupied=" +
               std::to_string(d->s().occupiedCount()) + " free=" + std::to_string(d->s().freeCount()) + ">";
      })
      .def("_octomap_cast_rays", &octomapCastRaysMap, "origins"_a, "directions"_a, "max_range"_a = -1.0,
           "ignore_unknown"_a = false,
           "Testing: OctoMap's own OcTree::castRay per ray on an octomap::OcTree made from this map (toOctree).");

  py::class_<Frontiers>(m, "Frontiers", R"doc(The result of Map.frontiers().

Per representative (sf) or patch (ff), aligned arrays: p, n (N, 3) float64; sf only: s, f_grad (N, 3),
length, parent_length (N,) float64, is_floor (N,) bool, segment (N,) int64 (None for ff); ff only:
nvx (N,) int64. stages: stage name -> ms; stage_counts: stage name -> output count; counts: the
pipeline's counts as in `surfront frontiers --out`.)doc")
      .def_readonly("method", &Frontiers::method)
      .def_readonly("p", &Frontiers::p, "(N, 3) representative (sf) or patch centroid (ff) positions, metres.")
      .def_readonly("n", &Frontiers::n, "(N, 3) unit normals toward the open (sf) or unknown (ff) side.")
      .def_readonly("s", &Frontiers::s, "(N, 3) unit surface projections toward the unknown (sf).")
      .def_readonly("f_grad", &Frontiers::f_grad, "(N, 3) unit contour tangents (sf).")
      .def_readonly("length", &Frontiers::length, "(N,) piece lengths, metres (sf).")
      .def_readonly("parent_length", &Frontiers::parent_length, "(N,) segment lengths, metres (sf).")
      .def_readonly("is_floor", &Frontiers::is_floor, "(N,) bool: on the floor (sf).")
      .def_readonly("segment", &Frontiers::segment, "(N,) int64: index of the segment (sf).")
      .def_readonly("nvx", &Frontiers::nvx, "(N,) int64: voxels per patch (ff).")
      .def_readonly("stages", &Frontiers::stages)
      .def_readonly("stage_counts", &Frontiers::stage_counts)
      .def_readonly("counts", &Frontiers::counts)
      .def_readonly("total_ms", &Frontiers::total_ms)
      .def("__len__", [](const Frontiers& f) { return py::len(f.p); })
      .def("to_dict", &frontiersToDict,
           "The whole result as `surfront frontiers --out` writes it (representatives, contours, segments, "
           "stages, counts, params).")
      .def("voxels", &frontierVoxels, "stage"_a = "frontier",
           "(M, 3) voxel centres of a stage's output: 'exposed', 'edges', 'frontier' or 'thinned' (ff: 'frontier').")
      .def("contours", &frontierContours, "The contours (sf) as a list of (K, 3) arrays of voxel centres.")
      .def("__repr__", [](const Frontiers& f) {
        return "<surfront.Frontiers method=" + f.method + " n=" + std::to_string(py::len(f.p)) + ">";
      });

  m.def("_octomap_cast_rays_file", &octomapCastRaysFile, "path"_a, "origins"_a, "directions"_a, "max_range"_a = -1.0,
        "ignore_unknown"_a = false, "Testing: OctoMap's OcTree::castRay per ray on the tree read from a .bt/.ot file.");
  m.def("_cxx_cast_rays_seconds", &cxxCastRaysSeconds, "map"_a, "origins"_a, "directions"_a, "max_range"_a = -1.0,
        "ignore_unknown"_a = false, "backend"_a = "exact", "repeats"_a = 3,
        "Benchmark: the best wall time, seconds, of the C++ castRays on these rays packed beforehand.");

  py::class_<Mission>(m, "Mission", R"doc(The result of surfront.explore().

summary: the mission's summary.json content (coverage, distance_m, time_s, steps, termination, ...).
trajectory: (M, 4) float64, one row per scan: time_s, x, y, yaw. distance, coverage: (M,) per scan.
final_map: the final Map. steps_csv, trajectory_csv: the CSV files `surfront explore` writes.)doc")
      .def_readonly("summary", &Mission::summary)
      .def_readonly("trajectory", &Mission::trajectory)
      .def_readonly("distance", &Mission::distance)
      .def_readonly("coverage", &Mission::coverage)
      .def_readonly("final_map", &Mission::final_map)
      .def_readonly("steps_csv", &Mission::steps_csv)
      .def_readonly("trajectory_csv", &Mission::trajectory_csv);

  m.def("explore", &explorePy, "world"_a = "office", "method"_a = "sf", "seed"_a = 1, "params"_a = py::none(),
        "progress"_a = py::none(), "cache_dir"_a = py::none(), "threaded"_a = true,
        R"doc(Run one exploration mission in a simulated world, to completion, as `surfront explore`.

world: a built-in world ("office", "workshop", "tiny") or a world file (Gazebo .world/.sdf or a mesh).
method: "sf", "ff" or "oracle". params: as `surfront explore --set` names them (surfront.mission_params()),
e.g. {"mission.max_steps": 5}. progress: None or a callable called after each decision step with a dict
(step, coverage, distance_m, time_s, active_targets, unresolvable, views); an exception it raises
(or Ctrl-C) stops the mission. cache_dir: where the ground truth is cached (None: as the command line,
$SURFRONT_CACHE_DIR, else ~/.cache/surfront; "" disables). Returns a Mission.)doc");

  py::class_<PyLiveMap>(m, "LiveMap", R"doc(A live robot's map: an OctoMap tree with the voxel map following it, and the frontiers
kept up to date incrementally (method "sf": SurfaceFrontierTracker; "ff": FreeSpaceFrontierTracker, the
free-space baseline): each scan costs what it changes.)doc")
      .def(py::init(&makeLiveMap), "resolution"_a = 0.1, "params"_a = py::none(), "method"_a = "sf",
           "An empty map of `resolution` metres ([0.001, 10]); params: the method's (the surface pipeline's "
           "--set names, or 'cluster.radius_m' for ff); method: 'sf' or 'ff'.")
      .def_property_readonly("method", [](const PyLiveMap& l) { return l.state->surface ? "sf" : "ff"; },
                             "'sf' or 'ff'.")
      .def("insert_point_cloud", &insertPointCloud, "points"_a, "origin"_a, "max_range"_a = -1.0, "threaded"_a = true,
           R"doc(Insert a scan (OctoMap's insertPointCloud: points (N, 3) in the world frame, sensor origin (3,),
max_range metres, <= 0 unlimited), then update the frontiers.

Returns the frontier update: added, removed (uint64 arrays of stable representative or patch ids), full,
changed_blocks, stages (ms), stage_counts, frontier_ms, points, insert_ms, sync_ms, changed_voxels, and
for sf recomputed_blocks, rethinned_voxels, recomputed_contours, representatives; for ff
redetected_blocks, reclustered_tiles, patches.)doc")
      .def_property_readonly("map", [](const PyLiveMap& l) { return l.map; },
                             "The live Map (it follows every insert; casts and frontiers on it see the current map).")
      .def("frontiers", [](PyLiveMap& l) { return py::object(liveFrontiers(l)[0]); },
           "The current frontiers (a Frontiers, equal to Map.frontiers() on the same map).")
      .def("representative_ids", [](PyLiveMap& l) { return py::object(liveFrontiers(l)[1]); },
           "uint64 array: the stable id of each current representative, or patch for ff (aligned with "
           "frontiers().p).");

  m.def("pipeline_params", [] { return paramTable(pipelineParamInfo()); },
        "Every surface pipeline parameter (name, default, unit, min, max, integer, reason).");
  m.def("nbv_params", [] { return paramTable(nbvParamInfo()); }, "Every next-best-view planner parameter.");
  m.def("mission_params", [] { return paramTable(missionParamInfo()); }, "Every mission parameter.");
  m.def("builtin_worlds", [] { return builtinWorldNames(); }, "The names of the built-in worlds.");
  m.def("set_num_threads", &setNumThreads, "threads"_a,
        "Limit the engine's worker threads (0: all cores), as the command line's --threads.");
}
