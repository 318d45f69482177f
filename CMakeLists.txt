cmake_minimum_required(VERSION 3.21)
project(efeplan VERSION 0.1.0 DESCRIPTION "Expected free energy planning under non-linear sensors"
        LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(EFEPLAN_WERROR "Treat warnings as errors" OFF)
option(EFEPLAN_BUILD_TESTS "Build the tests" ON)
option(EFEPLAN_BUILD_BENCH "Build the benchmarks" ON)
option(EFEPLAN_BUILD_SERVER "Build the api and server targets" ON)
set(EFEPLAN_SANITIZE "" CACHE STRING "Sanitizers, e.g. address,undefined or thread")

# Every dependency comes from Debian's packages.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(NLopt 2.7 REQUIRED CONFIG PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/nlopt_cxx
             NO_DEFAULT_PATH)
if(NOT TARGET NLopt::nlopt_cxx)
  find_package(NLopt 2.7 REQUIRED CONFIG)
endif()
find_package(Threads REQUIRED)
if(EFEPLAN_BUILD_SERVER)
  find_package(nlohmann_json 3.11 REQUIRED)
  find_package(SQLite3 REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
endif()
if(EFEPLAN_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
endif()
if(EFEPLAN_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()

# Warnings live on an INTERFACE target linked PRIVATE by every project target.
add_library(efeplan_warnings INTERFACE)
add_library(efeplan::warnings ALIAS efeplan_warnings)
target_compile_options(efeplan_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Woverloaded-virtual -Wcast-align
  -Wnull-dereference -Wimplicit-fallthrough -Wmissing-declarations
  $<$<BOOL:${EFEPLAN_WERROR}>:-Werror>
  # GCC 12 at -O3 reports a false -Wrestrict inside std::string's operator+
  # (GCC bug 105329, fixed in 13).
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-restrict>)

if(EFEPLAN_SANITIZE)
  add_compile_options(-fsanitize=${EFEPLAN_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${EFEPLAN_SANITIZE})
endif()

add_subdirectory(planner)
if(EFEPLAN_BUILD_SERVER)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/api/CMakeLists.txt)
    add_subdirectory(api)
  endif()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server/CMakeLists.txt)
    add_subdirectory(server)
  endif()
endif()
add_subdirectory(tools)
if(EFEPLAN_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(EFEPLAN_BUILD_BENCH)
  add_subdirectory(bench)
endif()
