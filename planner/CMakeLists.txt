# Next best view for a ground robot (paper section IV): ground map, path cost, view sampling, the view
# utility, the planner that runs them, and the clusters and visit order of its tour mode.
surfront_add_layer(planner
  SOURCES ground_map.cpp path_cost.cpp view_sampler.cpp view_utility.cpp view_gain.cpp target_lifecycle.cpp planner.cpp tour.cpp
  LAYERS kernels visibility)
