# A firmware team's project: only the header-only runtime, found with its one dependency (Eigen).
cmake_minimum_required(VERSION 3.16)
project(trimlab_runtime_consumer LANGUAGES CXX)
find_package(trimlab 0.1 REQUIRED COMPONENTS estimators)
add_executable(runtime_consumer main.cc)
target_link_libraries(runtime_consumer PRIVATE trimlab::estimators)
