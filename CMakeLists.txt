cmake_minimum_required(VERSION 3.22)
project(surfront VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SURFRONT_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SURFRONT_BUILD_BENCHMARKS "Build the Google Benchmark binaries in bench/" ON)
option(SURFRONT_BUILD_APPS "Build the surfront command line" ON)
set(SURFRONT_SANITIZE "" CACHE STRING "Sanitizers to build with: '', 'address;undefined' or 'thread'")

# Hardware popcount: the kernels count mask bits in their inner loops, and x86-64's baseline ABI turns
# std::popcount into a library call. Every x86-64 CPU since 2008 has the instruction.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  option(SURFRONT_POPCNT "Compile with -mpopcnt (x86-64)" ON)
  if(SURFRONT_POPCNT)
    add_compile_options(-mpopcnt)
  endif()
endif()

include(GNUInstallDirs)
include(cmake/SurfrontDependencies.cmake)

option(SURFRONT_FUZZ "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)
if(SURFRONT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SURFRONT_FUZZ needs clang (configure with CXX=clang++)")
  endif()
  # Fuzzing without ASan + UBSan finds only crashes: they are the default. scripts/sanitize builds the
  # fuzz targets, the tests and the command line in one such tree (build-sanitize/).
  if(NOT SURFRONT_SANITIZE)
    set(SURFRONT_SANITIZE "address;undefined")
  endif()
endif()

if(SURFRONT_SANITIZE)
  string(REPLACE ";" "," _san "${SURFRONT_SANITIZE}")
  add_compile_options(-fsanitize=${_san} -fno-omit-frame-pointer)
  # Reports need file:line; a build type with debug info (RelWithDebInfo, Debug) already has it.
  if(NOT CMAKE_BUILD_TYPE MATCHES "Deb")
    add_compile_options(-g)
  endif()
  add_link_options(-fsanitize=${_san})
  if("undefined" IN_LIST SURFRONT_SANITIZE AND CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    # No UBSan checks inside Eigen's, OctoMap's and robin_map's headers: they would stop their small
    # accessors from inlining and slow the sanitized suite several times (see the file).
    add_compile_options(-fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/cmake/sanitize-ignorelist.txt)
  endif()
endif()

# The library: engine, kernels, io, sim. Headers include each other by relative path, so the same
# `#include <surfront/engine/voxel_store.h>` works in the tree (via the build include dir) and installed.
file(GLOB SURFRONT_SOURCES CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/engine/*.cpp ${PROJECT_SOURCE_DIR}/kernels/*.cpp
  ${PROJECT_SOURCE_DIR}/io/*.cpp ${PROJECT_SOURCE_DIR}/sim/*.cpp)
add_library(surfront ${SURFRONT_SOURCES})
add_library(surfront::surfront ALIAS surfront)
target_compile_options(surfront PRIVATE -Wall -Wextra -Wpedantic)
# In the tree, <surfront/...> resolves through a link to the source root.
set(SURFRONT_BUILD_INCLUDE ${PROJECT_BINARY_DIR}/include)
file(MAKE_DIRECTORY ${SURFRONT_BUILD_INCLUDE})
file(CREATE_LINK ${PROJECT_SOURCE_DIR} ${SURFRONT_BUILD_INCLUDE}/surfront SYMBOLIC)
target_include_directories(surfront PUBLIC
  $<BUILD_INTERFACE:${SURFRONT_BUILD_INCLUDE}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(surfront
  PUBLIC octomap octomath Eigen3::Eigen TBB::tbb tsl::robin_map embree
  PUBLIC nlohmann_json::nlohmann_json)
# stb_image_write for PNG renders (libstb-dev ships it compiled in libstb).
target_link_libraries(surfront PRIVATE stb)
# World files (io/world_loader): meshes through Assimp, Gazebo SDF through tinyxml2. Private: no
# installed header includes them (a static library still needs them found by its consumers, see
# cmake/surfrontConfig.cmake.in).
find_package(assimp 5 REQUIRED)
find_package(tinyxml2 REQUIRED)
target_link_libraries(surfront PRIVATE assimp::assimp tinyxml2::tinyxml2)
set_target_properties(surfront PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME surfront)
# Unity build: the library's sources compiled eight to a translation unit, so Eigen's, OctoMap's and
# TBB's headers are parsed 5 times instead of 40 (measured here on 2 cores: the library in 65 s instead
# of 110 s, the command line in 23 s instead of 75 s; CI builds the project three times). Sources with
# their own compile options (the fuzzed readers) are compiled alone. OFF for one translation unit per
# source, e.g. to check that each source includes what it uses.
option(SURFRONT_UNITY_BUILD "Compile the library and the command line as unity builds" ON)
if(SURFRONT_UNITY_BUILD)
  set_target_properties(surfront PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  # The ray casters' loops are compiled alone: in a unity translation unit GCC inlines less into them
  # (its growth limits count the whole unit), and the exact back end cast its rays 8% slower
  # (bench_raycast Raycast/exact/geb079_gain_t1: 66.7 ms in a unit, 61.8 ms alone).
  set_source_files_properties(engine/ray_cast.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
endif()
# The exact ray caster reproduces OctoMap's float and double arithmetic bit for bit. Its AVX-512 lanes
# are compiled for an instruction set with fused multiply-adds: a * b + c must stay two roundings.
set_source_files_properties(engine/ray_cast.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
if(SURFRONT_FUZZ)
  # libFuzzer's coverage feedback only in the sources the fuzz targets exercise (the readers and what
  # they call); only the fuzz targets link libFuzzer itself (-fsanitize=fuzzer, fuzz/CMakeLists.txt), so
  # the tests and the command line built in the same tree keep their own main(). The kernels stay
  # uninstrumented: a comparison callback in their inner loops would slow the sanitized test suite for
  # no fuzzing gain.
  set_source_files_properties(
    io/octomap_io.cpp io/ray_file.cpp io/world_loader.cpp engine/voxel_store.cpp engine/pipeline.cpp
    engine/param_table.cpp sim/world.cpp
    PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()

if(SURFRONT_BUILD_APPS)
  add_subdirectory(apps)
endif()

if(SURFRONT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(SURFRONT_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

if(SURFRONT_FUZZ)
  add_subdirectory(fuzz)
endif()

include(cmake/SurfrontInstall.cmake)
