# Google Benchmark binaries. Names follow <Group>/<impl>/<case>; an impl starting with "baseline" is the
# baseline that scripts/bench_summary.py divides by (same group, same case, same binary).
set(SURFRONT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder with maps/ and worlds/")

function(surfront_add_benchmark name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE surfront benchmark::benchmark ${ARGN})
  target_compile_definitions(${name} PRIVATE SURFRONT_DATA_DIR="${SURFRONT_DATA_DIR}")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endfunction()

surfront_add_benchmark(bench_voxel_store)
surfront_add_benchmark(bench_free_space)
surfront_add_benchmark(bench_raycast)
surfront_add_benchmark(bench_pipeline)
surfront_add_benchmark(bench_nbv)
surfront_add_benchmark(bench_insert)
surfront_add_benchmark(bench_live)

# Experiment drivers (plain programs writing CSV for the plots in scripts/).
add_executable(sf_vs_ff sf_vs_ff.cpp)
target_link_libraries(sf_vs_ff PRIVATE surfront)
target_compile_definitions(sf_vs_ff PRIVATE SURFRONT_DATA_DIR="${SURFRONT_DATA_DIR}")
set_target_properties(sf_vs_ff PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench/drivers)

# The paper's simulated experiments (Table I, Fig. 6 / 7 data); scripts/reproduce runs it with the plots.
add_executable(reproduce_paper reproduce_paper.cpp)
target_link_libraries(reproduce_paper PRIVATE surfront)
target_compile_definitions(reproduce_paper PRIVATE SURFRONT_DATA_DIR="${SURFRONT_DATA_DIR}")
set_target_properties(reproduce_paper PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench/drivers)
