// What both ray casters' castRays share: the argument check of a batch, the rays and answers as
// their loops read and write them, and the parallel loop over a batch.
#pragma once

#include <cstddef>
#include <span>

#include <Eigen/Core>
#include <tbb/blocked_range.h>

#include <surfront/core/parallel.h>
#include <surfront/visibility/ray_query.h>

namespace surfront {

// Throws RayBatchError naming the first ray whose origin or direction holds a NaN or an infinity.
void checkRayQueries(std::span<const RayQuery> rays);

// A batch's rays as castRays' loops read them, one accessor per layout, so that one loop serves
// both: ray i's origin, direction and max_range.
struct QueryRays {
  std::span<const RayQuery> rays;

  [[nodiscard]] std::size_t size() const { return rays.size(); }
  [[nodiscard]] const Eigen::Vector3f& origin(std::size_t i) const { return rays[i].origin; }
  [[nodiscard]] const Eigen::Vector3f& direction(std::size_t i) const { return rays[i].direction; }
  [[nodiscard]] double maxRange(std::size_t i) const { return rays[i].max_range; }
};

struct ViewRays {
  const RayBatchView* view;

  [[nodiscard]] std::size_t size() const { return view->count; }
  [[nodiscard]] Eigen::Vector3f origin(std::size_t i) const { return view->origins.at(i); }
  [[nodiscard]] Eigen::Vector3f direction(std::size_t i) const { return view->directions.at(i); }
  [[nodiscard]] double maxRange(std::size_t i) const { return view->maxRange(i); }
};

// Where castRays' loops put ray i's answer: set(i, answer). RayAnswerView is the other.
struct VectorAnswers {
  RayAnswer* out;

  void set(std::size_t i, const RayAnswer& a) const { out[i] = a; }
};

// cast_range(range) for the ranges of rays [0, count), in parallel.
template <class CastRange>
void castInParallel(std::size_t count, const CastRange& cast_range) {
  parallelFor(tbb::blocked_range<std::size_t>(0, count, 64), cast_range);
}

}  // namespace surfront
