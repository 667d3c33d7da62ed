#!/usr/bin/env bash
# Runs every test of bboxpred on Debian 12: installs what is missing, builds
# (Release, -march=native), runs CTest (unit, parity against PyTorch with fixtures
# regenerated live, allocation, thread, CLI, hostile-input, streaming-memory and Python
# tool tests), then, each bounded in time:
#   - the Python module (python/, -DBBOXPRED_BUILD_PYTHON=ON, in build-python/) and its
#     pytest suite tests/test_python.py (CTest python_module),
#   - the ISA matrix (scripts/isa_matrix.sh, over the presets of CMakePresets.json): the
#     LSTM, parity and file-format tests built for x86-64 (SSE2 baseline, run on the
#     automatic kernel), x86-64-v2, haswell and skylake-avx512 (each run on its compiled
#     baseline kernel) and aarch64 (cross-compiled, run under qemu-aarch64; installs
#     ninja-build, g++-aarch64-linux-gnu and qemu-user when missing),
#   - the unit tests and the CLI suites under AddressSanitizer + UndefinedBehaviorSanitizer,
#   - the threaded tests (the model's and the Tracker's) and `predict --threads 2` under ThreadSanitizer,
#   - the libFuzzer harnesses of tests/fuzz (clang), 20 000 inputs each, after
#     replaying the committed reproducers (scripts/fuzz.sh runs them longer).
# usage: scripts/test.sh [--no-matrix] [--no-sanitizers]
#   --no-matrix      skip the ISA matrix
#   --no-sanitizers  skip the sanitizer and fuzz stages
set -euo pipefail
cd "$(dirname "$0")/.."
matrix=1
sanitizers=1
for arg in "$@"; do
  case "$arg" in
    --no-matrix) matrix=0 ;;
    --no-sanitizers) sanitizers=0 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "test.sh: unknown argument '$arg' (--no-matrix, --no-sanitizers)" >&2; exit 2 ;;
  esac
done
# Each stage's start and the time so far, so that a CI log shows where the budget goes.
stage() { echo "== test.sh: $1 (at ${SECONDS} s)"; }
trap 'echo "== test.sh: finished after ${SECONDS} s"' EXIT
source scripts/deps.sh
stage "dependencies"
ensure_deps
jobs=${JOBS:-$(nproc)}

stage "release build"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_TESTS=ON -DBBOXPRED_BUILD_CLI=ON \
  -DBBOXPRED_BUILD_BENCHMARKS=ON >/dev/null
cmake --build build -j "$jobs"
stage "ctest"
# Two at a time; the tests that build projects or bound memory run alone (RUN_SERIAL).
ctest --test-dir build --output-on-failure -j "$jobs"

stage "python module"
# The Python module, built without -march as a package would be, and its tests.
cmake -S . -B build-python -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_PYTHON=ON -DBBOXPRED_BUILD_TESTS=ON \
  -DBBOXPRED_BUILD_CLI=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF -DBBOXPRED_BUILD_BENCHMARKS=OFF >/dev/null
timeout 900 cmake --build build-python -j "$jobs" --target bboxpred_python
# The distributed evaluation is compared with the release build's command line.
BBOXPRED_CLI="$PWD/build/cli/bboxpred" timeout 600 ctest --test-dir build-python \
  -R '^(python_module|python_distributed)$' --output-on-failure

# The tests that depend on the instruction set, on every x86 level and on aarch64; it
# exits non-zero when any target fails (its summary lists them, logs in build-isa/).
if [ $matrix -eq 1 ]; then
  stage "isa matrix"
  # Each target's tests are its preset's (CMakePresets.json). Only aarch64 runs the
  # file-format test: it does not depend on the x86 level, and on aarch64 it checks
  # another architecture's loads. One call, so that aarch64's emulated tests run while
  # the x86 targets build.
  bash scripts/isa_matrix.sh --jobs "$jobs" ||
    { echo "test.sh: the ISA matrix failed (build-isa/ has the logs)" >&2; exit 1; }
fi

[ $sanitizers -eq 1 ] || exit 0

# The Python, live-fixture, packaging and memory tests do not involve sanitized code
# (and a sanitizer's shadow memory would fail the memory bound).
stage "asan+ubsan"
# -O1 -g1 (line tables only): the sanitizers' recommended level, and half the compile time
# of -O2 -g, which decides this stage's length. A unity build compiles the command line's
# ten sources as two translation units (82 s against 183 s here); every other target
# has one source, so it changes nothing else.
san="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
sanopt="-O1 -g1 -DNDEBUG"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$sanopt" \
  -DBBOXPRED_BUILD_CLI=ON -DBBOXPRED_BUILD_EXAMPLES=OFF -DBBOXPRED_BUILD_BENCHMARKS=OFF -DBBOXPRED_COMPILED_LIBRARY=OFF \
  -DCMAKE_UNITY_BUILD=ON -DCMAKE_CXX_FLAGS="$san" -DCMAKE_EXE_LINKER_FLAGS="$san" >/dev/null
cmake --build build-asan -j "$jobs"
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 BBOXPRED_SANITIZED=1 \
  ctest --test-dir build-asan --output-on-failure -j "$jobs" -LE 'python|slow' -FS live

stage "tsan"
tsan="-fsanitize=thread -fno-omit-frame-pointer"
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$sanopt" \
  -DBBOXPRED_BUILD_CLI=ON -DBBOXPRED_BUILD_EXAMPLES=OFF \
  -DBBOXPRED_BUILD_BENCHMARKS=OFF -DCMAKE_UNITY_BUILD=ON -DCMAKE_CXX_FLAGS="$tsan" -DCMAKE_EXE_LINKER_FLAGS="$tsan" >/dev/null
cmake --build build-tsan -j "$jobs" --target test_pvlstm test_tracker bboxpred
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
(cd tests && ../build-tsan/tests/test_pvlstm -tc='*thread*' && ../build-tsan/tests/test_tracker -tc='*thread*')
bash tests/cli_threads.sh build-tsan/cli/bboxpred

stage "fuzz"
# A fixed seed keeps CI reproducible; scripts/fuzz.sh alone draws a random one.
FUZZ_SEED=${FUZZ_SEED:-1} bash scripts/fuzz.sh --runs "${FUZZ_RUNS:-20000}"
