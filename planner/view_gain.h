// Information gain of candidate views from what the map knows (docs/design.md §6.3): the Unknown
// space each frontier target borders, ray-cast from the view through the store with OctoMap's exact
// traversal. This is the paper's future work ("utilizing surface projection vector information to
// generate more accurate information gain estimates"): a view that resolves a frontier looks at the
// Unknown cells beyond it, where its surface continues along s; a view that grazes the frontier, or sees
// its known side only, does not.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <surfront/map/voxel_store.h>
#include <surfront/planner/view_sampler.h>
#include <surfront/visibility/exact_ray_caster.h>

namespace surfront {

// How a target's probe cells are laid out and when a view sees one.
struct ProbeGainParams {
  // Probes continue the target's surface along s (a patch's n) this far beyond it, one per voxel.
  double depth_m = 0.4;
  // Probes across a representative's piece, along its tangent: at most this many, spread over its
  // length (one for a piece shorter than two voxels, and for patches).
  int across = 3;
  // A probe on a continued surface is seen when the ray meets that surface (normal n) at most this far
  // from head-on: beyond it the ray grazes the surface and returns too few points to map it.
  double max_incidence_rad = 1.3962634015954636;  // 80 degrees
  // How much Unknown space a ray may cross before it reaches the probe (the world there may block
  // it). The space between a view and a frontier is mostly free, so the default is the sensor's range.
  double max_unknown_m = 3.5;
  // A ray that reaches a probe maps it only if it returns: from the continued surface, if there is
  // one, or from whatever lies behind within range. When the map shows a surface behind the probe along
  // the ray, within range, the probe counts whole; otherwise (the continuation may be open air: a
  // door frame, the end of a wall) it counts this much, since OctoMap leaves the cells of a ray without
  // a return Unknown. Rays without a return that clear free space (no_return_clears) count whole.
  double open_weight = 0.3;
  bool no_return_clears = false;

  // Throws ParameterError naming the parameter.
  void validate() const;
};

// The probe cells of a set of targets over one store, and the gain of sensor poses: the number of
// distinct probe cells a pose sees. Keeps references to the store and the targets, which must outlive
// it; immutable once built, so any number of threads may query it.
class ProbeGain {
 public:
  // Lays out every target's probes (Unknown voxels only: a continuation the map already knows is no
  // gain). Throws ParameterError for bad parameters.
  ProbeGain(const VoxelStore& store, const std::vector<ViewTarget>& targets, const SensorModel& sensor,
            const ProbeGainParams& params);

  // Per pose, the distinct probe cells it sees, each weighted by the chance that its ray returns
  // (open_weight): within range and both fields of view, facing the continued surface
  // (max_incidence_rad), and reached by the ray from the sensor without an occupied cell and across at
  // most max_unknown_m of Unknown cells (ExactRayCaster, so the cells OctoMap's castRay visits).
  // `seen`, when given, receives per pose the ids of the probes it sees, ascending. The same for any
  // thread count.
  [[nodiscard]] std::vector<double> gains(std::span<const SensorPose> poses,
                                          std::vector<std::vector<std::uint32_t>>* seen = nullptr,
                                          bool threaded = true) const;

  // The distinct probe cells, by id.
  [[nodiscard]] const std::vector<Index3>& probes() const { return probes_; }
  // The probe ids of target i (into the targets given to the constructor), ascending.
  [[nodiscard]] std::span<const std::uint32_t> probesOf(std::size_t i) const;
  // The targets each probe belongs to (a probe near two targets belongs to both), by probe id.
  [[nodiscard]] std::span<const std::uint32_t> targetsOf(std::uint32_t probe) const;

 private:
  const VoxelStore* store_;
  const std::vector<ViewTarget>* targets_;
  SensorModel sensor_;
  ProbeGainParams params_;
  std::vector<Index3> probes_;
  std::vector<Eigen::Vector3d> probe_normal_;  // the normal of the surface the probe continues
  std::vector<std::uint32_t> target_begin_, target_probes_;  // CSR: target -> probes
  std::vector<std::uint32_t> probe_begin_, probe_targets_;   // CSR: probe -> targets
  ExactRayCaster caster_;  // over store_, made once for every gains() call
};

}  // namespace surfront
