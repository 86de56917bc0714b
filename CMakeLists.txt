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
    # accessors from inlining, which makes the sanitized suite too slow for CI (see the file).
    add_compile_options(-fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/cmake/sanitize-ignorelist.txt)
  endif()
endif()

# The library: one target per layer folder, each linked only to the layers below it
# (cmake/SurfrontLayers.cmake). Headers are included as <surfront/<layer>/<file>.h>, in the tree through
# a link from the build's include folder to the source root, and installed under include/surfront/.
set(SURFRONT_BUILD_INCLUDE ${PROJECT_BINARY_DIR}/include)
file(MAKE_DIRECTORY ${SURFRONT_BUILD_INCLUDE})
file(CREATE_LINK ${PROJECT_SOURCE_DIR} ${SURFRONT_BUILD_INCLUDE}/surfront SYMBOLIC)
find_package(assimp 5 REQUIRED)
find_package(tinyxml2 REQUIRED)
# Unity build: each layer's sources compiled eight to a translation unit, so Eigen's, OctoMap's and
# TBB's headers are parsed a few times instead of once per source (CI builds the project three times).
# Sources with their own compile options are compiled alone. OFF for one translation unit per source,
# e.g. to check that each source includes what it uses.
option(SURFRONT_UNITY_BUILD "Compile the library and the command line as unity builds" ON)
include(cmake/SurfrontLayers.cmake)
foreach(layer core map kernels visibility planner sim io render)
  add_subdirectory(${layer})
endforeach()
# surfront::surfront: every layer.
add_library(surfront INTERFACE)
add_library(surfront::surfront ALIAS surfront)
get_property(_surfront_layers GLOBAL PROPERTY SURFRONT_LAYERS)
target_link_libraries(surfront INTERFACE ${_surfront_layers})
set_target_properties(surfront PROPERTIES EXPORT_NAME surfront)

if(SURFRONT_BUILD_APPS)
  add_subdirectory(apps)
endif()

# The Python module (python/): ON when Python 3 (interpreter, headers, numpy) and pybind11 are found.
# Debian's /usr/bin/python3 is preferred, so an interpreter earlier on PATH (a pyenv shim) is not picked.
if(NOT DEFINED SURFRONT_PYTHON OR SURFRONT_PYTHON)
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python interpreter the module is built for")
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module NumPy QUIET)
  if(Python3_FOUND)
    find_package(pybind11 CONFIG QUIET)
  endif()
endif()
# A sanitized build would need its runtime preloaded into the interpreter: the module is off there.
if(Python3_FOUND AND pybind11_FOUND AND NOT SURFRONT_SANITIZE)
  set(_surfront_python_default ON)
else()
  set(_surfront_python_default OFF)
endif()
option(SURFRONT_PYTHON "Build the surfront Python module (needs Python 3 with numpy and pybind11)"
       ${_surfront_python_default})
if(SURFRONT_PYTHON)
  if(NOT Python3_FOUND OR NOT pybind11_FOUND)
    message(FATAL_ERROR "SURFRONT_PYTHON needs Python 3 (interpreter, headers, numpy) and pybind11 "
                        "(Debian: python3-dev python3-numpy pybind11-dev), or -DSURFRONT_PYTHON=OFF")
  endif()
  add_subdirectory(python)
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
