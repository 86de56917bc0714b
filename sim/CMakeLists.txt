# Simulation: worlds, the depth sensor, the mapper, the observable-surface ground truth, missions, the
# clairvoyant oracle.
surfront_add_layer(sim
  SOURCES world.cpp box_world.cpp depth_sensor.cpp mapper.cpp ground_truth.cpp mission.cpp oracle.cpp
  LAYERS planner)
surfront_fuzzed_sources(world.cpp)
