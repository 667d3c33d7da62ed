# A downstream project: finds an installed bboxpred, or takes the source tree with
# add_subdirectory when BBOXPRED_SOURCE is given. `consumer` uses the headers alone,
# `consumer_compiled` the same source in compiled mode (bboxpred::compiled).
cmake_minimum_required(VERSION 3.16)
project(bboxpred_consumer LANGUAGES CXX)
if(BBOXPRED_SOURCE)
  add_subdirectory(${BBOXPRED_SOURCE} bboxpred)
else()
  find_package(bboxpred 0.1 CONFIG REQUIRED)
endif()
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE bboxpred::bboxpred)
add_executable(consumer_compiled main.cpp)
target_link_libraries(consumer_compiled PRIVATE bboxpred::compiled)
# Built for this CPU while the library is built for the baseline: the mix a user has.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native BBOXPRED_CONSUMER_NATIVE)
if(BBOXPRED_CONSUMER_NATIVE)
  target_compile_options(consumer_compiled PRIVATE -march=native)
endif()
