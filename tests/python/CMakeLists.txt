# The Python client (clients/python) against the real efeplan-server binary
# (label "python"): each module starts its own server on an ephemeral
# loopback port and stops it, also when a test fails. Debian's python3
# (packages.d/test-python.txt: python3-venv, python3-numpy) is preferred:
# it is the one the client is installed into on bookworm.
find_program(EFEPLAN_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(EFEPLAN_PYTHON NAMES python3)
if(NOT EFEPLAN_PYTHON)
  message(STATUS "python3 not found: the Python client's tests are not registered")
  return()
endif()
find_program(EFEPLAN_NODE NAMES node nodejs)

set(env
  "EFEPLAN_SERVER_BINARY=$<TARGET_FILE:efeplan-server>"
  "PYTHONPATH=${PROJECT_SOURCE_DIR}/clients/python"
  "EFEPLAN_NODE=${EFEPLAN_NODE}"
  "EFEPLAN_OPENAPI_DIR=${PROJECT_SOURCE_DIR}/tests/api/openapi"
  "PYTHONDONTWRITEBYTECODE=1")

foreach(module client openapi_requests readme install agents)
  add_test(NAME python.${module}
    COMMAND ${EFEPLAN_PYTHON} -m unittest -v test_${module}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python.${module} PROPERTIES
    LABELS "python" TIMEOUT 600 ENVIRONMENT "${env}")
endforeach()
