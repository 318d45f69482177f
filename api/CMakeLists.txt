# The v1 wire layer: wire types, the JSON <-> core mapping, validation, the
# error model and the OpenAPI document. Links the numerical core and
# nlohmann-json; knows nothing of sockets, files or SQLite.
# The OpenAPI document is data (api/openapi.json), embedded at build time.
set(_efeplan_openapi_cpp ${CMAKE_CURRENT_BINARY_DIR}/openapi_text.cpp)
add_custom_command(
  OUTPUT ${_efeplan_openapi_cpp}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/openapi.json
          -DOUTPUT=${_efeplan_openapi_cpp} -DNAMESPACE=efeplan::api::detail
          -DSYMBOL=openapi_json_text -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  COMMENT "Embedding api/openapi.json"
  VERBATIM)

add_library(efeplan_api
  ${_efeplan_openapi_cpp}
  src/error_codes.cpp
  src/body.cpp
  src/field.cpp
  src/wire.cpp
  src/plugins.cpp
  src/accuracy.cpp
  src/openapi_registries.cpp
  src/constraints.cpp
  src/endpoints.cpp
  src/runs.cpp
  src/agents.cpp
  src/openapi.cpp
  src/sha256.cpp
  src/version.cpp
)
add_library(efeplan::api ALIAS efeplan_api)
set_target_properties(efeplan_api PROPERTIES OUTPUT_NAME efeplan_api)
target_include_directories(efeplan_api
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(efeplan_api
  PUBLIC efeplan::planner nlohmann_json::nlohmann_json
  PRIVATE efeplan::warnings)
target_compile_features(efeplan_api PUBLIC cxx_std_20)
# Every conversion from JSON is spelled out with get<T>(): no implicit ones.
target_compile_definitions(efeplan_api PUBLIC JSON_USE_IMPLICIT_CONVERSIONS=0)

# Versions reported by GET /v1/version. The SQLite and cpp-httplib versions
# are those found at configure time (the server may replace them with the
# versions of the libraries it runs against).
set(_efeplan_sqlite_version "${SQLite3_VERSION}")
set(_efeplan_httplib_version "${HTTPLIB_VERSION}")
set(_efeplan_nlopt_version "${NLopt_VERSION}")
if(CMAKE_BUILD_TYPE)
  set(_efeplan_build_type "${CMAKE_BUILD_TYPE}")
else()
  set(_efeplan_build_type "$<CONFIG>")
endif()
set_source_files_properties(src/version.cpp PROPERTIES COMPILE_DEFINITIONS
  "EFEPLAN_VERSION=\"${PROJECT_VERSION}\";EFEPLAN_BUILD_TYPE=\"${_efeplan_build_type}\";EFEPLAN_NLOPT_VERSION=\"${_efeplan_nlopt_version}\";EFEPLAN_SQLITE_VERSION=\"${_efeplan_sqlite_version}\";EFEPLAN_HTTPLIB_VERSION=\"${_efeplan_httplib_version}\"")

# Writes the OpenAPI document to stdout (or a file); used by the validator test.
add_executable(efeplan-openapi-dump tools/openapi_dump.cpp)
target_link_libraries(efeplan-openapi-dump PRIVATE efeplan::api efeplan::warnings)
