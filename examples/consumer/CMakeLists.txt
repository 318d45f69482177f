# A program outside the efeplan tree that uses the installed library.
cmake_minimum_required(VERSION 3.21)
project(efeplan_consumer LANGUAGES CXX)
find_package(efeplan REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE efeplan::planner)
