#!/usr/bin/env bash
# Runs every test of bboxpred on Debian 12, as CI does (.ci/run): installs what is missing
# (scripts/deps.sh), builds Release with -march=native and runs CTest, then, each bounded
# in time: the Python module and its pytest suites, the ISA matrix (scripts/isa_matrix.sh),
# the unit and CLI tests under ASan + UBSan, the threaded ones under TSan, and the
# libFuzzer harnesses (scripts/fuzz.sh), 20 000 inputs each after the committed reproducers.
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
# Built without -march, as a package would be.
cmake -S . -B build-python -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_PYTHON=ON -DBBOXPRED_BUILD_TESTS=ON \
  -DBBOXPRED_BUILD_CLI=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF -DBBOXPRED_BUILD_BENCHMARKS=OFF >/dev/null
timeout 900 cmake --build build-python -j "$jobs" --target bboxpred_python
# The distributed evaluation is compared with the release build's command line.
BBOXPRED_CLI="$PWD/build/cli/bboxpred" timeout 600 ctest --test-dir build-python \
  -R '^(python_module|python_distributed)$' --output-on-failure

if [ $matrix -eq 1 ]; then
  stage "isa matrix"
  # One call, so that aarch64's emulated tests run while the x86 targets build.
  bash scripts/isa_matrix.sh --jobs "$jobs" ||
    { echo "test.sh: the ISA matrix failed (build-isa/ has the logs)" >&2; exit 1; }
fi
[ $sanitizers -eq 1 ] || exit 0

# sanitized DIR FLAGS [OPTION...]: configures a sanitizer build. -O1 -g1 (line tables
# only): the sanitizers' recommended level, and half the compile time of -O2 -g. A unity
# build compiles the command line's ten sources as two translation units (82 s against
# 183 s here); every other target has one source, so it changes nothing else.
sanitized() {
  cmake -S . -B "$1" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
    -DBBOXPRED_BUILD_CLI=ON -DBBOXPRED_BUILD_EXAMPLES=OFF -DBBOXPRED_BUILD_BENCHMARKS=OFF \
    -DCMAKE_UNITY_BUILD=ON -DCMAKE_CXX_FLAGS="$2" -DCMAKE_EXE_LINKER_FLAGS="$2" "${@:3}" >/dev/null
}
# The Python, live-fixture, packaging and memory tests do not involve sanitized code
# (and a sanitizer's shadow memory would fail the memory bound).
stage "asan+ubsan"
sanitized build-asan "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer" \
  -DBBOXPRED_COMPILED_LIBRARY=OFF
cmake --build build-asan -j "$jobs"
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 BBOXPRED_SANITIZED=1 \
  ctest --test-dir build-asan --output-on-failure -j "$jobs" -LE 'python|slow' -FS live

stage "tsan"
sanitized build-tsan "-fsanitize=thread -fno-omit-frame-pointer"
cmake --build build-tsan -j "$jobs" --target test_pvlstm test_tracker bboxpred
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
(cd tests && ../build-tsan/tests/test_pvlstm -tc='*thread*' &&
  ../build-tsan/tests/test_tracker -tc='*thread*')
bash tests/cli_threads.sh build-tsan/cli/bboxpred

stage "fuzz"
# A fixed seed keeps CI reproducible; scripts/fuzz.sh alone draws a random one.
FUZZ_SEED=${FUZZ_SEED:-1} bash scripts/fuzz.sh --runs "${FUZZ_RUNS:-20000}"
