#!/bin/sh
# Benchmarks bboxpred against the PyTorch reference on the same weights and inputs,
# and writes docs/benchmarks.md and docs/benchmarks_latency.png.
#
#   scripts/bench.sh [--quick] [--torch-blas openblas|system] [--build-dir DIR]
#
# --quick       short repetitions (to check the pipeline; not for quoting numbers)
# --torch-blas  openblas (default when installed): PyTorch with OpenBLAS, as the
#               project's training does; system: whatever libblas.so.3 the
#               alternatives system points at (on this image the reference BLAS).
#
# Environment: BBOXPRED_PEAK_GFLOPS (see bench/bench_pvlstm.cpp), PYTHON (default
# /usr/bin/python3, Debian's, with torch), JOBS (build parallelism, default 2).
set -eu

cd "$(dirname "$0")/.."
COMMAND="scripts/bench.sh${*:+ $*}"
QUICK=0
TORCH_BLAS=openblas
BUILD=build-bench
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --torch-blas) TORCH_BLAS=${2:?--torch-blas needs openblas or system}; shift ;;
    --build-dir) BUILD=${2:?--build-dir needs a directory}; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "bench.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
PYTHON=${PYTHON:-/usr/bin/python3}
JOBS=${JOBS:-2}
OPENBLAS_DIR=/usr/lib/x86_64-linux-gnu/openblas-pthread
export LC_ALL=C

# Read before anything of ours runs, so that it measures the others.
STARTED=$(date -u +%Y-%m-%dT%H:%M:%SZ)
LOADAVG_START=$(cat /proc/loadavg)

echo "== build ($BUILD, Release)"
mkdir -p "$BUILD"
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_BENCHMARKS=ON \
  -DBBOXPRED_BUILD_TESTS=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF >"$BUILD/configure.log" 2>&1 ||
  { cat "$BUILD/configure.log" >&2; exit 1; }
cmake --build "$BUILD" --target bench_pvlstm -j "$JOBS"
BENCH_BIN="$BUILD/bench/bench_pvlstm"
DATA="$BUILD/bench-data"
OUT="$BUILD/bench-results"
mkdir -p "$OUT"

echo "== weights and inputs ($DATA)"
"$PYTHON" tools/bench_torch.py make-data --out "$DATA"

case "$TORCH_BLAS" in
  openblas)
    if [ -e "$OPENBLAS_DIR/libblas.so.3" ]; then TORCH_ENV="LD_LIBRARY_PATH=$OPENBLAS_DIR"
    else echo "bench.sh: $OPENBLAS_DIR not installed, PyTorch uses the system BLAS" >&2; TORCH_ENV=""; fi ;;
  system) TORCH_ENV="" ;;
  *) echo "bench.sh: --torch-blas openblas or system, not '$TORCH_BLAS'" >&2; exit 2 ;;
esac

if [ "$QUICK" = 1 ]; then
  GB_ARGS="--benchmark_min_time=0.05 --benchmark_repetitions=3 --benchmark_report_aggregates_only=true"
  TORCH_ARGS="--quick"
else
  # Medians of 5 repetitions: the machine may not be quiet.
  GB_ARGS="--benchmark_min_time=0.2 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true"
  TORCH_ARGS=""
fi
# Recorded in the report and run as recorded (eval), so the two cannot drift apart.
CPP_CMD="BBOXPRED_BENCH_DATA=$DATA $BENCH_BIN $GB_ARGS --benchmark_out=$OUT/cpp.json --benchmark_out_format=json"
TORCH1_CMD="${TORCH_ENV:+$TORCH_ENV }$PYTHON tools/bench_torch.py run --data $DATA --threads 1 $TORCH_ARGS -o $OUT/torch1.json"
# Two threads only where the C++ side has two-thread rows.
TORCH2_CMD="${TORCH_ENV:+$TORCH_ENV }$PYTHON tools/bench_torch.py run --data $DATA --threads 2 --filter '^pvlstm/f32/H512/(o4p4_attr|o15p60/batch:(1|64)$)' $TORCH_ARGS -o $OUT/torch2.json"

# CPU seconds: all CPUs busy (from /proc/stat), and this shell's children, from
# `times`, which must run in this shell itself: in a pipe or $(...) it would report
# the subshell's own (empty) children.
busy_seconds() { awk -v hz="$(getconf CLK_TCK)" '/^cpu /{ print ($2 + $3 + $4 + $7 + $8 + $9) / hz; exit }' /proc/stat; }
times_seconds() {
  awk 'NR == 2 { t = 0; for (i = 1; i <= 2; i++) { split($i, a, "m"); sub("s", "", a[2]); t += a[1] * 60 + a[2] } print t }' "$1"
}
T0=$(date +%s.%N); BUSY0=$(busy_seconds); times >"$OUT/times0.txt"

echo "== bboxpred: $CPP_CMD"
eval "$CPP_CMD"
echo "== PyTorch, 1 thread: $TORCH1_CMD"
eval "$TORCH1_CMD"
echo "== PyTorch, 2 threads: $TORCH2_CMD"
eval "$TORCH2_CMD"

T1=$(date +%s.%N); BUSY1=$(busy_seconds); times >"$OUT/times1.txt"
OWN0=$(times_seconds "$OUT/times0.txt"); OWN1=$(times_seconds "$OUT/times1.txt")
FOREIGN=$(awk -v t0="$T0" -v t1="$T1" -v b0="$BUSY0" -v b1="$BUSY1" -v o0="$OWN0" -v o1="$OWN1" \
  'BEGIN { f = ((b1 - b0) - (o1 - o0)) / (t1 - t0); printf "%.3f", f < 0 ? 0 : f }')

CXX=$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$BUILD/CMakeCache.txt")
CXX_FLAGS=$(sed -n 's/^CMAKE_CXX_FLAGS_RELEASE:[A-Z]*=//p' "$BUILD/CMakeCache.txt")
NATIVE=$(sed -n 's/^BBOXPRED_NATIVE:[A-Z]*=//p' "$BUILD/CMakeCache.txt")
BUILD_INFO="$("$CXX" --version | head -n 1), \`$CXX_FLAGS\`$( [ "$NATIVE" = ON ] && echo ' `-march=native`')"
REVISION="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$( [ -n "$(git status --porcelain 2>/dev/null)" ] && echo ' + uncommitted changes')"

set -- --cpp "$OUT/cpp.json" --torch "$OUT/torch1.json" --torch "$OUT/torch2.json" \
  --md docs/benchmarks.md --plot docs/benchmarks_latency.png --command "$COMMAND" \
  --detail "$CPP_CMD" --detail "$TORCH1_CMD" --detail "$TORCH2_CMD" \
  --started "$STARTED" --loadavg-start "$LOADAVG_START" --foreign-cores "$FOREIGN" \
  --build "$BUILD_INFO" --revision "$REVISION"
[ "$QUICK" = 1 ] && set -- "$@" --quick
"$PYTHON" tools/bench_report.py "$@"
