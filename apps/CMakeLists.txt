add_executable(surfront_cli main.cpp cli_common.cpp cmd_info.cpp cmd_demo.cpp cmd_frontiers.cpp cmd_raycast.cpp cmd_nbv.cpp cmd_render.cpp cmd_explore.cpp cmd_live.cpp explore_images.cpp)
target_link_libraries(surfront_cli PRIVATE surfront CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(surfront_cli PRIVATE -Wall -Wextra -Wpedantic)
if(SURFRONT_UNITY_BUILD)
  # CLI11 and nlohmann/json are most of each command's compile time.
  set_target_properties(surfront_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
endif()
set_target_properties(surfront_cli PROPERTIES OUTPUT_NAME surfront RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
install(TARGETS surfront_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
