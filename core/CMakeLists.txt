# Errors, parallel loops, timing, parameter tables, atomic files, the sampler's RNG.
surfront_add_layer(core
  SOURCES atomic_file.cpp param_table.cpp
  PUBLIC TBB::tbb)
surfront_fuzzed_sources(param_table.cpp)
