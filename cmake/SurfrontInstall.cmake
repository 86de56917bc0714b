include(CMakePackageConfigHelpers)

# The layers install their own libraries and public headers (cmake/SurfrontLayers.cmake); this is the
# umbrella target and the package files.
install(TARGETS surfront EXPORT surfrontTargets)
install(EXPORT surfrontTargets NAMESPACE surfront:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/surfrontConfig.cmake.in
  ${PROJECT_BINARY_DIR}/surfrontConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/surfrontConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/surfrontConfig.cmake ${PROJECT_BINARY_DIR}/surfrontConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
