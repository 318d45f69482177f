# Server tests (label "server"): unit tests of the store, queue, static files,
# configuration and metrics, and integration tests that start the real
# efeplan-server binary on an ephemeral loopback port.
include(GoogleTest)

add_executable(efeplan_server_unit_tests store_test.cpp queue_test.cpp core_test.cpp
  http_head_test.cpp)
target_link_libraries(efeplan_server_unit_tests
  PRIVATE efeplan::api efeplan::server_core SQLite::SQLite3 PkgConfig::LIBPQ GTest::gtest_main efeplan::warnings)
gtest_discover_tests(efeplan_server_unit_tests PROPERTIES LABELS "server" DISCOVERY_TIMEOUT 30)

# efeplan_server_process_tests(<name> <sources>...): GoogleTest executables
# that start the real efeplan-server binary (through harness.cpp).
# SERIAL: the tests measure load and latency, so CTest runs each alone.
function(efeplan_server_process_tests name)
  cmake_parse_arguments(arg "SERIAL" "" "" ${ARGN})
  add_executable(${name} harness.cpp ${arg_UNPARSED_ARGUMENTS})
  target_link_libraries(${name}
    PRIVATE efeplan::api efeplan::server_core SQLite::SQLite3 PkgConfig::HTTPLIB
            GTest::gtest_main Threads::Threads efeplan::warnings)
  target_compile_definitions(${name} PRIVATE
    EFEPLAN_SERVER_BINARY="$<TARGET_FILE:efeplan-server>")
  add_dependencies(${name} efeplan-server)
  set(serial "")
  if(arg_SERIAL)
    set(serial RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "server" ${serial} DISCOVERY_TIMEOUT 30)
endfunction()

if(TARGET efeplan-server)
  efeplan_server_process_tests(efeplan_server_integration_tests
    endpoints_test.cpp
    runs_test.cpp
    robustness_test.cpp
    hostile_input_test.cpp
    access_test.cpp
    SERIAL)
  # The front door (server/src/front_door.cpp) over raw sockets: body limits,
  # slow heads, admission control, connection limit, header tricks.
  efeplan_server_process_tests(efeplan_server_front_door_tests front_door_test.cpp)
  # Attacks by a client without a key (encoded compute paths, slow bodies,
  # unread responses, junk methods, CSRF, DNS rebinding, a second server on
  # the port, closed- and open-loop load), each while a legitimate client
  # measures /healthz and a plan.
  efeplan_server_process_tests(efeplan_server_attack_tests attacks_test.cpp SERIAL)
  # The HTTP layer: the dashboard's files, compact answers, run quotas.
  efeplan_server_process_tests(efeplan_server_http_tests http_test.cpp)
  target_link_libraries(efeplan_server_http_tests PRIVATE PkgConfig::ZLIB_PC PkgConfig::BROTLIDEC)
  target_compile_definitions(efeplan_server_http_tests PRIVATE
    EFEPLAN_WEB_ROOT="${PROJECT_SOURCE_DIR}/web")
  # The route table (server/src/routes.cpp) against the OpenAPI document.
  add_executable(efeplan_server_route_tests route_table_test.cpp)
  target_link_libraries(efeplan_server_route_tests
    PRIVATE efeplan::server GTest::gtest_main efeplan::warnings)
  gtest_discover_tests(efeplan_server_route_tests PROPERTIES LABELS "server" DISCOVERY_TIMEOUT 30)
endif()

if(TARGET efeplan-server)
  # Several servers on one real PostgreSQL 15 database (a cluster of the
  # test's own; skipped with the reason where PostgreSQL cannot start), and
  # cancelling on both stores.
  efeplan_server_process_tests(efeplan_server_cluster_tests cluster_test.cpp SERIAL)
  target_link_libraries(efeplan_server_cluster_tests PRIVATE PkgConfig::LIBPQ)
  # Agents (a robot in the loop) against the real server: steps, conflicts,
  # retries, races, limits, kill -9 and restart; two servers on PostgreSQL.
  efeplan_server_process_tests(efeplan_server_agent_tests agents_test.cpp)
  target_link_libraries(efeplan_server_agent_tests PRIVATE PkgConfig::LIBPQ)
endif()
