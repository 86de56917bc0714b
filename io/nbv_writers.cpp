#include <surfront/io/nbv_writers.h>

namespace surfront {

namespace {

nlohmann::json jsonVec3(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }

}  // namespace

nlohmann::json nbvResultJson(const NbvResult& r, const std::vector<ViewTarget>& targets, const RobotPose& pose,
                             const NbvParams& params, const std::string& method, std::uint64_t seed) {
  nlohmann::json j;
  j["method"] = method;
  j["seed"] = seed;
  j["pose"] = {{"position", jsonVec3(pose.position_m)}, {"yaw", pose.yaw_rad}};
  j["floor_z_m"] = r.ground.floorZ();
  j["floor_estimated"] = r.ground.floorEstimated();
  j["reason"] = r.reason;
  nlohmann::json views = nlohmann::json::array();
  for (std::size_t i = 0; i < r.views.size(); ++i) {
    const NbvView& v = r.views[i];
    nlohmann::json o{{"position", jsonVec3(v.pose.position_m)}, {"yaw", v.pose.yaw_rad}, {"I", v.info},
                     {"C", v.cost}, {"U", v.utility}, {"I_raw", v.info_raw}, {"cost_m", v.cost_m},
                     {"target", v.target_id}, {"visible", v.visible}, {"seen_cells", v.seen_cells.size()}};
    if (i == 0) {
      nlohmann::json path = nlohmann::json::array();
      for (const auto& p : r.path) path.push_back({p.x(), p.y()});
      o["path"] = std::move(path);
    }
    views.push_back(std::move(o));
  }
  j["views"] = std::move(views);
  nlohmann::json reps = nlohmann::json::array();
  for (const ViewTarget& t : targets) reps.push_back({{"id", t.id}, {"p", jsonVec3(t.p)}});
  j["representatives"] = std::move(reps);
  const NbvTimings& t = r.timings;
  j["timings_ms"] = {{"ground", t.ground_ms}, {"path_cost", t.path_ms}, {"visibility_build", t.visibility_ms},
                     {"sampling", t.sampling_ms}, {"utility", t.utility_ms}, {"tour", t.tour_ms}, {"total", t.total_ms}};
  j["counts"] = {{"targets", r.targets}, {"views", r.views.size()}, {"ground_cells", r.ground.cellCount()},
                 {"low_gain_views", r.low_gain_views}};
  j["viewless"] = r.viewless;
  nlohmann::json tour = nlohmann::json::array();
  for (const SensorPose& t : r.tour) tour.push_back({{"position", jsonVec3(t.position_m)}, {"yaw", t.yaw_rad}});
  j["tour"] = std::move(tour);
  j["tour_cost_m"] = r.tour_cost_m;
  nlohmann::json ps;
  for (const NbvParamInfo& p : nbvParamInfo()) {
    if (p.choices.empty()) {
      ps[p.name] = p.get(params);
    } else {
      ps[p.name] = paramText(p.get(params), p.choices);
    }
  }
  j["params"] = std::move(ps);
  return j;
}

}  // namespace surfront
