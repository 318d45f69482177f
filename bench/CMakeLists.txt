add_executable(efeplan-bench-planner bench_planner.cpp)
target_link_libraries(efeplan-bench-planner PRIVATE efeplan::planner benchmark::benchmark efeplan::warnings)

# Planning quality: the default plan against a dense multi-start reference.
add_executable(efeplan-plan-quality plan_quality/main.cpp)
target_link_libraries(efeplan-plan-quality PRIVATE efeplan::planner NLopt::nlopt_cxx efeplan::warnings)

# One agent step in-process (filter + warm-started plan), its JSON and the
# store's write of it.
add_executable(efeplan-bench-agents bench_agents.cpp)
target_link_libraries(efeplan-bench-agents PRIVATE efeplan::planner efeplan::api
  efeplan::server_core benchmark::benchmark efeplan::warnings)

# The agents' HTTP load client (bench/agents/run.sh).
if(TARGET efeplan::server)
  add_executable(efeplan-agents-load agents/load.cpp)
  target_link_libraries(efeplan-agents-load PRIVATE efeplan::api PkgConfig::HTTPLIB
    Threads::Threads efeplan::warnings)
endif()
