include(CMakePackageConfigHelpers)

foreach(dir engine kernels io sim)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/surfront/${dir}
          FILES_MATCHING PATTERN "*.h")
endforeach()
install(TARGETS surfront EXPORT surfrontTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(EXPORT surfrontTargets NAMESPACE surfront:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/surfrontConfig.cmake.in
  ${PROJECT_BINARY_DIR}/surfrontConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/surfrontConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/surfrontConfig.cmake ${PROJECT_BINARY_DIR}/surfrontConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surfront)
