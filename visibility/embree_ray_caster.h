// castRay for occupancy-only queries on the Embree scene of the map's surfaces (the Embree back end).
//
// EmbreeRayCaster answers occupancy-only queries (ignoreUnknownCells = true) by tracing the Visibility
// scene; it agrees with OctoMap except on rays that graze voxel edges and corners, where the two
// resolve the tie differently. Argument handling: ray_query.h.
#pragma once

#include <span>
#include <vector>

#include <Eigen/Core>
#include <octomap/octomap_types.h>

#include <surfront/map/voxel_store.h>
#include <surfront/visibility/ray_query.h>
#include <surfront/visibility/visibility.h>

namespace surfront {

// OctoMap's castRay on the Visibility scene (see the top of this file). Its queries are const and
// may run on several threads at once while the store and the scene stay unchanged.
class EmbreeRayCaster {
 public:
  // Keeps references to both; `visibility` must be the scene of `store` (kept up to date).
  EmbreeRayCaster(const VoxelStore& store, const Visibility& visibility);

  // castRay for occupancy-only queries: `ignore_unknown_cells` must be true (the scene holds
  // surfaces, not unknown space), else ParameterError. Hit, miss and the hit cell are OctoMap's up
  // to grazing ties. On a miss `end` is the centre of the cell containing the point where the ray
  // leaves maxRange (or OctoMap's key range), which may differ from OctoMap's end by a cell.
  [[nodiscard]] bool castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells = false,
                             double max_range = -1.0) const;

  // castRay on every query, in parallel; answer i is query i's. ParameterError as castRay, and
  // RayBatchError naming the first ray whose origin or direction holds a NaN or an infinity.
  [[nodiscard]] std::vector<RayAnswer> castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const;
  // The same on rays read in place, answers written in place (ray_query.h): answer i of castRays on
  // the view's queries goes to `answers` at i. Errors as above, thrown before any answer is written.
  void castRays(const RayBatchView& rays, const RayAnswerView& answers,
                bool ignore_unknown_cells) const;

 private:
  // Both castRays, once their arguments are checked: the rays of `rays` (internal/ray_batch.h's
  // QueryRays or ViewRays), the answers to answers.set(i, answer).
  template <class Rays, class Answers>
  void castBatch(const Rays& rays, const Answers& answers) const;
  // castRay into `answer`, whose `end` is left unchanged where castRay leaves it.
  void cast(VoxelAccessor& accessor, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
            double max_range, RayAnswer* answer) const;

  const VoxelStore* store_;
  const Visibility* visibility_;
};

}  // namespace surfront
