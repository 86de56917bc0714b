#include <surfront/kernels/free_space_pipeline.h>

#include <chrono>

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
  r.stages.push_back({"detect", r.frontier.size(), std::chrono::duration<double, std::milli>(t1 - start).count()});
  r.stages.push_back({"cluster", r.patches.size(), std::chrono::duration<double, std::milli>(t2 - t1).count()});
  r.total_ms = std::chrono::duration<double, std::milli>(t2 - start).count();
  return r;
}

}  // namespace surfront
