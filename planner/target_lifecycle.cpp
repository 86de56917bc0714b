#include <surfront/planner/target_lifecycle.h>

#include <cmath>
#include <limits>

#include <surfront/core/error.h>
#include <surfront/core/param_table.h>

namespace surfront {

void LifecycleParams::validate() const {
  if (max_attempts < 1) throw ParameterError("lifecycle.max_attempts: " + std::to_string(max_attempts) + " is below 1");
  if (!(radius_m > 0.0 && radius_m <= 100.0)) {
    throw ParameterError("lifecycle.radius_m: " + formatValue(radius_m) + " m is out of range (0, 100]");
  }
  if (!(revealed_fraction >= 0.0 && revealed_fraction <= 1.0)) {
    throw ParameterError("lifecycle.revealed_fraction: " + formatValue(revealed_fraction) + " is out of range [0, 1]");
  }
}

TargetLifecycle::TargetLifecycle(const LifecycleParams& params) : params_(params) { params.validate(); }

std::ptrdiff_t TargetLifecycle::nearestSite(const Eigen::Vector3d& p, bool unresolvable_only) const {
  std::ptrdiff_t best = -1;
  double best_d2 = params_.radius_m * params_.radius_m;
  for (std::size_t i = 0; i < sites_.size(); ++i) {
    if (unresolvable_only && !sites_[i].unresolvable) continue;
    const double d2 = (sites_[i].p - p).squaredNorm();
    if (d2 <= best_d2) {
      best_d2 = d2;
      best = static_cast<std::ptrdiff_t>(i);
    }
  }
  return best;
}

std::vector<std::int64_t> TargetLifecycle::update(const std::vector<Eigen::Vector3d>& current, const VoxelStore& store,
                                                  int step) {
  const double r2 = params_.radius_m * params_.radius_m;
  for (const auto& [a, attempt_step] : pending_) {
    // The current target nearest to the attempted one, within the radius.
    std::ptrdiff_t near = -1;
    double near_d2 = r2;
    for (std::size_t i = 0; i < current.size(); ++i) {
      const double d2 = (current[i] - a.p).squaredNorm();
      if (d2 <= near_d2) {
        near_d2 = d2;
        near = static_cast<std::ptrdiff_t>(i);
      }
    }
    bool revealed = false;
    if (!a.cells.empty()) {
      std::size_t known = 0;
      for (const Index3& c : a.cells) known += store.state(c) != VoxelState::kUnknown ? 1 : 0;
      revealed = static_cast<double>(known) >= params_.revealed_fraction * static_cast<double>(a.cells.size());
    }
    const bool failed = near >= 0 && !revealed;
    std::ptrdiff_t s = nearestSite(a.p, false);
    if (!failed) {
      // Resolved, or progress: a site still being worked on starts over.
      if (s >= 0 && !sites_[static_cast<std::size_t>(s)].unresolvable) sites_.erase(sites_.begin() + s);
      continue;
    }
    if (s < 0) {
      TargetSite site;
      site.id = next_id_++;
      site.p = a.p;
      sites_.push_back(site);
      s = static_cast<std::ptrdiff_t>(sites_.size()) - 1;
    }
    TargetSite& site = sites_[static_cast<std::size_t>(s)];
    if (site.unresolvable) continue;
    ++site.attempts;
    site.steps.push_back(attempt_step);
    site.p = current[static_cast<std::size_t>(near)];
    if (site.attempts >= params_.max_attempts) {
      site.unresolvable = true;
      site.marked_step = step;
    }
  }
  pending_.clear();
  std::vector<std::int64_t> out(current.size(), -1);
  for (std::size_t i = 0; i < current.size(); ++i) {
    const std::ptrdiff_t s = nearestSite(current[i], true);
    if (s >= 0) out[i] = sites_[static_cast<std::size_t>(s)].id;
  }
  return out;
}

void TargetLifecycle::attempted(const std::vector<TargetAttempt>& targets, int step) {
  for (const TargetAttempt& a : targets) pending_.emplace_back(a, step);
}

const TargetSite* TargetLifecycle::site(std::uint32_t id) const {
  for (const TargetSite& s : sites_)
    if (s.id == id) return &s;
  return nullptr;
}

std::string TargetLifecycle::reason(const TargetSite& site) const {
  std::string steps;
  for (int s : site.steps) steps += (steps.empty() ? "" : ", ") + std::to_string(s);
  return std::to_string(site.attempts) + " views chosen for it (steps " + steps +
         ") left it a frontier with its predicted cells still Unknown";
}

}  // namespace surfront
