# The HTTP service: routes (cpp-httplib), the run stores (SQLite, PostgreSQL), the run
# queue, configuration and main(). The only part of efeplan that touches
# sockets and files.
include(GNUInstallDirs)

# Store, queue, metrics, static files and configuration: no JSON and no HTTP,
# so they are unit-tested on their own.
add_library(efeplan_server_core STATIC
  src/store.cpp
  src/pg_store.cpp
  src/store_common.cpp
  src/queue.cpp
  src/metrics.cpp
  src/static_files.cpp
  src/static_assets.cpp
  src/config.cpp
  src/http_head.cpp
  src/admission.cpp
)
add_library(efeplan::server_core ALIAS efeplan_server_core)
target_include_directories(efeplan_server_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(efeplan_server_core
  PUBLIC SQLite::SQLite3 Threads::Threads
  PRIVATE PkgConfig::LIBPQ
  PRIVATE PkgConfig::ZLIB_PC PkgConfig::BROTLIENC efeplan::warnings)
target_compile_features(efeplan_server_core PUBLIC cxx_std_20)
# The default web root: the installed share dir if present, else the source
# tree's web/ (see default_web_root() in config.hpp).
set_source_files_properties(src/config.cpp PROPERTIES COMPILE_DEFINITIONS
  "EFEPLAN_SOURCE_WEB_ROOT=\"${PROJECT_SOURCE_DIR}/web\";EFEPLAN_INSTALL_WEB_ROOT_REL=\"${CMAKE_INSTALL_DATADIR}/efeplan/web\"")

if(TARGET efeplan::api)
  add_library(efeplan_server_lib STATIC
    src/front_door.cpp
    src/http.cpp
    src/runs.cpp
    src/cluster.cpp
    src/sweeps.cpp
    src/agents.cpp
    src/routes.cpp
    src/query.cpp
  )
  add_library(efeplan::server ALIAS efeplan_server_lib)
  target_include_directories(efeplan_server_lib PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
  target_link_libraries(efeplan_server_lib
    PUBLIC efeplan::server_core efeplan::api SQLite::SQLite3 PkgConfig::HTTPLIB Threads::Threads
    PRIVATE efeplan::warnings)
  target_compile_features(efeplan_server_lib PUBLIC cxx_std_20)

  add_executable(efeplan-server main.cpp)
  target_link_libraries(efeplan-server PRIVATE efeplan::server efeplan::warnings)

  install(TARGETS efeplan-server RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  if(EXISTS ${PROJECT_SOURCE_DIR}/web)
    install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/efeplan/web
            PATTERN "package.json" EXCLUDE PATTERN "package-lock.json" EXCLUDE
            PATTERN "*.test.*" EXCLUDE)
  endif()
endif()
