#!/usr/bin/env bash
# Benchmarks bboxpred against PyTorch and ONNX Runtime on the same weights and inputs
# (3D: H 64 to 512, observe 4 / predict 4 with the attribute head, H 512 observe 15 /
# predict 60; 2D: H 512, observe 16 / predict 16 with the crossing head; float, BF16 and
# int8), the accuracy cost of BF16 weights, the whole-process overhead of `bboxpred
# predict` and the target rows on each run-time kernel of a -DBBOXPRED_NATIVE=OFF build
# (DIR-generic); writes docs/benchmarks.md and docs/benchmarks_latency.png, then its
# streaming section (scripts/bench_replay.sh).
#
#   scripts/bench.sh [--quick] [--torch-blas openblas|system] [--keep-openblas-env]
#                    [--build-dir DIR]
#
# --quick              short repetitions (to check the pipeline; the report says so)
# --torch-blas         openblas (default when installed), as the project's training uses,
#                      or system: whatever libblas.so.3 the alternatives point at.
# --keep-openblas-env  keep OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE for the timed PyTorch
#                      runs (by default unset: OpenBLAS picks this CPU's own kernels).
#
# Installs when missing: libopenblas0-pthread (the BLAS alternatives left as they were),
# hyperfine, nodejs and npm; npm's onnxruntime-node (ORT_VERSION, default 1.30.0) into
# DIR/onnxruntime. Environment: BBOXPRED_PEAK_GFLOPS (bench/bench_pvlstm.cpp), PYTHON,
# JOBS (default 2); BBOXPRED_KERNEL for the main run (the kernel runs set their own).
set -euo pipefail

cd "$(dirname "$0")/.."
COMMAND="scripts/bench.sh${*:+ $*}"
QUICK=0 TORCH_BLAS=openblas KEEP_OPENBLAS_ENV=0 BUILD=build-bench
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --torch-blas) TORCH_BLAS=${2:?--torch-blas needs openblas or system}; shift ;;
    --keep-openblas-env) KEEP_OPENBLAS_ENV=1 ;;
    --build-dir) BUILD=${2:?--build-dir needs a directory}; shift ;;
    -h|--help) sed -n '/^set -euo pipefail$/q; 2,$p' "$0"; exit 0 ;;
    *) echo "bench.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
. scripts/python.sh
source scripts/deps.sh
PYTHON=$BBOXPRED_PYTHON
JOBS=${JOBS:-2}
OPENBLAS_DIR=/usr/lib/x86_64-linux-gnu/openblas-pthread
export LC_ALL=C

# Read before anything of ours runs, so that it measures the others.
STARTED=$(date -u +%Y-%m-%dT%H:%M:%SZ)
LOADAVG_START=$(cat /proc/loadavg)

mkdir -p "$BUILD"
alternative() { update-alternatives --query "$1" 2>/dev/null | sed -n 's/^Value: //p' || true; }
# libopenblas0-pthread registers itself for the libblas.so.3 and liblapack.so.3
# alternatives at a higher priority than what may be selected: every other program on the
# machine would switch BLAS. So the selections are put back; PyTorch reaches OpenBLAS
# through LD_LIBRARY_PATH alone.
install_missing() {
  local entry was now before=()
  for entry in libblas.so.3-x86_64-linux-gnu liblapack.so.3-x86_64-linux-gnu; do
    before+=("$entry=$(alternative "$entry")")
  done
  ensure_packages "$@" >>"$BUILD/apt.log" 2>&1 ||
    echo "bench.sh: apt-get install $* failed (see $BUILD/apt.log); going on without" >&2
  for entry in "${before[@]}"; do
    was=${entry#*=} now=$(alternative "${entry%%=*}")
    if [[ $now == *openblas* && -n $was && $now != "$was" ]]; then
      update-alternatives --set "${entry%%=*}" "$was" >>"$BUILD/apt.log" 2>&1
      echo "bench.sh: ${entry%%=*} set back to $was (the install had selected $now)"
    fi
  done
}
install_missing libopenblas0-pthread hyperfine
command -v node >/dev/null || install_missing nodejs npm

# configure DIR CMAKE_OPTION...: a Release build with the benchmarks, without the tests.
configure() {
  local dir=$1
  shift
  mkdir -p "$dir"
  echo "== build ($dir, Release $*)"
  cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_BENCHMARKS=ON -DBBOXPRED_BUILD_TESTS=OFF \
    "$@" >"$dir/configure.log" 2>&1 || { cat "$dir/configure.log" >&2; exit 1; }
}
configure "$BUILD" -DBBOXPRED_BUILD_CLI=ON
cmake --build "$BUILD" --target bench_pvlstm bboxpred -j "$JOBS"
# The same benchmark without -march=native (SSE2 baseline): float models run the
# widest kernel chosen at run time, or the one BBOXPRED_KERNEL forces.
GENERIC="$BUILD-generic"
configure "$GENERIC" -DBBOXPRED_NATIVE=OFF -DBBOXPRED_BUILD_CLI=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF
cmake --build "$GENERIC" --target bench_pvlstm -j "$JOBS"
BENCH_BIN="$BUILD/bench/bench_pvlstm" GENERIC_BIN="$GENERIC/bench/bench_pvlstm" CLI_BIN="$BUILD/cli/bboxpred"
DATA="$BUILD/bench-data" OUT="$BUILD/bench-results"
mkdir -p "$OUT"

case "$TORCH_BLAS" in
  openblas)
    if [ -e "$OPENBLAS_DIR/libblas.so.3" ]; then BLAS_ENV="LD_LIBRARY_PATH=$OPENBLAS_DIR"
    else echo "bench.sh: $OPENBLAS_DIR not installed, PyTorch uses the system BLAS" >&2; BLAS_ENV=""; fi ;;
  system) BLAS_ENV="" ;;
  *) echo "bench.sh: --torch-blas openblas or system, not '$TORCH_BLAS'" >&2; exit 2 ;;
esac
if [ "$KEEP_OPENBLAS_ENV" = 1 ]; then TORCH_ENV=$BLAS_ENV
else TORCH_ENV="env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE${BLAS_ENV:+ $BLAS_ENV}"; fi

# Each command below is recorded in the report and run as recorded (eval), so that the two
# cannot drift apart.
run() { echo "== $1: $2"; eval "$2"; }
# The references (self-tests, float64 boxes) come from the environment's own OpenBLAS
# settings, not the timed run's: the timed kernels are checked against other kernels.
MAKE_DATA_CMD="${BLAS_ENV:+$BLAS_ENV }$PYTHON tools/bench_torch.py make-data --out $DATA"
run "weights and inputs" "$MAKE_DATA_CMD"

if [ "$QUICK" = 1 ]; then
  GB_ARGS="--benchmark_min_time=0.05 --benchmark_repetitions=3 --benchmark_report_aggregates_only=true"
  TORCH_ARGS="--quick" PROCESS_RUNS=3
else
  # Medians of 5 repetitions: the machine may not be quiet.
  GB_ARGS="--benchmark_min_time=0.2 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true"
  TORCH_ARGS="" PROCESS_RUNS=10
fi
CPP_CMD="BBOXPRED_BENCH_DATA=$DATA $BENCH_BIN $GB_ARGS --benchmark_out=$OUT/cpp.json --benchmark_out_format=json"
TORCH_RUN="${TORCH_ENV:+$TORCH_ENV }$PYTHON tools/bench_torch.py run --data $DATA"
TORCH1_CMD="$TORCH_RUN --threads 1 $TORCH_ARGS -o $OUT/torch1.json"
# Two threads only where the C++ side has two-thread rows.
TORCH2_FILTER="'^pvlstm/f32/H512/(o4p4_attr|o15p60/batch:(1|64)\$)'"
TORCH2_CMD="$TORCH_RUN --threads 2 --filter $TORCH2_FILTER $TORCH_ARGS -o $OUT/torch2.json"
# The targets' rows (one thread, H = 512, observe 4 / predict 4 + attributes, batches 1
# and 64, float, BF16 and int8) on each build and kernel, one run right after the other:
# "build:BBOXPRED_KERNEL" pairs, the native build on its own kernel first, then the
# run-time kernels this CPU has (the benchmark exits at start-up on one it lacks).
KERNEL_RUNS="native:automatic generic:automatic"
for k in avx512bf16 avx512 avx2; do
  if BBOXPRED_KERNEL=$k "$GENERIC_BIN" --benchmark_list_tests >/dev/null 2>&1; then
    KERNEL_RUNS="$KERNEL_RUNS generic:$k"
  else
    echo "bench.sh: this CPU cannot run the $k kernel: not timed" >&2
  fi
done
KERNEL_RUNS="$KERNEL_RUNS generic:baseline"
kernel_json() { echo "$OUT/kernel_${1%%:*}_${1#*:}.json"; }
kernel_cmd() {
  local bin=$GENERIC_BIN
  [ "${1%%:*}" != native ] || bin=$BENCH_BIN
  echo "BBOXPRED_KERNEL=${1#*:} BBOXPRED_BENCH_DATA=$DATA $bin" \
    "--benchmark_filter='^pvlstm/(f32|bf16|i8)/H512/o4p4_attr/batch:(1|64)/real_time\$' $GB_ARGS" \
    "--benchmark_out=$(kernel_json "$1") --benchmark_out_format=json"
}
# The ONNX Runtime anchor: its npm package (the install script only fetches GPU
# providers, which are not needed), the model exported to ONNX (float and int8), one thread.
ORT_VERSION=${ORT_VERSION:-1.30.0}
ORT_DIR="$BUILD/onnxruntime"
ORT_EXPORT_CMD="$PYTHON tools/bench_onnx.py --data $DATA"
ORT_CMD="node tools/bench_onnxruntime.mjs --data $DATA --ort $ORT_DIR$( [ "$QUICK" != 1 ] || echo ' --quick') -o $OUT/ort.json"
if [ ! -d "$ORT_DIR/node_modules/onnxruntime-node" ] && command -v npm >/dev/null; then
  echo "== npm install onnxruntime-node@$ORT_VERSION (log: $ORT_DIR/npm.log)"
  mkdir -p "$ORT_DIR"
  npm install --prefix "$ORT_DIR" --ignore-scripts --no-audit --no-fund "onnxruntime-node@$ORT_VERSION" \
    >"$ORT_DIR/npm.log" 2>&1 || echo "bench.sh: npm install onnxruntime-node failed (see $ORT_DIR/npm.log): no ONNX Runtime column" >&2
fi
ACCURACY_CMD="$PYTHON tools/bench_torch.py accuracy --data $DATA --cli $CLI_BIN --out $OUT -o $OUT/accuracy.json"
# The whole process: loading (with the self-test), CSV parsing, inference at batch 64,
# CSV writing. --shell=none: no shell start-up to subtract, which is noisy itself.
PROCESS_CMD="$CLI_BIN predict --weights $DATA/pvlstm_h512.safetensors --input $DATA/process_tracks.csv --output $OUT/process_predictions.csv --batch 64"
HYPERFINE_CMD="hyperfine --shell=none --style basic --warmup 1 --runs $PROCESS_RUNS --export-json $OUT/process.json '$PROCESS_CMD'"

# CPU seconds: all CPUs busy (from /proc/stat), and this shell's children, from
# `times`, which must run in this shell itself: in a pipe or $(...) it would report
# the subshell's own (empty) children.
busy_seconds() { awk -v hz="$(getconf CLK_TCK)" '/^cpu /{ print ($2 + $3 + $4 + $7 + $8 + $9) / hz; exit }' /proc/stat; }
times_seconds() {
  awk 'NR == 2 { t = 0; for (i = 1; i <= 2; i++) { split($i, a, "m"); sub("s", "", a[2]); t += a[1] * 60 + a[2] } print t }' "$1"
}
T0=$(date +%s.%N); BUSY0=$(busy_seconds); times >"$OUT/times0.txt"

run bboxpred "$CPP_CMD"
for k in $KERNEL_RUNS; do
  run "kernels, ${k%%:*} build, BBOXPRED_KERNEL=${k#*:}" "$(kernel_cmd "$k")"
done
run "PyTorch, 1 thread" "$TORCH1_CMD"
run "PyTorch, 2 threads" "$TORCH2_CMD"
rm -f "$OUT/ort.json" "$OUT/process.json"
if [ -d "$ORT_DIR/node_modules/onnxruntime-node" ] && command -v node >/dev/null; then
  run "ONNX Runtime" "$ORT_EXPORT_CMD && $ORT_CMD" ||
    echo "bench.sh: the ONNX Runtime run failed: no ONNX Runtime column" >&2
fi
run "accuracy of BF16 weights" "$ACCURACY_CMD"
if command -v hyperfine >/dev/null; then
  run "whole process" "$HYPERFINE_CMD"
else
  echo "bench.sh: hyperfine not installed: no whole-process check" >&2
fi

T1=$(date +%s.%N); BUSY1=$(busy_seconds); times >"$OUT/times1.txt"
OWN0=$(times_seconds "$OUT/times0.txt"); OWN1=$(times_seconds "$OUT/times1.txt")
FOREIGN=$(awk -v t0="$T0" -v t1="$T1" -v b0="$BUSY0" -v b1="$BUSY1" -v o0="$OWN0" -v o1="$OWN1" \
  'BEGIN { f = ((b1 - b0) - (o1 - o0)) / (t1 - t0); printf "%.3f", f < 0 ? 0 : f }')

cache() { sed -n "s/^$1:[A-Z]*=//p" "$BUILD/CMakeCache.txt"; }
CXX=$(cache CMAKE_CXX_COMPILER)
NATIVE=$( [ "$(cache BBOXPRED_NATIVE)" != ON ] || echo ' `-march=native`')
BUILD_INFO="$("$CXX" --version | head -n 1), \`$(cache CMAKE_CXX_FLAGS_RELEASE)\`$NATIVE"
REVISION="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$( [ -z "$(git status --porcelain 2>/dev/null)" ] || echo ' + uncommitted changes')"

# The details in the order the commands ran.
report=(--cpp "$OUT/cpp.json" --torch "$OUT/torch1.json" --torch "$OUT/torch2.json"
  --md docs/benchmarks.md --plot docs/benchmarks_latency.png --command "$COMMAND"
  --detail "$MAKE_DATA_CMD" --detail "$CPP_CMD")
for k in $KERNEL_RUNS; do
  report+=(--detail "$(kernel_cmd "$k")" --kernel-run "${k%%:*}" "${k#*:}" "$(kernel_json "$k")")
done
report+=(--detail "$TORCH1_CMD" --detail "$TORCH2_CMD"
  --detail "$ACCURACY_CMD" --accuracy "$OUT/accuracy.json" --process-input "$DATA/process_tracks.csv"
  --started "$STARTED" --loadavg-start "$LOADAVG_START" --foreign-cores "$FOREIGN"
  --build "$BUILD_INFO" --revision "$REVISION")
[ ! -e "$OUT/process.json" ] || report+=(--detail "$HYPERFINE_CMD" --process "$OUT/process.json")
[ ! -e "$OUT/ort.json" ] || report+=(--detail "$ORT_EXPORT_CMD" --detail "$ORT_CMD" --ort "$OUT/ort.json")
# The int8 accuracy targets read scripts/bf16_accuracy.sh's report (minutes of its own).
[ ! -e docs/bf16-accuracy.md ] || report+=(--int8-accuracy docs/bf16-accuracy.md)
[ "$QUICK" != 1 ] || report+=(--quick)
"$PYTHON" tools/bench_report.py "${report[@]}"
# The streaming section (its own markers in docs/benchmarks.md, kept by bench_report.py).
bash scripts/bench_replay.sh --build-dir "$BUILD"
