include(GoogleTest)

# Real data lives beside the repository (docs/design.md §9); tests read it from there, never copy it.
set(SURFRONT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder with maps/ and worlds/")

add_library(surfront_test_utils STATIC test_utils.cpp)
target_link_libraries(surfront_test_utils PUBLIC surfront GTest::gtest)
target_compile_definitions(surfront_test_utils PUBLIC
  SURFRONT_DATA_DIR="${SURFRONT_DATA_DIR}"
  SURFRONT_CLI="$<TARGET_FILE:surfront_cli>")
target_include_directories(surfront_test_utils PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(surfront_test_utils PRIVATE -Wall -Wextra)

# One precompiled header for every test program: GoogleTest, Eigen and test_utils.h (OctoMap, the voxel
# store) are otherwise parsed again for each test source, which is most of a small test's compile time.
# Kept to these headers: every header in it is compiled in every test, used or not. OFF to check that
# each test source includes what it uses.
option(SURFRONT_TEST_PCH "Compile the tests with one shared precompiled header" ON)
if(SURFRONT_TEST_PCH)
  target_precompile_headers(surfront_test_utils PRIVATE
    <cmath> <random> <string> <vector> <gtest/gtest.h> <Eigen/Core>
    "${CMAKE_CURRENT_SOURCE_DIR}/test_utils.h")
endif()

# One tests/test_<module>.cpp per module.
function(surfront_add_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE surfront_test_utils GTest::gtest_main ${ARGN})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  if(SURFRONT_TEST_PCH)
    target_precompile_headers(${name} REUSE_FROM surfront_test_utils)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)
endfunction()

surfront_add_test(test_voxel_store)
surfront_add_test(test_octomap_io)
surfront_add_test(test_octree_insert)
surfront_add_test(test_live_map)
surfront_add_test(test_scan_graph)
add_dependencies(test_scan_graph surfront_cli)
surfront_add_test(test_cli)
add_dependencies(test_cli surfront_cli)
surfront_add_test(test_pipeline)
surfront_add_test(test_frontier_tracker)
surfront_add_test(test_free_space_frontiers)
surfront_add_test(test_free_space_tracker)
surfront_add_test(test_clustering)
surfront_add_test(test_thinning)
surfront_add_test(test_contours)
surfront_add_test(test_neighbor_index)
surfront_add_test(test_slot_index)
surfront_add_test(test_thinned_clusters)
surfront_add_test(test_segmentation)
surfront_add_test(test_representatives)
surfront_add_test(test_ray_gain)
surfront_add_test(test_ray_cast)
surfront_add_test(test_ray_batch)
surfront_add_test(test_ray_caster_update)
surfront_add_test(test_ray_file)
surfront_add_test(test_visibility)
surfront_add_test(test_normals)
surfront_add_test(test_edges)
surfront_add_test(test_boundary_filter)
surfront_add_test(test_ground_map)
surfront_add_test(test_path_cost)
surfront_add_test(test_tour)
surfront_add_test(test_target_lifecycle)
surfront_add_test(test_view_gain)
surfront_add_test(test_nbv)
add_dependencies(test_nbv surfront_cli)
surfront_add_test(test_mt19937_64)
surfront_add_test(test_sym_eigen3)
surfront_add_test(test_render)
surfront_add_test(test_world)
surfront_add_test(test_sim)
surfront_add_test(test_oracle)
surfront_add_test(test_cli_explore)
add_dependencies(test_cli_explore surfront_cli)
surfront_add_test(test_determinism)
add_dependencies(test_determinism surfront_cli)

# scripts/tsan's self-check: a deliberate race that ThreadSanitizer must report (tsan_canary.cpp).
if("thread" IN_LIST SURFRONT_SANITIZE)
  add_executable(tsan_canary tsan_canary.cpp)
  target_link_libraries(tsan_canary PRIVATE surfront)
endif()

# The installed package: install into a scratch prefix, build examples/consumer against it, run it.
# A sanitized build installs an instrumented static library: the consumer links the same runtime.
set(SURFRONT_CONSUMER_FLAGS "")
if(SURFRONT_SANITIZE)
  string(REPLACE ";" "," _consumer_san "${SURFRONT_SANITIZE}")
  set(SURFRONT_CONSUMER_FLAGS "-fsanitize=${_consumer_san}")
endif()
add_test(NAME install_consumer
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBUILD_DIR=${PROJECT_BINARY_DIR}
          "-DCONSUMER_FLAGS=${SURFRONT_CONSUMER_FLAGS}"
          -DWORK_DIR=${PROJECT_BINARY_DIR}/consumer_check -DGENERATOR=${CMAKE_GENERATOR}
          -P ${PROJECT_SOURCE_DIR}/cmake/CheckConsumer.cmake)
set_tests_properties(install_consumer PROPERTIES TIMEOUT 600)

# Every #include points down the layer order (scripts/check_layers).
add_test(NAME check_layers COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_layers)

# The Python module (python/): the pytest suite, the examples (headless) and the installed package.
# PYTHONPATH is the build tree's package; a missing module fails the tests, never skips them.
if(SURFRONT_PYTHON)
  set(_py_env "PYTHONPATH=${PROJECT_BINARY_DIR}/python" "SURFRONT_DATA_DIR=${SURFRONT_DATA_DIR}"
              "SURFRONT_CLI=$<TARGET_FILE:surfront_cli>" "MPLBACKEND=Agg")
  add_test(NAME python_tests
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider --basetemp=${PROJECT_BINARY_DIR}/python_tests_tmp
            ${PROJECT_SOURCE_DIR}/tests/python)
  set_tests_properties(python_tests PROPERTIES ENVIRONMENT "${_py_env}" TIMEOUT 900)
  set(_py_example_dir ${PROJECT_BINARY_DIR}/python_examples)
  file(MAKE_DIRECTORY ${_py_example_dir})
  add_test(NAME python_example_frontiers
    COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/frontiers_plot.py --out frontiers.png
    WORKING_DIRECTORY ${_py_example_dir})
  add_test(NAME python_example_rays
    COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/rays_vs_numpy.py --rays 1000000
    WORKING_DIRECTORY ${_py_example_dir})
  add_test(NAME python_example_mission
    COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/mission_coverage.py --world tiny
            --out coverage.png
    WORKING_DIRECTORY ${_py_example_dir})
  set_tests_properties(python_example_frontiers python_example_rays python_example_mission
                       PROPERTIES ENVIRONMENT "${_py_env};SURFRONT_CACHE_DIR=${_py_example_dir}/cache" TIMEOUT 300)
  # `cmake --install --component python` into a scratch prefix, then import it from there alone.
  add_test(NAME python_install
    COMMAND sh -c "rm -rf \"$1\" && \"$2\" --install \"$3\" --component python --prefix \"$1\" >/dev/null && cd / && PYTHONPATH=\"$1/${SURFRONT_PYTHON_INSTALL_DIR}\" \"$4\" -c 'import surfront, sys; assert surfront.__file__.startswith(sys.argv[1]), surfront.__file__; surfront.Map.from_points([[0.05, 0.05, 0.05]]); print(surfront.__file__)' \"$1\""
            sh ${PROJECT_BINARY_DIR}/python_install_check ${CMAKE_COMMAND} ${PROJECT_BINARY_DIR} ${Python3_EXECUTABLE})
  set_tests_properties(python_install PROPERTIES TIMEOUT 120)
endif()
