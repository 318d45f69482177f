# Hardening checks (label "hardening"): the real efeplan-server binary under
# hostile conditions (crashes, a full disk). Each check is one executable and
# one CTest test with its own time limit; a check that cannot run here (e.g.
# no permission to mount) exits 77 and is reported as skipped.
#
#   ctest --test-dir build/<dir> -L hardening --output-on-failure
include(GoogleTest)

# Shared by the checks: the server test harness and SQLite/HTTP helpers.
add_library(efeplan_hardening_support STATIC
  ${PROJECT_SOURCE_DIR}/tests/server/harness.cpp
  support.cpp)
target_include_directories(efeplan_hardening_support PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests/server)
target_link_libraries(efeplan_hardening_support
  PUBLIC efeplan::api SQLite::SQLite3 PkgConfig::HTTPLIB GTest::gtest Threads::Threads
  PRIVATE efeplan::warnings)
target_compile_definitions(efeplan_hardening_support PUBLIC
  EFEPLAN_SERVER_BINARY="$<TARGET_FILE:efeplan-server>")
add_dependencies(efeplan_hardening_support efeplan-server)

# efeplan_hardening_check(<name> SOURCES <file>... [TIMEOUT <s>] [OWN_MAIN])
# OWN_MAIN: the sources define main() (e.g. to exit 77 when the check cannot
# run); otherwise GoogleTest's main is linked.
function(efeplan_hardening_check name)
  cmake_parse_arguments(arg "OWN_MAIN" "TIMEOUT" "SOURCES" ${ARGN})
  if(NOT arg_TIMEOUT)
    set(arg_TIMEOUT 180)
  endif()
  add_executable(${name} ${arg_SOURCES})
  target_link_libraries(${name} PRIVATE efeplan_hardening_support efeplan::warnings)
  if(NOT arg_OWN_MAIN)
    target_link_libraries(${name} PRIVATE GTest::gtest_main)
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES
    LABELS "hardening" TIMEOUT ${arg_TIMEOUT} SKIP_RETURN_CODE 77)
endfunction()

# Item 7: kill -9 at random moments during runs, 24 times, with restarts.
efeplan_hardening_check(hardening_crash_loop SOURCES crash_loop_test.cpp TIMEOUT 240)
# Item 8: the database's disk fills up (a tmpfs mounted by the test; root).
efeplan_hardening_check(hardening_disk_full SOURCES disk_full_test.cpp TIMEOUT 180 OWN_MAIN)
