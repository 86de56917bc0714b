// The images of a mission: the final map with the trajectory (paper Fig. 10) and coverage plots.
#include <cstdio>
#include <string>
#include <vector>

#include "explore_run.h"
#include <surfront/render/map_render.h>
#include <surfront/render/plot_writer.h>

namespace surfront::cli {

void writeMissionImages(const MissionResult& r, const Mapper& final_map, const World& world,
                        const std::string& out_dir) {
  const double sensor_z = world.floor_z + r.sensor_height_m;
  std::vector<Eigen::Vector3d> path;
  path.reserve(r.trajectory.size());
  for (const auto& t : r.trajectory) path.emplace_back(t.pose.x(), t.pose.y(), sensor_z);
  MapRenderOptions ro;
  ro.caption = world.name + " / " + methodName(r.method) + " seed " + std::to_string(r.seed) + ": coverage " +
               std::to_string(static_cast<int>(100.0 * r.coverage + 0.5)) + "%, " +
               std::to_string(static_cast<int>(r.distance_m + 0.5)) + " m";
  writeMapRender(final_map.store(), path, ro, out_dir + "/map.png");
  MapRenderOptions top = ro;
  top.view = MapRenderOptions::View::kTopDown;
  writeMapRender(final_map.store(), path, top, out_dir + "/map_top.png");

  PlotSeries by_distance{std::string(methodName(r.method)), {}, {}, plotColour(0)};
  PlotSeries by_time = by_distance;
  for (const auto& t : r.trajectory) {
    by_distance.x.push_back(t.distance_m);
    by_distance.y.push_back(100.0 * t.coverage);
    by_time.x.push_back(t.time_s);
    by_time.y.push_back(100.0 * t.coverage);
  }
  PlotSpec pd;
  pd.title = "coverage of the observable surface: " + world.name;
  pd.x_label = "distance travelled (m)";
  pd.y_label = "coverage (%)";
  pd.y_range = std::make_pair(0.0, 100.0);
  pd.series = {by_distance};
  writeLinePlot(pd, out_dir + "/coverage_distance.png");
  PlotSpec pt = pd;
  pt.x_label = "simulated time (s)";
  pt.series = {by_time};
  writeLinePlot(pt, out_dir + "/coverage_time.png");

  // Predicted against realised gain per step: how well the information gain ranked the views.
  PlotSeries gain{"", {}, {}, plotColour(0)};
  gain.markers = true;
  for (const StepRecord& st : r.steps) {
    if (st.views == 0 || st.lookaround || st.approach) continue;
    gain.x.push_back(st.predicted_gain);
    gain.y.push_back(static_cast<double>(st.new_covered));
  }
  PlotSpec pg;
  char title[160];
  std::snprintf(title, sizeof title, "predicted and realised gain per step: %s (Spearman %.2f)", world.name.c_str(),
                r.gain_rank_correlation);
  pg.title = title;
  pg.x_label = "predicted gain of the chosen view";
  pg.y_label = "observable voxels newly covered";
  pg.series = {gain};
  writeLinePlot(pg, out_dir + "/gain.png");
}

}  // namespace surfront::cli
