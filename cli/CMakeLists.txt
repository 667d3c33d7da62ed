find_package(CLI11 2.1 CONFIG REQUIRED)
# The shared units (cli.cpp, sources.cpp, evaluation.cpp, evaluation_report.cpp) are
# compiled once; the Python module compiles the evaluation engine's too (python/).
add_executable(bboxpred main.cpp cli.cpp sources.cpp evaluation.cpp evaluation_report.cpp predict.cpp evaluate.cpp
                        bench.cpp plot.cpp replay.cpp)
target_link_libraries(bboxpred PRIVATE bboxpred_programs CLI11::CLI11)
target_compile_definitions(bboxpred PRIVATE BBOXPRED_VERSION="${PROJECT_VERSION}")
if(BBOXPRED_INSTALL)
  install(TARGETS bboxpred RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
