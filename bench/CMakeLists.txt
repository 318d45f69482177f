add_executable(efeplan-bench-planner bench_planner.cpp)
target_link_libraries(efeplan-bench-planner PRIVATE efeplan::planner benchmark::benchmark efeplan::warnings)
