# File formats and writers: frontier, view and mission results, ray files, world files (meshes through
# Assimp, Gazebo SDF through tinyxml2; private: no installed header includes them).
surfront_add_layer(io
  SOURCES frontier_writers.cpp nbv_writers.cpp mission_writers.cpp ray_file.cpp scan_graph.cpp world_loader.cpp
  LAYERS sim
  PUBLIC nlohmann_json::nlohmann_json
  PRIVATE assimp::assimp tinyxml2::tinyxml2)
surfront_fuzzed_sources(ray_file.cpp scan_graph.cpp world_loader.cpp)
