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
# The RelWithDebInfo builds (the dev preset that runs the tests, asan, tsan
# and scripts/fuzz.sh) keep line tables only (-g1), compressed (-gz): file and
# line in backtraces, sanitizer reports and perf, for 1/20 of the disk: with
# full -g (Eigen's templates) a dev build had taken 2.7 GB half-way, against
# 365 MB in all. -DEFEPLAN_FULL_DEBUG_INFO=ON brings it back for gdb's locals.
option(EFEPLAN_FULL_DEBUG_INFO "RelWithDebInfo with full -g instead of -g1 -gz" OFF)
if(NOT EFEPLAN_FULL_DEBUG_INFO)
  string(REGEX REPLACE "(^| )-g( |$)" "\\1-g1 -gz\\2" CMAKE_CXX_FLAGS_RELWITHDEBINFO
                       "${CMAKE_CXX_FLAGS_RELWITHDEBINFO}")
  add_link_options($<$<CONFIG:RelWithDebInfo>:-gz>)
endif()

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
  # The PostgreSQL store (--db postgresql://...): libpq from libpq-dev.
  pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
  # The dashboard's files are compressed once at start-up (gzip and Brotli).
  pkg_check_modules(ZLIB_PC REQUIRED IMPORTED_TARGET zlib)
  pkg_check_modules(BROTLIENC REQUIRED IMPORTED_TARGET libbrotlienc)
  pkg_check_modules(BROTLIDEC REQUIRED IMPORTED_TARGET libbrotlidec)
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
# libFuzzer harnesses (tests/fuzz, scripts/fuzz.sh): clang only; every target
# gets coverage instrumentation, ASan and UBSan.
option(EFEPLAN_FUZZ "Build the libFuzzer harnesses of tests/fuzz (clang)" OFF)
if(EFEPLAN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "EFEPLAN_FUZZ needs clang for libFuzzer (CXX=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(planner)
if(EFEPLAN_SANITIZE)
  # The installed library of a sanitizer build calls into the sanitizer
  # runtime, so a program that links it (examples/consumer) needs the flag
  # too, and it must compile with it: under ASan (__SANITIZE_ADDRESS__) Eigen
  # switches to its own aligned allocator, so a matrix the library sized and
  # the program frees would otherwise go to the wrong free().
  string(REPLACE "," "$<COMMA>" efeplan_sanitize_genex "${EFEPLAN_SANITIZE}")
  target_compile_options(efeplan_planner INTERFACE
    $<INSTALL_INTERFACE:-fsanitize=${efeplan_sanitize_genex}>)
  target_link_options(efeplan_planner INTERFACE
    $<INSTALL_INTERFACE:-fsanitize=${efeplan_sanitize_genex}>)
endif()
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
if(EFEPLAN_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # On instrumented code GCC 12's -Wmaybe-uninitialized flags std::regex's
  # own std::function members (false positives); the targets that compile
  # std::regex (the routes, the server and hardening tests) skip that warning
  # here. The dev and release builds keep it.
  set(efeplan_regex_targets efeplan_server_lib)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/server/CMakeLists.txt AND TARGET efeplan-server
     AND EFEPLAN_BUILD_TESTS)
    foreach(efeplan_dir IN ITEMS tests/server tests/hardening)
      if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${efeplan_dir}/CMakeLists.txt)
        get_property(efeplan_dir_targets DIRECTORY ${efeplan_dir} PROPERTY BUILDSYSTEM_TARGETS)
        list(APPEND efeplan_regex_targets ${efeplan_dir_targets})
      endif()
    endforeach()
  endif()
  foreach(t IN LISTS efeplan_regex_targets)
    if(NOT TARGET ${t})
      continue()
    endif()
    get_target_property(efeplan_type ${t} TYPE)
    if(efeplan_type STREQUAL "EXECUTABLE" OR efeplan_type MATCHES "_LIBRARY$"
       AND NOT efeplan_type STREQUAL "INTERFACE_LIBRARY")
      target_compile_options(${t} PRIVATE -Wno-maybe-uninitialized)
    endif()
  endforeach()
endif()
if(EFEPLAN_BUILD_BENCH)
  add_subdirectory(bench)
endif()
