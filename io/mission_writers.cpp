#include <surfront/io/mission_writers.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

namespace surfront {
namespace {

const char* otherName(ExploreMethod m) { return m == ExploreMethod::kSurface ? "ff" : "sf"; }

// Stage names of a method, in order, from the first step that ran it.
std::vector<std::string> stageNames(const MissionResult& r, bool other) {
  for (const auto& s : r.steps) {
    const DetectorRecord& d = other ? s.other : s.detect;
    if (!d.stages.empty()) {
      std::vector<std::string> names;
      for (const auto& st : d.stages) names.push_back(st.name);
      return names;
    }
  }
  return {};
}

void appendDetector(std::ostringstream& o, const DetectorRecord& d, const std::vector<std::string>& names) {
  char buf[64];
  std::snprintf(buf, sizeof buf, ",%.3f,%zu,%zu", d.total_ms, d.frontier_voxels, d.targets);
  o << buf;
  for (const auto& n : names) {
    double ms = 0.0;
    for (const auto& st : d.stages) {
      if (st.name == n) ms = st.ms;
    }
    std::snprintf(buf, sizeof buf, ",%.3f", ms);
    o << buf;
  }
}

}  // namespace

nlohmann::json missionSummaryJson(const MissionResult& r, const MissionParams& p) {
  nlohmann::json j;
  j["world"] = r.world;
  j["method"] = methodName(r.method);
  j["seed"] = r.seed;
  j["coverage"] = r.coverage;
  j["distance_m"] = r.distance_m;
  j["time_s"] = r.time_s;
  j["compute_s"] = r.compute_s;
  j["steps"] = r.steps.size();
  j["scans"] = r.scans;
  j["termination"] = r.termination;
  j["termination_detail"] = r.termination_detail;
  j["collisions"] = r.collisions;
  if (!r.first_collision.empty()) j["first_collision"] = r.first_collision;
  j["aborted_paths"] = r.aborted_paths;
  j["exhausted_views"] = r.exhausted_views;
  j["lookarounds"] = r.lookarounds;
  j["approaches"] = r.approaches;
  auto number = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  j["gain_rank_correlation"] = number(r.gain_rank_correlation);
  j["longest_no_gain_m"] = r.longest_no_gain_m;
  j["distance_after_95_m"] = number(r.distance_after_95_m);
  nlohmann::json remaining = nlohmann::json::array();
  for (const MissionResult::Remaining& t : r.remaining) {
    nlohmann::json o{{"id", t.id}, {"p", {t.p.x(), t.p.y(), t.p.z()}}, {"reason", t.reason}};
    if (t.site >= 0) o["site"] = t.site;
    remaining.push_back(std::move(o));
  }
  j["remaining"] = std::move(remaining);
  std::map<std::string, std::size_t> why;
  for (const MissionResult::Remaining& t : r.remaining) ++why[t.reason];
  j["remaining_by_reason"] = why;
  nlohmann::json sites = nlohmann::json::array();
  for (std::size_t i = 0; i < r.unresolvable_sites.size(); ++i) {
    const TargetSite& s = r.unresolvable_sites[i];
    sites.push_back({{"id", s.id}, {"p", {s.p.x(), s.p.y(), s.p.z()}}, {"attempts", s.attempts},
                     {"steps", s.steps}, {"given_up_at_step", s.marked_step}, {"reason", r.unresolvable_reasons[i]}});
  }
  j["unresolvable_sites"] = std::move(sites);
  j["observable_voxels"] = r.observable;
  j["landmarks"] = nlohmann::json::array();
  for (const auto& l : r.landmarks) {
    j["landmarks"].push_back({{"name", l.name}, {"coverage", l.coverage},
                              {"sides", {{"+x", l.sides[0]}, {"+y", l.sides[1]}, {"-x", l.sides[2]}, {"-y", l.sides[3]}}}});
  }
  // When the mission first reached 90% and 95% coverage (null when it never did): missions spend a
  // long tail on the last few percent, so these say more about efficiency than the totals alone.
  for (double level : {0.90, 0.95}) {
    const std::string tag = std::to_string(static_cast<int>(level * 100 + 0.5));
    j["time_to_" + tag + "_s"] = nullptr;
    j["distance_to_" + tag + "_m"] = nullptr;
    for (const auto& t : r.trajectory) {
      if (t.coverage >= level) {
        j["time_to_" + tag + "_s"] = t.time_s;
        j["distance_to_" + tag + "_m"] = t.distance_m;
        break;
      }
    }
  }
  double detect_ms = 0.0, plan_ms = 0.0, map_ms = 0.0;
  for (const auto& s : r.steps) {
    detect_ms += s.detect.total_ms;
    plan_ms += s.plan.total_ms;
    map_ms += s.map_ms;
  }
  j["detect_s"] = detect_ms / 1000.0;
  j["plan_s"] = plan_ms / 1000.0;
  j["map_s"] = map_ms / 1000.0;
  j["params"] = {{"resolution_m", p.resolution_m},
                 {"clear_max_range", p.clear_max_range},
                 {"scan_interval_s", p.scan_interval_s},
                 {"sensor", {{"width", p.sensor_width},
                             {"height", p.sensor_height},
                             {"fov_h_rad", p.nbv.sampler.sensor.fov_h_rad},
                             {"fov_v_rad", p.nbv.sampler.sensor.fov_v_rad},
                             {"range_m", p.nbv.sampler.sensor.range_m},
                             {"noise_m", p.range_noise_m}}},
                 {"robot", {{"radius_m", p.nbv.sampler.robot_radius_m},
                            {"sensor_height_m", p.nbv.sampler.sensor_height_m},
                            {"linear_speed_mps", p.nbv.linear_speed_mps},
                            {"angular_speed_radps", p.nbv.angular_speed_radps},
                            {"safety_margin_m", p.safety_margin_m}}},
                 {"gamma", p.nbv.gamma},
                 {"gain", p.nbv.gain == NbvGain::kPaper ? "paper" : "probes"},
                 {"mode", p.nbv.mode == NbvMode::kGreedy ? "greedy" : "tour"},
                 {"min_gain", p.nbv.min_gain},
                 {"lifecycle", {{"max_attempts", p.lifecycle.max_attempts},
                                {"radius_m", p.lifecycle.radius_m},
                                {"revealed_fraction", p.lifecycle.revealed_fraction}}},
                 {"max_steps", p.max_steps},
                 {"max_time_s", p.max_time_s}};
  return j;
}

std::string missionStepsCsv(const MissionResult& r, const MissionParams& p) {
  std::ostringstream o;
  const char* me = methodName(r.method);
  const std::vector<std::string> mine = stageNames(r, false);
  const std::vector<std::string> theirs = p.compare_detectors ? stageNames(r, true) : std::vector<std::string>{};
  o << "step,time_s,distance_m,coverage,occupied,free,exposed,views,utility,info,cost_m,goal_x,goal_y,goal_yaw,"
       "changed,map_ms,plan_ms,plan_sampling_ms,plan_utility_ms,plan_tour_ms,"
       "predicted_gain,predicted_cells,realised_cells,new_covered,target,seen_targets,"
       "active_targets,out_of_reach,unresolvable,viewless,newly_unresolvable,tour_cost_m,lookaround,approach";
  auto header = [&](const char* m, const std::vector<std::string>& names) {
    o << ',' << m << "_total_ms," << m << "_frontier_voxels," << m << "_targets";
    for (const auto& n : names) o << ',' << m << '_' << n << "_ms";
  };
  header(me, mine);
  if (p.compare_detectors) header(otherName(r.method), theirs);
  o << '\n';
  char buf[512];
  for (const auto& s : r.steps) {
    std::snprintf(buf, sizeof buf, "%d,%.3f,%.4f,%.6f,%zu,%zu,%zu,%zu,%.6f,%.6f,%.4f,%.4f,%.4f,%.4f,%zu,%.3f,%.3f,%.3f,%.3f",
                  s.step, s.time_s, s.distance_m, s.coverage, s.occupied, s.free, s.exposed, s.views, s.utility, s.info,
                  s.cost_m, s.goal.x(), s.goal.y(), s.goal.z(), s.changed, s.map_ms, s.plan.total_ms,
                  s.plan.sampling_ms, s.plan.utility_ms);
    o << buf;
    auto list = [](const std::vector<std::uint32_t>& v) {
      std::string t;
      for (std::uint32_t x : v) {
        if (!t.empty()) t += ';';
        t += std::to_string(x);
      }
      return t;
    };
    std::snprintf(buf, sizeof buf, ",%.3f,%.4f,%zu,%zu,%zu,%u,", s.plan.tour_ms, s.predicted_gain, s.predicted_cells,
                  s.realised_cells, s.new_covered, s.target);
    o << buf << list(s.seen_targets);
    std::snprintf(buf, sizeof buf, ",%zu,%zu,%zu,%zu,", s.active_targets, s.out_of_reach, s.unresolvable, s.viewless);
    o << buf << list(s.newly_unresolvable);
    std::snprintf(buf, sizeof buf, ",%.3f,%d,%d", s.tour_cost_m, s.lookaround ? 1 : 0, s.approach ? 1 : 0);
    o << buf;
    appendDetector(o, s.detect, mine);
    if (p.compare_detectors) appendDetector(o, s.other, theirs);
    o << '\n';
  }
  return o.str();
}

std::string missionTrajectoryCsv(const MissionResult& r) {
  std::ostringstream o;
  o << "time_s,x,y,yaw,distance_m,coverage\n";
  char buf[160];
  for (const auto& t : r.trajectory) {
    std::snprintf(buf, sizeof buf, "%.3f,%.4f,%.4f,%.4f,%.4f,%.6f\n", t.time_s, t.pose.x(), t.pose.y(), t.pose.z(),
                  t.distance_m, t.coverage);
    o << buf;
  }
  return o.str();
}

}  // namespace surfront
