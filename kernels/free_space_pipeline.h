// The free-space frontier baseline (docs/design.md §4) run like the surface pipeline: its stages, their
// outputs, wall times and counts, so the two methods compare on the same map (paper Fig. 6 and 7).
#pragma once

#include <vector>

#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Parameters of the free-space baseline: the detection has none, the clustering its patch radius.
struct FreeSpaceParams {
  ClusterParams cluster;
};

// Every output of the baseline, with the wall time and output count of each stage.
struct FreeSpaceResult {
  std::vector<Index3> frontier;         // free voxels with an Unknown face neighbour
  std::vector<FrontierPatch> patches;   // clusters of radius cluster.radius_m
  std::vector<StageRecord> stages;      // "detect", "cluster"
  double total_ms = 0.0;                // wall time of both stages
};

// Runs detection and clustering. Throws ParameterError for bad parameters. The result is the same for
// any thread count (but for the times).
[[nodiscard]] FreeSpaceResult runFreeSpacePipeline(const VoxelStore& store,
                                                   const FreeSpaceParams& params = {},
                                                   bool threaded = true);

}  // namespace surfront
