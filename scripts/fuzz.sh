#!/usr/bin/env bash
# Builds the libFuzzer harnesses of tests/fuzz with clang (ASan + UBSan), replays the
# committed reproducers of tests/fuzz/regressions/<harness>/, then fuzzes each harness
# for a bounded number of inputs from a copy of the seed corpus that
# tools/make_fuzz_corpus.py writes. Exits non-zero if any harness crashes, leaks,
# hits undefined behaviour, runs out of memory or times out; the reproducer is left
# in build-fuzz/artifacts/<harness>/. Nothing is written into the source tree.
# usage: scripts/fuzz.sh [--runs N] [--seconds S]
#   --runs N     inputs per harness (default 20000)
#   --seconds S  stop each harness after S seconds (default: no time bound)
# Environment: JOBS (build jobs, default nproc), BUILD_DIR (default build-fuzz),
# FUZZ_SEED (libFuzzer -seed, default random), FUZZ_HARNESSES (default all three),
# BBOXPRED_PYTHON (default: scripts/python.sh's, with NumPy).
set -euo pipefail
cd "$(dirname "$0")/.."

runs=20000
seconds=0
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=${2:?--runs needs a number}; shift 2 ;;
    --runs=*) runs=${1#*=}; shift ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --seconds=*) seconds=${1#*=}; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1' (--runs N, --seconds S)" >&2; exit 2 ;;
  esac
done
case "$runs$seconds" in *[!0-9]*) echo "fuzz.sh: --runs and --seconds take whole numbers" >&2; exit 2 ;; esac

jobs=${JOBS:-$(nproc)}
build=${BUILD_DIR:-build-fuzz}
. scripts/python.sh
python=$BBOXPRED_PYTHON
harnesses=(${FUZZ_HARNESSES:-fuzz_safetensors fuzz_model fuzz_csv fuzz_replay})
start=$(date +%s)

# Dependencies: installed when missing and running as root (Debian 12 package names).
# libFuzzer and the sanitizer runtimes of the installed clang.
can_link() {
  echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' |
    clang++ -x c++ -fsanitize=fuzzer,address,undefined -o /dev/null - 2>/dev/null
}
missing=()
if ! command -v clang++ >/dev/null; then
  missing+=(clang libclang-rt-14-dev)
elif ! can_link; then
  missing+=(libclang-rt-14-dev)
fi
for p in cmake libeigen3-dev nlohmann-json3-dev python3-numpy python3-torch; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ] && [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  echo "installing: ${missing[*]}"
  apt-get update -qq || true
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" || true
fi
if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: skipped: clang++ not found (install clang and libclang-rt-14-dev)"
  exit 0
fi
if ! can_link; then
  echo "fuzz.sh: clang++ cannot link -fsanitize=fuzzer,address,undefined: install libclang-rt-14-dev" >&2
  exit 1
fi

cmake -S tests/fuzz -B "$build" -DCMAKE_CXX_COMPILER=clang++ >/dev/null
cmake --build "$build" -j "$jobs"

# Seeds, regenerated, then copied: the fuzzer adds to its copy only.
"$python" tools/make_fuzz_corpus.py --out "$build/corpus-seed"
rm -rf "$build/corpus" "$build/artifacts" "$build/logs"
mkdir -p "$build/logs"
cp -r "$build/corpus-seed" "$build/corpus"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
limits=(-rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10)
declare -A corpus=([fuzz_safetensors]=safetensors [fuzz_model]=model [fuzz_csv]=csv [fuzz_replay]=replay)
failed=()

for h in "${harnesses[@]}"; do
  exe="$build/$h"
  mkdir -p "$build/artifacts/$h"
  art="$build/artifacts/$h/"
  # 1. The committed reproducers, each once.
  repros=()
  if [ -d "tests/fuzz/regressions/$h" ]; then
    while IFS= read -r -d '' f; do repros+=("$f"); done < <(
      find "tests/fuzz/regressions/$h" -type f ! -name 'README*' ! -name '.*' -print0 | sort -z)
  fi
  if [ ${#repros[@]} -gt 0 ]; then
    echo "== $h: replaying ${#repros[@]} regression input(s)"
    if ! "$exe" "${limits[@]}" -artifact_prefix="$art" "${repros[@]}" >"$build/logs/$h.regressions.log" 2>&1; then
      echo "FAIL $h: a regression input crashes again (log: $build/logs/$h.regressions.log)"
      grep -E "^Running:|ERROR|SUMMARY|runtime error|terminate|#[0-9] " "$build/logs/$h.regressions.log" | head -30
      failed+=("$h (regressions)")
      continue
    fi
  fi
  # 2. Fuzzing, bounded.
  args=(-runs="$runs" -dict=tests/fuzz/bboxpred.dict "${limits[@]}" -artifact_prefix="$art" -print_final_stats=1)
  [ "$seconds" -gt 0 ] && args+=(-max_total_time="$seconds")
  [ -n "${FUZZ_SEED:-}" ] && args+=(-seed="$FUZZ_SEED")
  bound="$runs runs"
  [ "$seconds" -gt 0 ] && bound+=", at most $seconds s"
  echo "== $h: fuzzing ($bound) from $(ls "$build/corpus/${corpus[$h]}" | wc -l) seeds"
  t0=$(date +%s)
  if "$exe" "${args[@]}" "$build/corpus/${corpus[$h]}" >"$build/logs/$h.log" 2>&1; then
    echo "   ok in $(( $(date +%s) - t0 )) s: $(grep -E '^stat::number_of_executed_units' "$build/logs/$h.log" | awk '{print $2}') inputs," \
         "coverage $(grep -oE 'cov: [0-9]+' "$build/logs/$h.log" | tail -1)"
  else
    echo "FAIL $h after $(( $(date +%s) - t0 )) s (log: $build/logs/$h.log); reproducer:"
    ls "$art" | sed "s|^|   $art|"
    grep -E "ERROR|SUMMARY|runtime error|terminate|#[0-9] " "$build/logs/$h.log" | head -30
    failed+=("$h")
  fi
done

echo "fuzz.sh: $(( $(date +%s) - start )) s in all"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: FAILED: ${failed[*]}"
  exit 1
fi
echo "fuzz.sh: no crash in ${harnesses[*]}"
