# CTest driver: dump the OpenAPI document with samples, then validate it with
# the npm validator in this folder (installed by scripts/bootstrap.sh --test).
# -DDUMP=<efeplan-openapi-dump> -DNODE=<node> -DDIR=<this folder> -DOUT=<file>
if(NOT NODE OR NOT EXISTS "${NODE}")
  message(FATAL_ERROR "node not found: run scripts/bootstrap.sh --test")
endif()
if(NOT EXISTS "${DIR}/node_modules/@apidevtools/swagger-parser")
  message(FATAL_ERROR "${DIR}/node_modules is missing: run scripts/bootstrap.sh --test "
                      "(npm ci in tests/api/openapi)")
endif()
execute_process(COMMAND "${DUMP}" --samples -o "${OUT}" RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "efeplan-openapi-dump failed (${rc})")
endif()
execute_process(COMMAND "${NODE}" "${DIR}/validate.js" "${OUT}" RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the OpenAPI document did not validate (${rc})")
endif()
