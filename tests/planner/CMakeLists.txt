# Tests of the numerical core (planner/). Every expected number comes from an
# independent computation in the test (closed forms, hand derivatives, a naive
# unscented transform, a textbook Kalman filter, finite differences, Monte
# Carlo moments), see test_support.hpp.
include(GoogleTest)

# Fast tests: one executable per topic, all labelled "planner".
set(EFEPLAN_PLANNER_TESTS
  sensor
  approximation
  filter
  efe
  optimizer
  planner
  simulation
  landscape
  strategy
  plugins
  moments
  keep_out
  agent
)
foreach(name IN LISTS EFEPLAN_PLANNER_TESTS)
  set(target efeplan-test-planner-${name})
  add_executable(${target} ${name}_test.cpp)
  target_link_libraries(${target} PRIVATE efeplan::planner GTest::gtest_main efeplan::warnings)
  gtest_discover_tests(${target}
    TEST_PREFIX "planner.${name}."
    DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "planner" TIMEOUT 300)
endforeach()
# Each sensor's and each approximation's own test, next to the generic ones
# of plugins_test.cpp: tests/planner/sensors/NAME_test.cpp and
# tests/planner/approximations/NAME_test.cpp, found by name.
file(GLOB EFEPLAN_PLUGIN_TESTS CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/sensors/*_test.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/approximations/*_test.cpp)
foreach(file IN LISTS EFEPLAN_PLUGIN_TESTS)
  get_filename_component(stem ${file} NAME_WE)
  get_filename_component(dir ${file} DIRECTORY)
  get_filename_component(kind ${dir} NAME)
  set(target efeplan-test-planner-${kind}-${stem})
  add_executable(${target} ${file})
  target_link_libraries(${target} PRIVATE efeplan::planner GTest::gtest_main efeplan::warnings)
  gtest_discover_tests(${target}
    TEST_PREFIX "planner.${kind}.${stem}."
    DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "planner" TIMEOUT 300)
endforeach()

# The strategy test runs the planning-quality benchmark's problems.
target_include_directories(efeplan-test-planner-strategy PRIVATE ${PROJECT_SOURCE_DIR}/bench/plan_quality)
# ... and the keep-out test its keep-out problems, whose reference calls NLopt.
target_include_directories(efeplan-test-planner-keep_out PRIVATE ${PROJECT_SOURCE_DIR}/bench/plan_quality)
target_link_libraries(efeplan-test-planner-keep_out PRIVATE NLopt::nlopt_cxx)

# The paper's Monte Carlo claim (Section 5): slow, but still run by default.
add_executable(efeplan-test-planner-paper-claim paper_claim_test.cpp)
target_link_libraries(efeplan-test-planner-paper-claim
  PRIVATE efeplan::planner GTest::gtest_main efeplan::warnings)
gtest_discover_tests(efeplan-test-planner-paper-claim
  TEST_PREFIX "planner.paper_claim."
  DISCOVERY_MODE PRE_TEST
  PROPERTIES LABELS "planner" TIMEOUT 600)
# A list-valued LABELS does not survive gtest_discover_tests' PROPERTIES, so
# the discovered tests get "planner;slow" from a CTest include file that runs
# after the discovery (it sees the test list variable the discovery sets).
set(efeplan_claim_labels "${CMAKE_CURRENT_BINARY_DIR}/paper_claim_labels.cmake")
file(WRITE "${efeplan_claim_labels}"
  "if(DEFINED efeplan-test-planner-paper-claim_TESTS)\n"
  "  set_tests_properties(\${efeplan-test-planner-paper-claim_TESTS} PROPERTIES LABELS \"planner;slow\")\n"
  "endif()\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${efeplan_claim_labels}")

# Convenience target: every planner test executable.
add_custom_target(efeplan-tests-planner)
foreach(name IN LISTS EFEPLAN_PLANNER_TESTS)
  add_dependencies(efeplan-tests-planner efeplan-test-planner-${name})
endforeach()
add_dependencies(efeplan-tests-planner efeplan-test-planner-paper-claim)
