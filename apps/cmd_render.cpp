// surfront render: a PNG of a map, ray-cast through Embree (perspective or top-down), optionally with
// a trajectory read from a text file.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/timing.h>
#include <surfront/render/map_render.h>

namespace surfront::cli {

namespace {

// "x,y,z" in metres.
Eigen::Vector3d parseVec3(const std::string& text, const std::string& option) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0' || !std::isfinite(x))
      throw ParameterError(option + ": expected x,y,z (metres), got '" + text + "'");
    v.push_back(x);
  }
  if (v.size() != 3) throw ParameterError(option + ": expected 3 numbers x,y,z, got '" + text + "'");
  return {v[0], v[1], v[2]};
}

// One point a line, "x y z" or "x,y,z" (more columns are ignored); '#' starts a comment. A line
// that is not three numbers is an error naming the file and line.
std::vector<Eigen::Vector3d> readTrajectory(const std::string& path) {
  const std::string text = readFile(path);
  std::vector<Eigen::Vector3d> points;
  std::istringstream lines(text);
  std::string line;
  int number = 0;
  while (std::getline(lines, line)) {
    ++number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    for (char& c : line)
      if (c == ',' || c == '\t' || c == '\r') c = ' ';
    if (line.find_first_not_of(' ') == std::string::npos) continue;  // blank
    std::istringstream fields(line);
    double x, y, z;
    if (!(fields >> x >> y >> z) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
      throw IoError(path, "line " + std::to_string(number) + ": expected x y z (metres)");
    points.emplace_back(x, y, z);
  }
  return points;
}

}  // namespace

Runner addRenderCommand(CLI::App& app) {
  struct Opts {
    std::string map;
    std::string out = "map.png";
    bool top_down = false;
    int width = 1024, height = 768;
    std::string eye, target, trajectory;
    double fov = 45.0, elevation = 50.0, azimuth = std::nan("");
    double max_z = std::nan("");
    CommonOptions common;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* sub = app.add_subcommand(
      "render",
      "Render a map to PNG: one Embree ray per pixel against the exposed faces of the occupied\n"
      "voxels, shaded by face and coloured by height; perspective from above a corner of the map\n"
      "(default) or top-down.");
  sub->add_option("MAP", o->map, "OctoMap file (.bt or .ot)")->required();
  sub->add_option("--out", o->out, "PNG to write")->capture_default_str();
  sub->add_flag("--top-down", o->top_down, "Orthographic view straight down instead of the perspective view");
  sub->add_option("--width", o->width, "Image width in pixels")->check(CLI::Range(16, 16384))->capture_default_str();
  sub->add_option("--height", o->height, "Image height in pixels")->check(CLI::Range(16, 16384))->capture_default_str();
  sub->add_option("--eye", o->eye, "Perspective camera position x,y,z (m); default above a corner");
  sub->add_option("--target", o->target, "Point the perspective camera looks at, x,y,z (m); default the centre");
  sub->add_option("--fov", o->fov, "Vertical field of view (degrees)")->check(CLI::Range(2.0, 160.0))->capture_default_str();
  sub->add_option("--elevation", o->elevation, "Default camera's angle above the horizontal (degrees)")
      ->check(CLI::Range(0.0, 90.0))
      ->capture_default_str();
  sub->add_option("--azimuth", o->azimuth,
                  "Default camera's direction seen from the target (degrees counter-clockwise from +x);\n"
                  "default: from the (min x, min y) side, 30 degrees off square to the longer side");
  sub->add_option("--max-z", o->max_z, "Cut away everything above this height (m), e.g. a ceiling");
  sub->add_option("--trajectory", o->trajectory,
                  "Text file of points to draw as a path, one 'x y z' (or x,y,z) a line, '#' comments");
  addCommonOptions(*sub, o->common);
  return [o]() {
    MapRenderOptions ro;
    ro.width = o->width;
    ro.height = o->height;
    ro.view = o->top_down ? MapRenderOptions::View::kTopDown : MapRenderOptions::View::kPerspective;
    if (!o->eye.empty()) ro.eye = parseVec3(o->eye, "--eye");
    if (!o->target.empty()) ro.target = parseVec3(o->target, "--target");
    ro.fov_y_deg = o->fov;
    ro.elevation_deg = o->elevation;
    if (!std::isnan(o->azimuth)) ro.azimuth_deg = o->azimuth;
    if (!std::isnan(o->max_z)) {
      if (!std::isfinite(o->max_z)) throw ParameterError("--max-z: must be finite");
      ro.max_z = o->max_z;
    }
    const std::vector<Eigen::Vector3d> trajectory =
        o->trajectory.empty() ? std::vector<Eigen::Vector3d>{} : readTrajectory(o->trajectory);
    auto threads = applyThreads(o->common);
    LoadOptions lo;
    lo.max_memory_bytes = parseBytes(o->common.max_memory, "--max-memory");
    const LoadedMap map = loadMap(o->map, lo);
    char caption[512];
    std::snprintf(caption, sizeof caption, "%s  (%.3g m voxels)", o->map.substr(o->map.find_last_of('/') + 1).c_str(),
                  map.store.resolution());
    ro.caption = caption;
    MapRenderStats st;
    const auto t0 = std::chrono::steady_clock::now();
    writeMapRender(map.store, trajectory, ro, o->out, &st);
    const double write_ms = msSince(t0) - st.total_ms;
    std::printf("wrote %s: %d x %d, %s, %zu of %d pixels show voxels\n", o->out.c_str(), ro.width, ro.height,
                o->top_down ? "top-down" : "perspective", st.hits, ro.width * ro.height);
    std::printf("ms: load %.1f convert %.1f scene %.1f trace %.1f render %.1f png %.1f\n", map.load_ms,
                map.convert_ms, st.scene_ms, st.trace_ms, st.total_ms, write_ms);
    return kExitOk;
  };
}

}  // namespace surfront::cli
