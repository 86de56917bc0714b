// What both ray casters' castRays share: the argument check of a batch and the parallel loop over it.
#pragma once

#include <cstddef>
#include <span>
#include <vector>

#include <tbb/blocked_range.h>

#include <surfront/core/parallel.h>
#include <surfront/visibility/ray_query.h>

namespace surfront {

// Throws ParameterError naming the first ray whose origin or direction holds a NaN or an infinity.
void checkRayQueries(std::span<const RayQuery> rays);

// The answers of `rays`, cast_one(range, &answers) filling each range of them, ranges in parallel.
template <class Caster>
std::vector<RayAnswer> castAll(std::span<const RayQuery> rays, const Caster& cast_one) {
  std::vector<RayAnswer> out(rays.size());
  parallelFor(tbb::blocked_range<std::size_t>(0, rays.size(), 64),
              [&](const tbb::blocked_range<std::size_t>& r) { cast_one(r, &out); });
  return out;
}

}  // namespace surfront
