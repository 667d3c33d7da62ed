# A downstream project: finds an installed bboxpred, or takes the source tree with
# add_subdirectory when BBOXPRED_SOURCE is given.
cmake_minimum_required(VERSION 3.16)
project(bboxpred_consumer LANGUAGES CXX)
if(BBOXPRED_SOURCE)
  add_subdirectory(${BBOXPRED_SOURCE} bboxpred)
else()
  find_package(bboxpred 0.1 CONFIG REQUIRED)
endif()
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE bboxpred::bboxpred)
