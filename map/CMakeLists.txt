# The voxel block store, its conversion from and to OctoMap trees and files, OctoMap's DDA.
surfront_add_layer(map
  SOURCES live_map.cpp octomap_io.cpp octree_insert.cpp voxel_store.cpp
  LAYERS core
  PUBLIC octomap octomath Eigen3::Eigen tsl::robin_map)
surfront_fuzzed_sources(octomap_io.cpp voxel_store.cpp)
# The insertion's AVX-512 lanes reproduce OctoMap's DDA arithmetic and are compiled for an instruction
# set with fused multiply-adds: a * b + c must stay two roundings.
set_property(SOURCE octree_insert.cpp APPEND PROPERTY COMPILE_OPTIONS -ffp-contract=off)
