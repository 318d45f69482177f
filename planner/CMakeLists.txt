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
  PRIVATE NLopt::nlopt_cxx efeplan::warnings)
target_compile_features(efeplan_planner PUBLIC cxx_std_20)
