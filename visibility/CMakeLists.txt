# Visibility against the map: the Embree scene of its surfaces, the exact (OctoMap-identical) and the
# Embree ray casters, and the ray-cast information gain.
surfront_add_layer(visibility
  SOURCES visibility.cpp ray_query.cpp exact_ray_caster.cpp embree_ray_caster.cpp ray_gain.cpp
  LAYERS map
  PUBLIC embree)
if(SURFRONT_UNITY_BUILD)
  # The exact caster's loops are compiled alone: in a unity translation unit GCC's inlining limits
  # count the whole unit, and it inlines less into them.
  set_source_files_properties(exact_ray_caster.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
endif()
# The exact caster reproduces OctoMap's float and double arithmetic bit for bit. Its AVX-512 lanes are
# compiled for an instruction set with fused multiply-adds: a * b + c must stay two roundings.
set_property(SOURCE exact_ray_caster.cpp APPEND PROPERTY COMPILE_OPTIONS -ffp-contract=off)
