# libFuzzer harnesses of bboxpred (tests/fuzz/README.md): a project of its own.
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build-fuzz
# -DBBOXPRED_FUZZ_LIBFUZZER=OFF builds them as plain executables (any compiler, GCC
# included) that run the files given on the command line once each: for replaying
# reproducers and corpora where libFuzzer is not available.
cmake_minimum_required(VERSION 3.16)
project(bboxpred_fuzz LANGUAGES CXX)

option(BBOXPRED_FUZZ_LIBFUZZER "Link with libFuzzer (-fsanitize=fuzzer, clang only)" ON)
option(BBOXPRED_FUZZ_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# Eigen's assertions stay on (no NDEBUG): an index out of range is a finding too.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Fuzz CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_FUZZ "-O1 -g" CACHE STRING "Flags of the Fuzz build type")

if(BBOXPRED_FUZZ_LIBFUZZER AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "libFuzzer needs clang (-DCMAKE_CXX_COMPILER=clang++), or configure with "
                      "-DBBOXPRED_FUZZ_LIBFUZZER=OFF for plain replay executables")
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)

# The headers fuzzed: this checkout's by default (another tree's, e.g. a release's, to compare).
set(BBOXPRED_FUZZ_INCLUDE ${CMAKE_CURRENT_SOURCE_DIR}/../../include CACHE PATH "Directory holding bboxpred/*.hpp")
set(san "")
if(BBOXPRED_FUZZ_SANITIZE)
  set(san -fsanitize=address,undefined -fno-sanitize-recover=all)
endif()
if(BBOXPRED_FUZZ_LIBFUZZER)
  if(BBOXPRED_FUZZ_SANITIZE)
    set(san -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  else()
    set(san -fsanitize=fuzzer)
  endif()
endif()

foreach(name fuzz_safetensors fuzz_model fuzz_csv fuzz_replay)
  if(BBOXPRED_FUZZ_LIBFUZZER)
    add_executable(${name} ${name}.cpp)
  else()
    add_executable(${name} ${name}.cpp standalone_main.cpp)
  endif()
  target_include_directories(${name} PRIVATE ${BBOXPRED_FUZZ_INCLUDE})
  target_link_libraries(${name} PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
  target_compile_options(${name} PRIVATE ${san} -fno-omit-frame-pointer -Wall -Wextra)
  target_link_options(${name} PRIVATE ${san})
endforeach()
