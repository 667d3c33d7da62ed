#!/usr/bin/env bash
# Runs every test of bboxpred on Debian 12: installs what is missing, builds
# (Release, -march=native), runs CTest (unit, parity against PyTorch with fixtures
# regenerated live, allocation, thread, CLI and Python tool tests), then builds the
# unit tests once more under AddressSanitizer + UndefinedBehaviorSanitizer and runs them.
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

if [ "${1:-}" != "--no-sanitizers" ]; then
  san="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBBOXPRED_BUILD_EXAMPLES=OFF \
    -DBBOXPRED_BUILD_BENCHMARKS=OFF -DCMAKE_CXX_FLAGS="$san" -DCMAKE_EXE_LINKER_FLAGS="$san" >/dev/null
  cmake --build build-asan -j "$jobs"
  # The Python, live-fixture and packaging tests do not involve the sanitized code.
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --test-dir build-asan --output-on-failure -E 'live_fixtures|python_tools|consumer' -FS live
fi
