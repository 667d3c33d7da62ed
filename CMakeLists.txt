cmake_minimum_required(VERSION 3.16)
project(bboxpred VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Header-only PV-LSTM pedestrian 3D bounding box prediction and metrics")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(BBOXPRED_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(BBOXPRED_TOP_LEVEL ON)
endif()

option(BBOXPRED_BUILD_TESTS "Build the unit and parity tests" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_BUILD_CLI "Build the bboxpred command-line program (needs CLI11)" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_BUILD_EXAMPLES "Build the example programs" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_NATIVE "Compile this project's own programs with -march=native" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_INSTALL "Generate the install target" ${BBOXPRED_TOP_LEVEL})
option(BBOXPRED_BUILD_PYTHON "Build the Python module bboxpred (pybind11; python/)" OFF)
option(BBOXPRED_COMPILED_LIBRARY
       "Build (and install) bboxpred::compiled, the static library of the optional compiled mode" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)

# The header-only library; installed and exported as bboxpred::bboxpred. The target
# name `bboxpred` is the command-line program's.
add_library(bboxpred_headers INTERFACE)
add_library(bboxpred::bboxpred ALIAS bboxpred_headers)
set_target_properties(bboxpred_headers PROPERTIES EXPORT_NAME bboxpred)
target_compile_features(bboxpred_headers INTERFACE cxx_std_17)
target_include_directories(bboxpred_headers INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
find_package(Threads REQUIRED)  # detail/worker.hpp: the helper thread of 2-thread workspaces
target_link_libraries(bboxpred_headers INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)

# Flags for the programs of this repository only; the interface target imposes none.
add_library(bboxpred_programs INTERFACE)
# Release by default for this project alone: a parent project's build type is its own.
if(BBOXPRED_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
target_compile_options(bboxpred_programs INTERFACE -Wall -Wextra -Wpedantic)
# GCC 12.0-12.2 warn inside their own AVX-512 intrinsics wherever Eigen's packet math
# is inlined (GCC bug 105593): the headers silence it for their own code
# (detail/warnings.hpp), this for the Eigen arithmetic in the tests and tools.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_GREATER_EQUAL 12
   AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 12.3)
  target_compile_options(bboxpred_programs INTERFACE -Wno-uninitialized -Wno-maybe-uninitialized)
endif()
if(BBOXPRED_NATIVE)
  target_compile_options(bboxpred_programs INTERFACE -march=native)
endif()
target_link_libraries(bboxpred_programs INTERFACE bboxpred::bboxpred)

# Compiled mode (detail/mode.hpp): the same headers, with the model's and the metrics'
# float and double instantiations and the JSON parsing compiled once into a static
# library. Linking bboxpred::compiled defines BBOXPRED_COMPILED for its users. Built
# without -march: the LSTM kernels are chosen at run time (lstm.hpp).
if(BBOXPRED_COMPILED_LIBRARY)
  add_library(bboxpred_compiled STATIC src/compiled.cpp)
  add_library(bboxpred::compiled ALIAS bboxpred_compiled)
  set_target_properties(bboxpred_compiled PROPERTIES EXPORT_NAME compiled OUTPUT_NAME bboxpred
                        POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(bboxpred_compiled PUBLIC bboxpred::bboxpred)
  # Eigen's heap alignment follows -march (16 bytes for SSE, 64 for AVX-512) and decides
  # how its memory is freed: fixed here, so that users built with any -march free what
  # the library allocated, and the other way round.
  target_compile_definitions(bboxpred_compiled PUBLIC BBOXPRED_COMPILED EIGEN_MAX_ALIGN_BYTES=64)
  target_compile_options(bboxpred_compiled PRIVATE -Wall -Wextra -Wpedantic)
  if(NOT BBOXPRED_TOP_LEVEL)
    set_target_properties(bboxpred_compiled PROPERTIES EXCLUDE_FROM_ALL ON)  # built when linked
  endif()
endif()

if(BBOXPRED_BUILD_CLI)
  add_subdirectory(cli)
endif()
if(BBOXPRED_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(BBOXPRED_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(BBOXPRED_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BBOXPRED_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

if(BBOXPRED_INSTALL)
  # With the compiled library the package holds a static library: architecture-specific,
  # so under lib/ rather than share/.
  set(BBOXPRED_INSTALL_TARGETS bboxpred_headers)
  set(BBOXPRED_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/bboxpred)
  set(BBOXPRED_ARCH_INDEPENDENT ARCH_INDEPENDENT)
  if(BBOXPRED_COMPILED_LIBRARY)
    list(APPEND BBOXPRED_INSTALL_TARGETS bboxpred_compiled)
    set(BBOXPRED_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/bboxpred)
    set(BBOXPRED_ARCH_INDEPENDENT "")
  endif()
  install(TARGETS ${BBOXPRED_INSTALL_TARGETS} EXPORT bboxpredTargets)
  install(DIRECTORY include/bboxpred DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT bboxpredTargets NAMESPACE bboxpred:: DESTINATION ${BBOXPRED_CMAKE_DIR})
  configure_package_config_file(cmake/bboxpredConfig.cmake.in
    ${PROJECT_BINARY_DIR}/bboxpredConfig.cmake
    INSTALL_DESTINATION ${BBOXPRED_CMAKE_DIR})
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/bboxpredConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ${BBOXPRED_ARCH_INDEPENDENT})
  install(FILES ${PROJECT_BINARY_DIR}/bboxpredConfig.cmake
                ${PROJECT_BINARY_DIR}/bboxpredConfigVersion.cmake
          DESTINATION ${BBOXPRED_CMAKE_DIR})
endif()
