#include <surfront/planner/view_gain.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include <tsl/robin_map.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/param_table.h>
#include <surfront/visibility/exact_ray_caster.h>

namespace surfront {

void ProbeGainParams::validate() const {
  auto fail = [](const std::string& name, const std::string& what, double v) {
    throw ParameterError("gain." + name + ": " + formatValue(v) + " " + what);
  };
  if (!(depth_m > 0.0 && depth_m <= 10.0)) fail("depth_m", "m is out of range (0, 10]", depth_m);
  if (across < 1 || across > 64) fail("across", "is out of range [1, 64]", across);
  if (!(max_incidence_rad > 0.0 && max_incidence_rad <= std::numbers::pi / 2)) {
    fail("max_incidence_rad", "rad is out of range (0, pi/2]", max_incidence_rad);
  }
  if (!(max_unknown_m >= 0.0 && max_unknown_m <= 100.0)) fail("max_unknown_m", "m is out of range [0, 100]", max_unknown_m);
  if (!(open_weight >= 0.0 && open_weight <= 1.0)) fail("open_weight", "is out of range [0, 1]", open_weight);
}

ProbeGain::ProbeGain(const VoxelStore& store, const std::vector<ViewTarget>& targets, const SensorModel& sensor,
                     const ProbeGainParams& params)
    : store_(&store), targets_(&targets), sensor_(sensor), params_(params), caster_(store) {
  params.validate();
  const double res = store.resolution();
  const int steps = std::max(1, static_cast<int>(std::lround(params.depth_m / res)));
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> ids;
  VoxelAccessor acc(store);
  target_begin_.reserve(targets.size() + 1);
  target_begin_.push_back(0);
  std::vector<std::uint32_t> mine;
  for (const ViewTarget& t : targets) {
    mine.clear();
    const Eigen::Vector3d along = -t.view_dir;
    if (along.squaredNorm() > 0.0) {
      // Offsets across the piece, centred on p and spread evenly over its length.
      std::vector<double> offsets{0.0};
      if (t.tangent.squaredNorm() > 0.0 && t.length_m >= 2.0 * res) {
        const int m = std::min(params.across, std::max(1, static_cast<int>(t.length_m / res + 1e-9)));
        offsets.clear();
        for (int j = 0; j < m; ++j) offsets.push_back((j + 0.5) / m * t.length_m - 0.5 * t.length_m);
      }
      for (int k = 1; k <= steps; ++k) {
        for (double o : offsets) {
          const Index3 v = store.indexOf(t.p + (k * res) * along + o * t.tangent);
          if (acc.state(v) != VoxelState::kUnknown) continue;
          auto [it, added] = ids.try_emplace(packBlockIndex(v), static_cast<std::uint32_t>(probes_.size()));
          if (added) {
            probes_.push_back(v);
            probe_normal_.push_back(t.normal);
          }
          mine.push_back(it->second);
        }
      }
    }
    std::sort(mine.begin(), mine.end());
    mine.erase(std::unique(mine.begin(), mine.end()), mine.end());
    target_probes_.insert(target_probes_.end(), mine.begin(), mine.end());
    target_begin_.push_back(static_cast<std::uint32_t>(target_probes_.size()));
  }
  // The inverse: probe -> targets, targets ascending.
  std::vector<std::uint32_t> count(probes_.size() + 1, 0);
  for (std::uint32_t p : target_probes_) ++count[p + 1];
  for (std::size_t i = 1; i < count.size(); ++i) count[i] += count[i - 1];
  probe_begin_ = count;
  probe_targets_.resize(target_probes_.size());
  for (std::uint32_t i = 0; i + 1 < target_begin_.size(); ++i) {
    for (std::uint32_t k = target_begin_[i]; k < target_begin_[i + 1]; ++k) {
      probe_targets_[count[target_probes_[k]]++] = i;
    }
  }
}

std::span<const std::uint32_t> ProbeGain::probesOf(std::size_t i) const {
  return {target_probes_.data() + target_begin_[i], target_begin_[i + 1] - target_begin_[i]};
}

std::span<const std::uint32_t> ProbeGain::targetsOf(std::uint32_t probe) const {
  return {probe_targets_.data() + probe_begin_[probe], probe_begin_[probe + 1] - probe_begin_[probe]};
}

std::vector<double> ProbeGain::gains(std::span<const SensorPose> poses, std::vector<std::vector<std::uint32_t>>* seen,
                                     bool threaded) const {
  const double res = store_->resolution();
  const std::vector<ViewTarget>& targets = *targets_;
  // A probe lies within depth_m (plus the half-voxel of its cell) of its target's p.
  const double reach = sensor_.range_m + params_.depth_m + res;
  const TargetGrid grid(targets, reach);
  const double cos_max = std::cos(params_.max_incidence_rad);

  // Where a ray from `o` aims at a probe: its open face (half a voxel from its centre along the
  // normal; a ray to the centre would first cross the layer of the surface it continues, at the known
  // frontier voxel or at another probe), at the height on the face nearest the sensor's, so that the
  // lowest cells of a wall's unseen top, which the sensor sees only at their bottom, are aimed at there.
  auto aim = [&](std::uint32_t p, const Eigen::Vector3d& o) {
    Eigen::Vector3d face = store_->centre(probes_[p]);
    const Eigen::Vector3d& n = probe_normal_[p];
    if (n.squaredNorm() == 0.0) return face;
    const Eigen::Vector3d nn = n.normalized();
    face += 0.5 * res * nn;
    const Eigen::Vector3d up = Eigen::Vector3d::UnitZ() - nn.z() * nn;  // up, along the face
    if (up.norm() < 0.3) return face;  // a (nearly) horizontal face
    const Eigen::Vector3d u = up.normalized();
    return Eigen::Vector3d(face + std::clamp((o.z() - face.z()) / u.z(), -0.45 * res, 0.45 * res) * u);
  };

  // 1. Per pose, the probes inside its frustum and range that face it, in probe order, with their aim
  // points.
  std::vector<std::vector<std::pair<std::uint32_t, Eigen::Vector3d>>> candidates(poses.size());
  auto frustum = [&](std::size_t i) {
    const SensorPose& pose = poses[i];
    const Eigen::Vector3d& o = pose.position_m;
    std::vector<std::uint32_t> near;
    grid.within(o, reach * reach, &near);
    std::vector<std::uint32_t> ids;
    for (std::uint32_t t : near) {
      for (std::uint32_t p : probesOf(t)) ids.push_back(p);
    }
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    for (std::uint32_t p : ids) {
      const Eigen::Vector3d c = aim(p, o);
      const Eigen::Vector3d d = c - o;
      const double dist = d.norm();
      if (!(dist > 0.0) || !inRange(o, c, sensor_) || !inVerticalFov(o, c, sensor_) ||
          !inHorizontalFov(pose, c, sensor_)) {
        continue;
      }
      const Eigen::Vector3d& n = probe_normal_[p];
      if (n.squaredNorm() > 0.0 && -d.dot(n) < cos_max * dist * n.norm()) continue;
      candidates[i].emplace_back(p, c);
    }
  };
  if (threaded) {
    parallelFor(std::size_t{0}, poses.size(), frustum);
  } else {
    for (std::size_t i = 0; i < poses.size(); ++i) frustum(i);
  }

  // 2. castRay toward each candidate's aim point, stopping at the first Unknown cell: an occupied cell
  // first hides the probe; an Unknown one first is where the Unknown run before it begins.
  std::vector<RayQuery> first;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> ray_of;  // (pose, probe)
  for (std::uint32_t i = 0; i < poses.size(); ++i) {
    const Eigen::Vector3f o = poses[i].position_m.cast<float>();
    for (const auto& [p, point] : candidates[i]) {
      const Eigen::Vector3f c = point.cast<float>();
      first.push_back({o, c - o, static_cast<double>((c - o).norm())});
      ray_of.emplace_back(i, p);
    }
  }
  const ExactRayCaster& caster = caster_;
  const std::vector<RayAnswer> a = caster.castRays(first, false);
  // 3. Where the Unknown run before the face is short enough (or there is none), the same ray ignoring
  // Unknown cells: an occupied cell on the way hides the probe.
  std::vector<std::uint8_t> visible(first.size(), 0);
  std::vector<RayQuery> second;
  std::vector<std::size_t> second_of;
  for (std::size_t r = 0; r < first.size(); ++r) {
    if (a[r].hit) continue;
    const double dist = first[r].max_range;
    const double unknown_from = static_cast<double>((a[r].end - first[r].origin).norm());
    if (dist - unknown_from > params_.max_unknown_m + 0.5 * res) continue;
    second.push_back({first[r].origin, first[r].direction, dist});
    second_of.push_back(r);
  }
  const std::vector<RayAnswer> b = caster.castRays(second, true);
  for (std::size_t k = 0; k < second.size(); ++k) {
    if (!b[k].hit) visible[second_of[k]] = 1;
  }


  // 4. Whether the map shows a surface behind each seen probe along its ray, within range.
  std::vector<double> weight(first.size(), 1.0);
  if (!params_.no_return_clears && params_.open_weight < 1.0) {
    std::vector<RayQuery> behind;
    std::vector<std::size_t> behind_of;
    for (std::size_t r = 0; r < first.size(); ++r) {
      if (!visible[r]) continue;
      behind.push_back({first[r].origin, first[r].direction, sensor_.range_m});
      behind_of.push_back(r);
    }
    const std::vector<RayAnswer> c = caster.castRays(behind, true);
    for (std::size_t k = 0; k < behind.size(); ++k) {
      if (!c[k].hit) weight[behind_of[k]] = params_.open_weight;
    }
  }
  std::vector<double> out(poses.size(), 0.0);
  if (seen != nullptr) seen->assign(poses.size(), {});
  for (std::size_t r = 0; r < first.size(); ++r) {
    if (!visible[r]) continue;
    out[ray_of[r].first] += weight[r];
    if (seen != nullptr) (*seen)[ray_of[r].first].push_back(ray_of[r].second);
  }
  return out;
}

}  // namespace surfront
