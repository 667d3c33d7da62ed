#!/usr/bin/env bash
# Runs every test of bboxpred on Debian 12: installs what is missing, builds
# (Release, -march=native), runs CTest (unit, parity against PyTorch with fixtures
# regenerated live, allocation, thread, CLI, hostile-input, streaming-memory and Python
# tool tests), then, each bounded in time:
#   - the unit tests and the CLI suites under AddressSanitizer + UndefinedBehaviorSanitizer,
#   - the threaded tests and `predict --threads 2` under ThreadSanitizer,
#   - the libFuzzer harnesses of tests/fuzz (clang), 20 000 inputs each, after
#     replaying the committed reproducers (scripts/fuzz.sh runs them longer).
# usage: scripts/test.sh [--no-sanitizers]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/deps.sh
ensure_deps
jobs=${JOBS:-$(nproc)}

cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_TESTS=ON -DBBOXPRED_BUILD_EXAMPLES=ON \
  -DBBOXPRED_BUILD_BENCHMARKS=ON >/dev/null
cmake --build build -j "$jobs"
ctest --test-dir build --output-on-failure

[ "${1:-}" = "--no-sanitizers" ] && exit 0

# The Python, live-fixture, packaging and memory tests do not involve sanitized code
# (and a sanitizer's shadow memory would fail the memory bound).
san="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBBOXPRED_BUILD_EXAMPLES=ON \
  -DBBOXPRED_BUILD_BENCHMARKS=OFF -DCMAKE_CXX_FLAGS="$san" -DCMAKE_EXE_LINKER_FLAGS="$san" >/dev/null
cmake --build build-asan -j "$jobs"
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 BBOXPRED_SANITIZED=1 \
  ctest --test-dir build-asan --output-on-failure -E 'live_fixtures|python_tools|consumer|stream_memory' -FS live

tsan="-fsanitize=thread -fno-omit-frame-pointer"
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBBOXPRED_BUILD_EXAMPLES=ON \
  -DBBOXPRED_BUILD_BENCHMARKS=OFF -DCMAKE_CXX_FLAGS="$tsan" -DCMAKE_EXE_LINKER_FLAGS="$tsan" >/dev/null
cmake --build build-tsan -j "$jobs" --target test_pvlstm bboxpred_cli
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
(cd tests && ../build-tsan/tests/test_pvlstm -tc='*thread*')
bash tests/cli_threads.sh build-tsan/examples/bboxpred

# A fixed seed keeps CI reproducible; scripts/fuzz.sh alone draws a random one.
FUZZ_SEED=${FUZZ_SEED:-1} bash scripts/fuzz.sh --runs "${FUZZ_RUNS:-20000}"
