add_executable(efeplan-demo demo.cpp)
target_link_libraries(efeplan-demo PRIVATE efeplan::planner efeplan::warnings)
