add_executable(efeplan-bench-planner bench_planner.cpp)
target_link_libraries(efeplan-bench-planner PRIVATE efeplan::planner benchmark::benchmark efeplan::warnings)

# Planning quality: the default plan against a dense multi-start reference.
add_executable(efeplan-plan-quality plan_quality/main.cpp)
target_link_libraries(efeplan-plan-quality PRIVATE efeplan::planner efeplan::warnings)
