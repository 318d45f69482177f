# Browser test of the dashboard: node's test runner drives Debian's Chromium
# (playwright-core from tests/web/package-lock.json, installed by
# scripts/bootstrap.sh --test) against the real efeplan-server.
if(TARGET efeplan-server)
  find_program(EFEPLAN_NODE node)
  if(EFEPLAN_NODE)
    add_test(NAME web_dashboard
             COMMAND ${EFEPLAN_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard.test.mjs
                     $<TARGET_FILE:efeplan-server>)
    set_tests_properties(web_dashboard PROPERTIES
      LABELS web
      TIMEOUT 900
      ENVIRONMENT "EFEPLAN_WEB_ROOT=${PROJECT_SOURCE_DIR}/web")
  else()
    message(WARNING "node not found: the browser test web_dashboard is not registered")
  endif()
endif()
