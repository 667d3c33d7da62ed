#!/usr/bin/env bash
# Builds the libFuzzer harnesses of tests/fuzz with clang (ASan + UBSan), replays the
# committed reproducers of tests/fuzz/regressions/, then fuzzes each harness from a copy
# of tools/make_fuzz_corpus.py's seeds (tests/fuzz/README.md). Exits 1 if a harness
# crashes, leaks, hits undefined behaviour, runs out of memory or times out, the
# reproducer left in build-fuzz/artifacts/<harness>/.
# usage: scripts/fuzz.sh [--runs N] [--seconds S]
#   --runs N     inputs per harness (default 20000)
#   --seconds S  stop each harness after S seconds (default: no time bound)
# Environment: JOBS (build jobs, default nproc), BUILD_DIR (default build-fuzz),
# FUZZ_SEED (libFuzzer -seed, default random), FUZZ_HARNESSES (default all four),
# BBOXPRED_PYTHON (default: scripts/python.sh's, with NumPy).
set -euo pipefail
cd "$(dirname "$0")/.."

runs=20000
seconds=0
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=${2:?--runs needs a number}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1' (--runs N, --seconds S)" >&2; exit 2 ;;
  esac
done
case "$runs$seconds" in *[!0-9]*) echo "fuzz.sh: --runs and --seconds take whole numbers" >&2; exit 2 ;; esac

build=${BUILD_DIR:-build-fuzz}
. scripts/python.sh
harnesses=(${FUZZ_HARNESSES:-fuzz_safetensors fuzz_model fuzz_csv fuzz_replay})
start=$(date +%s)

# libFuzzer and the sanitizer runtimes of the installed clang, installed when missing.
can_link() {
  echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' |
    clang++ -x c++ -fsanitize=fuzzer,address,undefined -o /dev/null - 2>/dev/null
}
. scripts/deps.sh
need=(cmake libeigen3-dev nlohmann-json3-dev python3-numpy python3-torch)
command -v clang++ >/dev/null || need+=(clang)
can_link || need+=(libclang-rt-14-dev)
ensure_packages "${need[@]}" || true
command -v clang++ >/dev/null ||
  { echo "fuzz.sh: skipped: clang++ not found (install clang and libclang-rt-14-dev)"; exit 0; }
can_link ||
  { echo "fuzz.sh: clang++ cannot link -fsanitize=fuzzer,address,undefined: install libclang-rt-14-dev" >&2; exit 1; }

cmake -S tests/fuzz -B "$build" -DCMAKE_CXX_COMPILER=clang++ >/dev/null
cmake --build "$build" -j "${JOBS:-$(nproc)}"

# Seeds, regenerated, then copied: the fuzzer adds to its copy only.
"$BBOXPRED_PYTHON" tools/make_fuzz_corpus.py --out "$build/corpus-seed"
rm -rf "$build/corpus" "$build/artifacts" "$build/logs"
mkdir -p "$build/logs"
cp -r "$build/corpus-seed" "$build/corpus"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
limits=(-rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10)
declare -A corpus=([fuzz_safetensors]=safetensors [fuzz_model]=model [fuzz_csv]=csv [fuzz_replay]=replay)
failed=()
# report LOG: the lines of a sanitizer's or libFuzzer's report that tell the failure.
report() { grep -E "^Running:|ERROR|SUMMARY|runtime error|terminate|#[0-9] " "$1" | head -30; }

for h in "${harnesses[@]}"; do
  art="$build/artifacts/$h/"
  log="$build/logs/$h"
  mkdir -p "$art"
  # 1. The committed reproducers, each once.
  repros=()
  [ -d "tests/fuzz/regressions/$h" ] && mapfile -d '' -t repros < <(
    find "tests/fuzz/regressions/$h" -type f ! -name 'README*' ! -name '.*' -print0 | sort -z)
  if [ ${#repros[@]} -gt 0 ]; then
    echo "== $h: replaying ${#repros[@]} regression input(s)"
    if ! "$build/$h" "${limits[@]}" -artifact_prefix="$art" "${repros[@]}" >"$log.regressions.log" 2>&1; then
      echo "FAIL $h: a regression input crashes again (log: $log.regressions.log)"
      report "$log.regressions.log"
      failed+=("$h (regressions)")
      continue
    fi
  fi
  # 2. Fuzzing, bounded.
  args=(-runs="$runs" -dict=tests/fuzz/bboxpred.dict "${limits[@]}" -artifact_prefix="$art"
        -print_final_stats=1)
  bound="$runs runs"
  [ "$seconds" -gt 0 ] && args+=(-max_total_time="$seconds") && bound+=", at most $seconds s"
  [ -n "${FUZZ_SEED:-}" ] && args+=(-seed="$FUZZ_SEED")
  echo "== $h: fuzzing ($bound) from $(ls "$build/corpus/${corpus[$h]}" | wc -l) seeds"
  t0=$(date +%s)
  if "$build/$h" "${args[@]}" "$build/corpus/${corpus[$h]}" >"$log.log" 2>&1; then
    inputs=$(awk '/^stat::number_of_executed_units/ {print $2}' "$log.log")
    cov=$(grep -oE 'cov: [0-9]+' "$log.log" | tail -1)
    echo "   ok in $(( $(date +%s) - t0 )) s: $inputs inputs, coverage $cov"
  else
    echo "FAIL $h after $(( $(date +%s) - t0 )) s (log: $log.log); reproducer:"
    ls "$art" | sed "s|^|   $art|"
    report "$log.log"
    failed+=("$h")
  fi
done

echo "fuzz.sh: $(( $(date +%s) - start )) s in all"
[ ${#failed[@]} -eq 0 ] || { echo "fuzz.sh: FAILED: ${failed[*]}"; exit 1; }
echo "fuzz.sh: no crash in ${harnesses[*]}"
