# Next best view for a ground robot (paper section IV): ground map, path cost, view sampling, the view
# utility, and the planner that runs them.
surfront_add_layer(planner
  SOURCES ground_map.cpp path_cost.cpp view_sampler.cpp view_utility.cpp planner.cpp
  LAYERS kernels visibility)
