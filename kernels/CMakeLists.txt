# The surface frontier stages (paper section III), one per file, the free-space baseline, and the
# pipelines that chain them. internal/: the indexes and the eigen solver the stages share, and the
# incremental pipeline's kept state.
surfront_add_layer(kernels
  SOURCES
    normals.cpp edges.cpp boundary_filter.cpp thinning.cpp contours.cpp segmentation.cpp
    representatives.cpp slot_index.cpp pipeline.cpp frontier_tracker.cpp
    free_space_frontiers.cpp clustering.cpp free_space_pipeline.cpp free_space_tracker.cpp
    internal/neighbor_index.cpp internal/surface_index.cpp internal/sym_eigen3.cpp internal/thinned_clusters.cpp
  LAYERS map)
surfront_fuzzed_sources(pipeline.cpp)
