# The numerical core. Links Eigen and NLopt only: it cannot include a JSON,
# HTTP or SQLite header because its target does not see them.
add_library(efeplan_planner
  src/status.cpp
  src/model.cpp
  src/approximation.cpp
  src/filter.cpp
  src/efe.cpp
  src/optimizer.cpp
  src/planner.cpp
  src/keep_out.cpp
  src/keep_out_plan.cpp
  src/simulation.cpp
  src/landscape.cpp
  src/presets.cpp
)
add_library(efeplan::planner ALIAS efeplan_planner)
set_target_properties(efeplan_planner PROPERTIES OUTPUT_NAME efeplan_planner)
target_include_directories(efeplan_planner PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(efeplan_planner
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE NLopt::nlopt_cxx $<BUILD_INTERFACE:efeplan::warnings>)
target_compile_features(efeplan_planner PUBLIC cxx_std_20)

# Installed as a CMake package: find_package(efeplan) gives efeplan::planner.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
target_include_directories(efeplan_planner PUBLIC $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(efeplan_planner PROPERTIES EXPORT_NAME planner)
install(TARGETS efeplan_planner EXPORT efeplanTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT planner)
install(DIRECTORY include/efeplan DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT planner)
install(EXPORT efeplanTargets NAMESPACE efeplan:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/efeplan
        COMPONENT planner)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/efeplanConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/efeplanConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/efeplan)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/efeplanConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/efeplanConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/efeplanConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/efeplan COMPONENT planner)
