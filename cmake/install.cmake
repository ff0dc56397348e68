# `cmake --install build --prefix P` installs the C++ libraries for other CMake projects
# (find_package(dynamem) with the imported targets dynamem::core and dynamem::client) and for
# pkg-config (dynamem.pc): the static libraries, their headers under P/include/dynamem (included
# as "core/...", "client/lib/...", "dynamem/v1/..." with that folder on the include path), the
# API's .proto files under P/share/dynamem/proto, and dynamemd and dynamem in P/bin.
include(CMakePackageConfigHelpers)
include(GNUInstallDirs)

set(DYNAMEM_INSTALL_INCLUDEDIR ${CMAKE_INSTALL_INCLUDEDIR}/dynamem)
set(DYNAMEM_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/dynamem)

foreach(target dynamem_core dynamem_proto dynamem_wire dynamem_durable_file dynamem_client)
  string(REPLACE "dynamem_" "" export_name ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${export_name})
  target_include_directories(${target} INTERFACE
    $<INSTALL_INTERFACE:${DYNAMEM_INSTALL_INCLUDEDIR}>)
endforeach()
install(TARGETS dynamem_core dynamem_proto dynamem_wire dynamem_durable_file dynamem_client
  EXPORT dynamemTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS dynamemd dynamem RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

foreach(dir core client/lib proto/convert proto/dynamem/v1)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/ DESTINATION ${DYNAMEM_INSTALL_INCLUDEDIR}/${dir}
    FILES_MATCHING PATTERN "*.h")
endforeach()
install(DIRECTORY ${PROJECT_BINARY_DIR}/proto/gen/dynamem/ DESTINATION
  ${DYNAMEM_INSTALL_INCLUDEDIR}/dynamem FILES_MATCHING PATTERN "*.h")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/proto/dynamem/ DESTINATION
  ${CMAKE_INSTALL_DATADIR}/dynamem/proto/dynamem FILES_MATCHING PATTERN "*.proto")

install(EXPORT dynamemTargets NAMESPACE dynamem:: DESTINATION ${DYNAMEM_INSTALL_CMAKEDIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/dynamemConfig.cmake.in
  ${PROJECT_BINARY_DIR}/dynamemConfig.cmake INSTALL_DESTINATION ${DYNAMEM_INSTALL_CMAKEDIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/dynamemConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/dynamemConfig.cmake
  ${PROJECT_BINARY_DIR}/dynamemConfigVersion.cmake DESTINATION ${DYNAMEM_INSTALL_CMAKEDIR})

configure_file(${PROJECT_SOURCE_DIR}/cmake/dynamem.pc.in ${PROJECT_BINARY_DIR}/dynamem.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/dynamem.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
