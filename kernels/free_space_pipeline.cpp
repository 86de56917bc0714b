#include <surfront/kernels/free_space_pipeline.h>

#include <chrono>

#include <surfront/core/timing.h>

namespace surfront {

FreeSpaceResult runFreeSpacePipeline(const VoxelStore& store, const FreeSpaceParams& params,
                                     bool threaded) {
  validateClusterParams(params.cluster, store.resolution());
  using Clock = std::chrono::steady_clock;
  FreeSpaceResult r;
  const auto start = Clock::now();
  r.frontier = detectFreeSpaceFrontiers(store, threaded);
  const auto t1 = Clock::now();
  r.patches = clusterFrontiers(store, r.frontier, params.cluster, threaded);
  const auto t2 = Clock::now();
  r.stages.push_back({"detect", r.frontier.size(), msBetween(start, t1)});
  r.stages.push_back({"cluster", r.patches.size(), msBetween(t1, t2)});
  r.total_ms = msBetween(start, t2);
  return r;
}

}  // namespace surfront
