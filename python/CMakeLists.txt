# The Python module bboxpred (BBOXPRED_BUILD_PYTHON): the extension bboxpred._core,
# built from the headers with pybind11, and the package around it, laid out in
# ${CMAKE_BINARY_DIR}/python so that PYTHONPATH=<build>/python imports it. Built
# without -march (not bboxpred_programs): the LSTM kernels are chosen at run time.
if(NOT DEFINED Python_EXECUTABLE AND NOT DEFINED PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)  # Debian's, with numpy (a pyenv shim may lack it)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(WARNING "BBOXPRED_BUILD_PYTHON: pybind11 not found (Debian: pybind11-dev python3-pybind11); "
                  "the Python module is not built and its test is skipped")
  return()
endif()

set(BBOXPRED_PYTHON_PACKAGE ${CMAKE_BINARY_DIR}/python/bboxpred)
find_package(CLI11 2.1 CONFIG REQUIRED)
# One module in parts, each adding its names with its init function (module.cpp calls
# them). evaluation.cpp compiles the command line's evaluate engine (cli/evaluation.hpp),
# the distributed evaluation's worker: the same code as `bboxpred evaluate`.
pybind11_add_module(bboxpred_python MODULE src/module.cpp src/conversions.cpp src/metrics.cpp src/model.cpp
                    src/evaluation.cpp ${PROJECT_SOURCE_DIR}/cli/cli.cpp ${PROJECT_SOURCE_DIR}/cli/sources.cpp
                    ${PROJECT_SOURCE_DIR}/cli/evaluation.cpp ${PROJECT_SOURCE_DIR}/cli/evaluation_report.cpp)
target_include_directories(bboxpred_python PRIVATE ${PROJECT_SOURCE_DIR}/cli)
target_link_libraries(bboxpred_python PRIVATE bboxpred::bboxpred CLI11::CLI11)
target_compile_definitions(bboxpred_python PRIVATE BBOXPRED_VERSION="${PROJECT_VERSION}")
target_compile_options(bboxpred_python PRIVATE -Wall -Wextra)
set_target_properties(bboxpred_python PROPERTIES OUTPUT_NAME _core
                      LIBRARY_OUTPUT_DIRECTORY ${BBOXPRED_PYTHON_PACKAGE})
# The pure-Python part of the package beside the extension.
foreach(f __init__.py __init__.pyi py.typed distributed.py)
  add_custom_command(TARGET bboxpred_python POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/bboxpred/${f}
            ${BBOXPRED_PYTHON_PACKAGE}/${f})
endforeach()
set(BBOXPRED_PYTHON_PATH ${CMAKE_BINARY_DIR}/python PARENT_SCOPE)
set(BBOXPRED_PYTHON_INTERPRETER ${Python_EXECUTABLE} PARENT_SCOPE)
