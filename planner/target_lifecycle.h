// What an exploration loop remembers about its frontier targets from one decision to the next
// (docs/design.md §6.5). The detectors run afresh on every map, so a target has no identity of its own:
// a site is where targets were, matched by distance. A site whose target stays a frontier after
// max_attempts views chosen to resolve it is unresolvable (the sensor cannot map it from where the
// planner can put it: a corner, a grazing angle, a gap too narrow), and every target there is left out
// from then on. Both methods use it alike.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <surfront/map/voxel_store.h>

namespace surfront {

// When a target is given up.
struct LifecycleParams {
  // Views chosen for a target that left it a frontier, before it is given up.
  int max_attempts = 2;
  // A target within this distance of a site's is that site's.
  double radius_m = 0.3;
  // An attempt counts as progress, whatever the frontier did, when at least this fraction of the
  // cells the view was predicted to see for the target became known.
  double revealed_fraction = 0.5;

  // Throws ParameterError naming the parameter.
  void validate() const;
};

// One place targets were attempted at.
struct TargetSite {
  std::uint32_t id = 0;          // stable over the loop, in order of creation
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // where its target was last seen
  int attempts = 0;              // views chosen for it that left it a frontier
  bool unresolvable = false;
  int marked_step = -1;          // the step it became unresolvable
  std::vector<int> steps;        // the steps whose views were chosen for it
};

// A target a chosen view was predicted to resolve: where it is, and the cells the view was predicted
// to see for it (empty when the gain predicts no cells, as Eq. 1's and the baseline's do not).
struct TargetAttempt {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  std::vector<Index3> cells;
};

// The sites of one exploration loop. Not thread-safe.
class TargetLifecycle {
 public:
  // Throws ParameterError for bad parameters.
  explicit TargetLifecycle(const LifecycleParams& params = {});

  // Before planning at `step`: settles the attempts recorded since the last call against this step's
  // targets and the map (an attempt failed when a current target lies within radius_m of it and fewer
  // than revealed_fraction of its cells are known now; each failure adds one to its site's attempts,
  // and max_attempts make the site unresolvable; a site whose target is gone, or was revealed, is
  // forgotten). Returns, per current target, the id of the unresolvable site it belongs to, or -1.
  [[nodiscard]] std::vector<std::int64_t> update(const std::vector<Eigen::Vector3d>& current, const VoxelStore& store,
                                                 int step);
  // Records the targets the view chosen at `step` was predicted to resolve.
  void attempted(const std::vector<TargetAttempt>& targets, int step);

  // Every site, by id order; unresolvable ones are kept for the rest of the loop.
  [[nodiscard]] const std::vector<TargetSite>& sites() const { return sites_; }
  // The site with this id, or nullptr.
  [[nodiscard]] const TargetSite* site(std::uint32_t id) const;
  // Why a site was given up, in words.
  [[nodiscard]] std::string reason(const TargetSite& site) const;
  [[nodiscard]] const LifecycleParams& params() const { return params_; }

 private:
  // The index of the site nearest to p within radius_m (unresolvable ones first), or -1.
  [[nodiscard]] std::ptrdiff_t nearestSite(const Eigen::Vector3d& p, bool unresolvable_only) const;

  LifecycleParams params_;
  std::vector<TargetSite> sites_;
  std::uint32_t next_id_ = 0;
  std::vector<std::pair<TargetAttempt, int>> pending_;  // attempts and their steps
};

}  // namespace surfront
