#!/usr/bin/env bash
# Times the Python module against the NumPy metrics reference, the C++ program and
# PyTorch (tools/bench_python.py) and writes the "From Python" section of
# docs/benchmarks.md between its markers; scripts/bench.sh's part is left as it is.
# Builds build-pybench/ with BBOXPRED_NATIVE=OFF (the module and the command line with
# the same flags: the binding's overhead) and the native command line in build/.
# Run it on a quiet machine: it records /proc/loadavg and flags a busy one.
# usage: scripts/bench_python.sh [--seconds S]   (default 2 per predict timing)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python.sh
seconds=2
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "bench_python.sh: unknown argument '$1' (--seconds S)" >&2; exit 2 ;;
  esac
done
source scripts/deps.sh
ensure_deps
jobs=${JOBS:-2}
data=${BBOXPRED_BENCH_DATA:-build-bench/bench-data}
openblas=/usr/lib/x86_64-linux-gnu/openblas-pthread
if [ ! -f "$data/pvlstm_h512.safetensors" ]; then
  LD_LIBRARY_PATH=$openblas "$BBOXPRED_PYTHON" tools/bench_torch.py make-data --out "$data"
fi
cmake -S . -B build-pybench -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_NATIVE=OFF -DBBOXPRED_BUILD_PYTHON=ON \
  -DBBOXPRED_BUILD_CLI=ON -DBBOXPRED_BUILD_TESTS=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF \
  -DBBOXPRED_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-pybench -j "$jobs" --target bboxpred bboxpred_python
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$jobs" --target bboxpred
PYTHONPATH=build-pybench/python "$BBOXPRED_PYTHON" tools/bench_python.py --data "$data" \
  --cli build-pybench/cli/bboxpred --cli-native build/cli/bboxpred --seconds "$seconds" \
  --md docs/benchmarks.md --command "scripts/bench_python.sh --seconds $seconds" \
  -o build-pybench/bench_python.json
