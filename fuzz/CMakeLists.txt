# libFuzzer targets of every reader. Configure with clang and -DSURFRONT_FUZZ=ON (scripts/sanitize
# does): the tree is then built with ASan + UBSan, and the readers' sources with -fsanitize=fuzzer-no-link
# (surfront_fuzzed_sources in each layer's CMakeLists.txt).
foreach(name fuzz_map_reader fuzz_ray_file fuzz_params fuzz_sdf_world fuzz_scan_graph)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE surfront)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endforeach()
