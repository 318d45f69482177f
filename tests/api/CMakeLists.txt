# Tests of the wire layer (api/): parsing of untrusted bodies, validation of
# every rule with its status, code and JSON pointer, the endpoint functions
# checked against direct calls of the core, runs, SHA-256, and the OpenAPI
# document checked by a real OpenAPI validator from npm.
if(NOT TARGET efeplan::api)
  return()  # configured with EFEPLAN_BUILD_SERVER=OFF
endif()
include(GoogleTest)

add_executable(efeplan-test-api
  body_test.cpp
  sha256_test.cpp
  validation_test.cpp
  endpoints_test.cpp
  runs_test.cpp
  openapi_test.cpp
  extremes_test.cpp
  plan_strategy_test.cpp
  error_codes_test.cpp
  plugins_test.cpp
  capabilities_output_test.cpp
  keep_out_test.cpp
  vocabulary_test.cpp
  stored_test.cpp
)
# The error table's test reads the sources of api/ and server/.
target_compile_definitions(efeplan-test-api PRIVATE EFEPLAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(efeplan-test-api PRIVATE ${PROJECT_SOURCE_DIR}/api/src
  ${PROJECT_SOURCE_DIR}/bench)
target_link_libraries(efeplan-test-api PRIVATE efeplan::api GTest::gtest_main efeplan::warnings)
gtest_discover_tests(efeplan-test-api
  TEST_PREFIX "api."
  DISCOVERY_MODE PRE_TEST
  PROPERTIES LABELS "api" TIMEOUT 300)

# The OpenAPI document, its examples and sample responses, through
# @apidevtools/swagger-parser and Ajv (tests/api/openapi, npm ci by
# scripts/bootstrap.sh --test).
find_program(EFEPLAN_NODE NAMES node nodejs)
add_test(NAME api.openapi.validator
  COMMAND ${CMAKE_COMMAND}
    -DDUMP=$<TARGET_FILE:efeplan-openapi-dump>
    -DNODE=${EFEPLAN_NODE}
    -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/openapi
    -DOUT=${CMAKE_CURRENT_BINARY_DIR}/openapi-with-samples.json
    -P ${CMAKE_CURRENT_SOURCE_DIR}/openapi/run_validator.cmake)
set_tests_properties(api.openapi.validator PROPERTIES LABELS "api" TIMEOUT 120)

add_custom_target(efeplan-tests-api)
add_dependencies(efeplan-tests-api efeplan-test-api efeplan-openapi-dump)
