find_package(benchmark REQUIRED)

# One executable per bench/bench_*.cpp, with Google Benchmark's main.
file(GLOB BBOXPRED_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${BBOXPRED_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE bboxpred_programs benchmark::benchmark
                        benchmark::benchmark_main)
  target_compile_definitions(${name} PRIVATE BBOXPRED_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
