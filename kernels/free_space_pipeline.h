// The free-space frontier baseline (DESIGN.md §4) run like the surface pipeline: its stages, their
// outputs, wall times and counts, so the two methods compare on the same map (paper Fig. 6 and 7).
#pragma once

#include <vector>

#include <surfront/kernels/clustering.h>
#include <surfront/kernels/free_space_frontiers.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

struct FreeSpaceParams {
  ClusterParams cluster;
};

struct FreeSpaceResult {
  std::vector<Index3> frontier;         // free voxels with an Unknown face neighbour
  std::vector<FrontierPatch> patches;   // clusters of radius cluster.radius_m
  std::vector<StageRecord> stages;      // "detect", "cluster"
  double total_ms = 0.0;
};

// Runs detection and clustering. Throws ParameterError for bad parameters.
[[nodiscard]] FreeSpaceResult runFreeSpacePipeline(const VoxelStore& store,
                                                   const FreeSpaceParams& params = {},
                                                   bool threaded = true);

}  // namespace surfront
