find_package(doctest REQUIRED)

# One executable per tests/test_*.cpp, each a CTest test.
file(GLOB BBOXPRED_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${BBOXPRED_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE bboxpred_programs doctest::doctest)
  target_compile_definitions(${name} PRIVATE
    BBOXPRED_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    BBOXPRED_FIXTURE_DIR="${PROJECT_SOURCE_DIR}/tests/fixtures"
    BBOXPRED_LIVE_FIXTURE_DIR="${PROJECT_BINARY_DIR}/live_fixtures")
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()

# Fixtures regenerated live from PyTorch (the full set, H = 512 included) when torch
# is installed; the parity tests read them beside the committed ones. Exit 77: skipped.
set(BBOXPRED_PYTHON /usr/bin/python3 CACHE FILEPATH "Debian's python3, with torch and numpy for the tools")
add_test(NAME live_fixtures
  COMMAND ${CMAKE_COMMAND} -E env BBOXPRED_PYTHON=${BBOXPRED_PYTHON}
          sh -c "${BBOXPRED_PYTHON} -c 'import torch' 2>/dev/null || exit 77; exec ${BBOXPRED_PYTHON} tools/make_fixtures.py --set full --out '${PROJECT_BINARY_DIR}/live_fixtures'"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(live_fixtures PROPERTIES FIXTURES_SETUP live SKIP_RETURN_CODE 77)
set_tests_properties(test_pvlstm PROPERTIES FIXTURES_REQUIRED live)

# The parity tests again on each run-time x86 kernel (test_lstm loops over them itself);
# exit 77 (skipped) where the CPU lacks the kernel.
foreach(kernel avx2 avx512 avx512bf16)
  add_test(NAME test_pvlstm_${kernel} COMMAND test_pvlstm WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(test_pvlstm_${kernel} PROPERTIES FIXTURES_REQUIRED live SKIP_RETURN_CODE 77
                       ENVIRONMENT "BBOXPRED_KERNEL=${kernel}")
endforeach()

add_test(NAME python_tools COMMAND sh -c "${BBOXPRED_PYTHON} -c 'import pytest, torch, numpy' 2>/dev/null || exit 77; exec ${BBOXPRED_PYTHON} -m pytest -q -p no:cacheprovider tests/test_tools.py"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python_tools PROPERTIES SKIP_RETURN_CODE 77)

# tools/jaad_to_csv.py on a synthetic JAAD archive (numpy for the reader port; pandas not needed).
add_test(NAME jaad_tools COMMAND sh -c "${BBOXPRED_PYTHON} -c 'import numpy' 2>/dev/null || exit 77; exec ${BBOXPRED_PYTHON} tests/test_jaad.py"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(jaad_tools PROPERTIES SKIP_RETURN_CODE 77)

if(TARGET bboxpred)
  foreach(script cli_predict cli_evaluate cli_hostile cli_threads)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${script}.sh)
      add_test(NAME ${script} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${script}.sh $<TARGET_FILE:bboxpred>
        WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
      set_tests_properties(${script} PROPERTIES ENVIRONMENT "PYTHON=${BBOXPRED_PYTHON}")
    endif()
  endforeach()
endif()

# bboxpred replay against predict on the windows of tools/stream_reference.py (real
# ETH/UCY scenes when ../shared/data is beside the checkout), and its hostile streams.
if(TARGET bboxpred)
  add_test(NAME cli_replay COMMAND sh -c "${BBOXPRED_PYTHON} -c 'import pytest, numpy' 2>/dev/null || exit 77; exec ${BBOXPRED_PYTHON} -m pytest -q -p no:cacheprovider tests/cli_replay.py"
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_replay PROPERTIES SKIP_RETURN_CODE 77 ENVIRONMENT "BBOXPRED_CLI=$<TARGET_FILE:bboxpred>")
endif()

# predict and replay write predicted_std from a file's 'uncertainty' (a + b * speed, in NumPy).
if(TARGET bboxpred)
  add_test(NAME cli_uncertainty COMMAND sh -c "${BBOXPRED_PYTHON} -c 'import pytest, numpy' 2>/dev/null || exit 77; exec ${BBOXPRED_PYTHON} -m pytest -q -p no:cacheprovider tests/cli_uncertainty.py"
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_uncertainty PROPERTIES SKIP_RETURN_CODE 77 ENVIRONMENT "BBOXPRED_CLI=$<TARGET_FILE:bboxpred>")
endif()

if(TARGET bboxpred)
  add_test(NAME cli_plot COMMAND ${BBOXPRED_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli_plot.py $<TARGET_FILE:bboxpred>)
endif()

# evaluate on K-mode predictions (predicted_modes) against tools/multimodal_ref.py, the
# fixture written at test time by tools/make_modes_fixture.py; 77 (skipped) without numpy.
if(TARGET bboxpred)
  add_test(NAME cli_modes COMMAND ${BBOXPRED_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli_modes.py $<TARGET_FILE:bboxpred>)
  set_tests_properties(cli_modes PROPERTIES SKIP_RETURN_CODE 77)
endif()

# The commit-msg hook of .githooks/ (subject <= 72 characters, a blank line before the body).
add_test(NAME commit_msg_hook COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/commit_msg_hook.sh)

# No tracked file names a machine's absolute paths; 77: not a git checkout.
add_test(NAME check_paths COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_paths.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(check_paths PROPERTIES SKIP_RETURN_CODE 77)

# Every function of include/ fits on a screen (80 lines).
add_test(NAME function_length COMMAND ${BBOXPRED_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_function_length.py
                                      ${PROJECT_SOURCE_DIR}/include)

# The package as a downstream project sees it: find_package after install, and add_subdirectory.
add_test(NAME consumer COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_SOURCE_DIR}
                                    ${PROJECT_BINARY_DIR}/consumer)
# It builds four projects with every core: alone under ctest -j.
set_tests_properties(consumer PROPERTIES RUN_SERIAL TRUE)

# predict streams: its peak memory over 200 000 tracks stays under 128 MB (docs/errors.md).
if(TARGET bboxpred)
  add_test(NAME stream_memory COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/stream_memory.sh $<TARGET_FILE:bboxpred>
                                      --tracks 200000 --max-rss-mb 128
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(stream_memory PROPERTIES ENVIRONMENT "PYTHON=${BBOXPRED_PYTHON}" RUN_SERIAL TRUE)
endif()

# replay streams: its peak memory over 10^6 detections with track churn stays under 64 MB.
if(TARGET bboxpred)
  add_test(NAME replay_memory COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/replay_memory.sh $<TARGET_FILE:bboxpred>
                                      --rows 1000000 --max-rss-mb 64
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(replay_memory PROPERTIES ENVIRONMENT "PYTHON=${BBOXPRED_PYTHON}" RUN_SERIAL TRUE)
endif()

# The Python module's pytest suite (BBOXPRED_BUILD_PYTHON=ON); 77 (skipped) when pybind11
# was not found or pytest / numpy do not import.
if(BBOXPRED_BUILD_PYTHON)
  if(TARGET bboxpred_python)
    add_test(NAME python_module
      COMMAND sh -c "${BBOXPRED_PYTHON_INTERPRETER} -c 'import pytest, numpy' 2>/dev/null || exit 77; PYTHONPATH='${BBOXPRED_PYTHON_PATH}' exec ${BBOXPRED_PYTHON_INTERPRETER} -m pytest -q -p no:cacheprovider tests/test_python.py tests/test_streaming.py tests/test_calibrate_uncertainty.py tests/test_weights_metadata.py"
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  else()
    add_test(NAME python_module COMMAND sh -c "echo 'pybind11 not found: the Python module was not built'; exit 77")
  endif()
  set_tests_properties(python_module PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  # bboxpred.distributed on a LocalCluster of 2 workers; against `bboxpred evaluate` too
  # when $BBOXPRED_CLI names the command line (scripts/test.sh sets it). 77 without Dask.
  if(TARGET bboxpred_python)
    add_test(NAME python_distributed
      COMMAND sh -c "${BBOXPRED_PYTHON_INTERPRETER} -c 'import pytest, numpy, dask.distributed' 2>/dev/null || exit 77; PYTHONPATH='${BBOXPRED_PYTHON_PATH}' exec ${BBOXPRED_PYTHON_INTERPRETER} -m pytest -q -p no:cacheprovider tests/test_distributed.py"
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(python_distributed PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  endif()
endif()

# Labels by what a test exercises, for `ctest -L` / `-LE` (scripts/test.sh selects by
# them): unit, parity (against PyTorch's numbers), cli, hostile (refusals of bad input),
# python (Python-only suites), slow (builds projects or bounds a process's memory).
function(bboxpred_label label)
  foreach(t ${ARGN})
    if(TEST ${t})
      set_property(TEST ${t} APPEND PROPERTY LABELS ${label})
    endif()
  endforeach()
endfunction()
bboxpred_label(unit test_allocations test_baselines test_binary_metrics test_box_velocity test_csv test_metrics
               test_metrics_state test_multimodal test_oriented_iou test_safetensors test_tracker test_tracks_csv
               test_uncertainty commit_msg_hook check_paths function_length)
bboxpred_label(parity test_lstm test_portable test_pvlstm test_pvlstm_avx2 test_pvlstm_avx512 test_pvlstm_avx512bf16
               live_fixtures)
bboxpred_label(cli cli_predict cli_evaluate cli_hostile cli_threads cli_replay cli_uncertainty cli_plot cli_modes)
bboxpred_label(hostile test_hostile cli_hostile)
bboxpred_label(python live_fixtures python_tools jaad_tools python_module python_distributed)
bboxpred_label(slow consumer stream_memory replay_memory)

# The ISA matrix (CMakePresets.json, scripts/isa_matrix.sh): kernel_probe fails when this
# build's -march does not compile the baseline kernel it implies, BBOXPRED_EXPECT_KERNEL,
# or when the automatic kernel of a float cell, in the test's environment, is not
# BBOXPRED_EXPECT_RUN_KERNEL (a name, baseline or widest; tests/kernel_probe.cpp). A
# cross build runs it through CMAKE_CROSSCOMPILING_EMULATOR, as every test.
set(BBOXPRED_EXPECT_KERNEL "" CACHE STRING
    "The baseline kernel this build must compile (sse2, sse4.2, avx2, avx512, neon...); empty: no kernel_probe")
set(BBOXPRED_EXPECT_RUN_KERNEL "" CACHE STRING
    "The kernel kernel_probe expects Kernel::automatic to run: a name, baseline, widest, or empty (not checked)")
if(BBOXPRED_EXPECT_KERNEL)
  add_executable(kernel_probe kernel_probe.cpp)
  target_link_libraries(kernel_probe PRIVATE bboxpred_programs)
  add_test(NAME kernel_probe COMMAND kernel_probe ${BBOXPRED_EXPECT_KERNEL} ${BBOXPRED_EXPECT_RUN_KERNEL})
  set_tests_properties(kernel_probe PROPERTIES LABELS unit)
endif()
# test_allocations replaces glibc's malloc and calls __libc_malloc, which libc.a defines
# in the same object: it cannot link statically, so the static cross build
# (cmake/aarch64-linux-gnu.cmake) links it dynamically and its emulator passes -L.
if(TARGET test_allocations)
  set_property(TARGET test_allocations PROPERTY BBOXPRED_LINK_DYNAMIC ON)
endif()
