# Each module's tests, when that module is part of the build.
foreach(pair "planner:efeplan_planner" "api:efeplan_api" "server:efeplan-server" "web:efeplan-server"
             "python:efeplan-server")
  string(REPLACE ":" ";" pair "${pair}")
  list(GET pair 0 dir)
  list(GET pair 1 target)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt AND TARGET ${target})
    add_subdirectory(${dir})
  endif()
endforeach()

# The installed library is usable from another project.
add_test(NAME install_consumer
         COMMAND ${PROJECT_SOURCE_DIR}/examples/consumer/check.sh ${PROJECT_BINARY_DIR})
set_tests_properties(install_consumer PROPERTIES LABELS "planner;install" TIMEOUT 300)

# Fuzz harnesses and the replay of their corpus (tests/fuzz/README.md).
add_subdirectory(fuzz)

# Hardening checks against the real server binary (label "hardening").
if(TARGET efeplan-server)
  add_subdirectory(hardening)
endif()

# The Dockerfile built and run with buildah (label "container"): skipped
# unless EFEPLAN_CONTAINER_TEST=1 or CI=true, which .ci/run sets.
add_subdirectory(container)
