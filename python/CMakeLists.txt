# The `surfront` Python module (pybind11): python/surfront/ is the package (__init__.py, __init__.pyi,
# py.typed), _surfront the compiled extension. The build tree's python/ folder is an importable copy of
# the package (PYTHONPATH=build/python); `cmake --install` puts it into the interpreter's
# site-packages under the install prefix (SURFRONT_PYTHON_INSTALL_DIR).
pybind11_add_module(_surfront MODULE NO_EXTRAS surfront_py.cpp)
target_link_libraries(_surfront PRIVATE surfront::surfront nlohmann_json::nlohmann_json)
target_compile_options(_surfront PRIVATE -Wall -Wextra)
set(SURFRONT_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/surfront)
set_target_properties(_surfront PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SURFRONT_PYTHON_PACKAGE_DIR})

# The package's pure-Python files, copied next to the extension whenever they change.
set(_py_files __init__.py __init__.pyi py.typed)
set(_py_outputs "")
foreach(f ${_py_files})
  add_custom_command(OUTPUT ${SURFRONT_PYTHON_PACKAGE_DIR}/${f}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/surfront/${f}
                             ${SURFRONT_PYTHON_PACKAGE_DIR}/${f}
                     DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/surfront/${f})
  list(APPEND _py_outputs ${SURFRONT_PYTHON_PACKAGE_DIR}/${f})
endforeach()
add_custom_target(surfront_python_files ALL DEPENDS ${_py_outputs})
add_dependencies(_surfront surfront_python_files)

# Where `cmake --install` puts the package, relative to the install prefix: the interpreter's own
# platlib relative to its scheme's prefix (Debian: lib/python3.11/dist-packages, which is on
# /usr/local's sys.path), so that `--prefix DIR` installs under DIR/lib/python3.X/... too.
if(NOT DEFINED SURFRONT_PYTHON_INSTALL_DIR)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c [=[
import os, sysconfig
scheme = sysconfig.get_default_scheme()
mark = os.sep + "__surfront_prefix__"
p = sysconfig.get_path("platlib", scheme, vars={"base": mark, "platbase": mark})
rel = os.path.relpath(p, mark)
# Debian's posix_local scheme puts "local/" under the prefix; the install prefix already is /usr/local.
if scheme == "posix_local" and rel.startswith("local" + os.sep):
    rel = rel[len("local" + os.sep):]
print(rel, end="")
]=]
    OUTPUT_VARIABLE _py_rel RESULT_VARIABLE _py_rc)
  if(_py_rc OR _py_rel STREQUAL "")
    set(_py_rel "${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages")
  endif()
  set(SURFRONT_PYTHON_INSTALL_DIR "${_py_rel}" CACHE STRING
      "Where cmake --install puts the surfront Python package (relative: under the install prefix)")
endif()
message(STATUS "surfront Python module for ${Python3_EXECUTABLE} (${Python3_VERSION}); installs into "
               "<prefix>/${SURFRONT_PYTHON_INSTALL_DIR}")
install(TARGETS _surfront LIBRARY DESTINATION ${SURFRONT_PYTHON_INSTALL_DIR}/surfront COMPONENT python)
foreach(f ${_py_files})
  install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/surfront/${f} DESTINATION ${SURFRONT_PYTHON_INSTALL_DIR}/surfront
          COMPONENT python)
endforeach()
