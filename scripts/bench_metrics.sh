#!/usr/bin/env bash
# Builds and runs bench/bench_metrics (C++) and tools/bench_metrics_numpy.py (the NumPy
# port of the public code) on the same 10^6 box pairs, and writes the side-by-side
# table to docs/metrics-benchmark.md.
#   scripts/bench_metrics.sh            (BUILD_DIR=build-bench, JOBS=2 by default)
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD_DIR=${BUILD_DIR:-$ROOT/build-bench}
JOBS=${JOBS:-2}
. "$ROOT/scripts/python.sh"
PY=$BBOXPRED_PYTHON
OUT=$ROOT/docs/metrics-benchmark.md

cmake -S "$ROOT" -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_BENCHMARKS=ON \
  -DBBOXPRED_BUILD_TESTS=OFF -DBBOXPRED_BUILD_CLI=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF >/dev/null
cmake --build "$BUILD_DIR" --target bench_metrics -j "$JOBS"

json=$(mktemp)
trap 'rm -f "$json" "$OUT.tmp"' EXIT
"$BUILD_DIR/bench/bench_metrics" --benchmark_format=json --benchmark_out="$json" \
  --benchmark_out_format=json --benchmark_min_time=0.5 >/dev/null

{
  echo "# Metrics benchmark"
  echo
  echo "Written by \`scripts/bench_metrics.sh\` on $(date -u +%Y-%m-%d): \`bench/bench_metrics\`"
  echo "(Google Benchmark, Release, one thread) against \`tools/bench_metrics_numpy.py\`"
  echo "(the NumPy port of the public code's formulas, \`tools/metrics_ref.py\`), same machine,"
  echo "same run. CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')."
  echo
  "$PY" "$ROOT/tools/bench_metrics_numpy.py" --cpp-json "$json"
  echo
  echo "The C++ accumulator rows compute more than the NumPy ones at the same time:"
  echo "compensated sums, non-finite checks with the track and step, degenerate-box counts."
  echo "The oriented IoU has no vectorised NumPy counterpart (the test reference,"
  echo "\`tools/oriented_iou_ref.py\`, solves a linear program and a convex hull per pair)."
} >"$OUT.tmp"
mv "$OUT.tmp" "$OUT"
cat "$OUT"
