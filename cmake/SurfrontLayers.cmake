# One static (or shared, with BUILD_SHARED_LIBS) library per layer folder, linked only to the layers
# below it, so that the compiler and the linker enforce the order docs/design.md describes:
#   core -> map -> kernels -> visibility -> planner -> sim -> io -> render -> apps
# (scripts/check_layers checks the #include lines against the same order).
#
# surfront_add_layer(<name> SOURCES <files> [LAYERS <lower layers>] [PUBLIC <libs>] [PRIVATE <libs>])
# makes target surfront_<name> (exported as surfront::<name>) from <name>/<files>, and installs the
# folder's public headers (everything but internal/) under include/surfront/<name>/.
function(surfront_add_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;LAYERS;PUBLIC;PRIVATE" ${ARGN})
  set(target surfront_${name})
  list(TRANSFORM L_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/${name}/)
  add_library(${target} ${L_SOURCES})
  add_library(surfront::${name} ALIAS ${target})
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${SURFRONT_BUILD_INCLUDE}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  list(TRANSFORM L_LAYERS PREPEND surfront_)
  target_link_libraries(${target} PUBLIC ${L_LAYERS} ${L_PUBLIC} PRIVATE ${L_PRIVATE})
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME ${name})
  if(SURFRONT_UNITY_BUILD)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  endif()
  install(TARGETS ${target} EXPORT surfrontTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${name}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/surfront/${name}
          FILES_MATCHING PATTERN "*.h" PATTERN "internal" EXCLUDE)
  set_property(GLOBAL APPEND PROPERTY SURFRONT_LAYERS ${target})
endfunction()

# Source files compiled with their own options (fuzz instrumentation, floating-point contraction):
# properties of a source are kept per directory, so each layer's CMakeLists.txt sets its own through
# this helper.
function(surfront_fuzzed_sources)
  if(SURFRONT_FUZZ)
    set_property(SOURCE ${ARGN} APPEND PROPERTY COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
  endif()
endfunction()
