#!/usr/bin/env bash
# The ISA matrix (docs/platforms.md): for each target, a preset of CMakePresets.json,
# cmake --preset T && cmake --build --preset T && ctest --preset T in build-isa/T; a summary.
# usage: scripts/isa_matrix.sh [--targets "x86-64 x86-64-v2 haswell skylake-avx512 aarch64"]
#                              [--tests "test_lstm test_pvlstm ..." | --all] [--jobs N] [--live]
#   --targets  configure presets (default: the list above); TARGET@clang is TARGET-clang
#   --tests    the test executables to run on every target instead of the presets' own
#              (kernel_probe always runs); --all: every tests/test_*.cpp
#   --jobs     parallel build jobs, and tests run at once (default: nproc). From 2, a
#              target's tests run while the next target builds (emulated targets first)
#   --live     also regenerate the full PyTorch fixtures once, for every target's test_pvlstm
# Exits 0 when every target built and passed its tests, kernel_probe included; the last
# line reads "N passed, M failed", counting targets. Logs: build-isa/<target>/logs/.
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
fail() { echo "isa_matrix.sh: $*" >&2; exit 2; }

targets="x86-64 x86-64-v2 haswell skylake-avx512 aarch64"
tests=""
jobs=$(nproc)
live=0
while [ $# -gt 0 ]; do
  case "$1" in
    --targets) targets=$2; shift 2 ;;
    --tests) tests=$2; shift 2 ;;
    --all) tests=$(cd tests && printf '%s\n' test_*.cpp | sed 's/\.cpp$//'); shift ;;
    --jobs) jobs=$2; shift 2 ;;
    --live) live=1; shift ;;
    -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 0 ;;
    *) fail "unknown argument: $1 (see --help)" ;;
  esac
done

presets=$(cmake --list-presets 2>&1) || fail "cmake --list-presets failed: $presets"
given=()
need=(ninja-build)
for t in $targets; do
  t=${t/@/-}
  grep -q "^ *\"$t\"" <<<"$presets" || fail "no configure preset '$t' (cmake --list-presets)"
  given+=("$t")
  case "$t" in aarch64*) need+=(g++-aarch64-linux-gnu qemu-user) ;; *clang*) need+=(clang) ;; esac
done

# A --tests list replaces the presets' targets and test filter alike.
build_args=()
test_args=()
if [ -n "$tests" ]; then
  present=()
  for t in $tests; do
    if [ -f "tests/$t.cpp" ]; then present+=("$t"); else echo "note: tests/$t.cpp does not exist, skipped"; fi
  done
  [ ${#present[@]} -gt 0 ] || fail "no test to run"
  build_args=(--target "${present[@]}" kernel_probe)
  test_args=(-R "^($(IFS='|'; echo "${present[*]}")|kernel_probe)\$")
fi

source scripts/deps.sh
{ ensure_deps && ensure_packages "${need[@]}"; } || fail "the packages it needs did not install"

root=build-isa
progress() { echo "[$(date +%H:%M:%S)] $*"; }

# Configure and build, in the foreground; false when there is nothing to test.
build_target() {
  local t=$1 dir=$root/$1 logs=$root/$1/logs fresh=()
  mkdir -p "$logs"
  rm -f "$logs"/*
  # A directory the Makefile-based isa_matrix.sh configured: CMake refuses another generator.
  if [ -f "$dir/CMakeCache.txt" ] && ! grep -q '^CMAKE_GENERATOR:INTERNAL=Ninja$' "$dir/CMakeCache.txt"; then
    fresh=(--fresh)
  fi
  if ! cmake --preset "$t" "${fresh[@]}" >"$logs/configure.log" 2>&1; then
    tail -20 "$logs/configure.log" | sed 's/^/  /' >"$logs/report.txt"
    echo "FAIL $t: configure failed ($logs/configure.log)" >"$logs/summary.txt"
    return 1
  fi
  # The tests' BBOXPRED_LIVE_FIXTURE_DIR is $dir/live_fixtures: the shared set, or none.
  if [ $live -eq 1 ]; then
    rm -rf "$dir/live_fixtures" && ln -s ../live_fixtures "$dir/live_fixtures"
  elif [ -L "$dir/live_fixtures" ]; then
    rm "$dir/live_fixtures"
  fi
  # A test that does not build fails alone (the preset's ninja -k 0): CTest runs the others.
  cmake --build --preset "$t" -j "$jobs" "${build_args[@]}" >"$logs/build.log" 2>&1 || : >"$logs/build.failed"
}

# CTest, then the target's report (logs/report.txt) and summary line (logs/summary.txt).
test_target() {
  local t=$1 build_s=$2 logs=$root/$1/logs last=$root/$1/Testing/Temporary/LastTest.log start=$SECONDS
  local rc probe count failed ran want nfailed ntests passed desc why=()
  ctest --preset "$t" -j "$jobs" --timeout 900 "${test_args[@]}" >"$logs/test.log" 2>&1
  rc=$?
  probe=$(sed -n 's/^kernel_probe: //p' "$last" 2>/dev/null | head -1)
  count=$(sed -n 's/^[0-9]*% tests passed, \([0-9]*\) tests* failed out of \([0-9]*\)$/\1 \2/p' \
    "$logs/test.log")
  failed=$(sed -n '/^The following tests FAILED:/,$ s/^[[:space:]]*[0-9]* - \([^ ]*\) .*/\1/p' \
    "$logs/test.log" | xargs)
  {
    [ -f "$logs/build.failed" ] && grep -E "error|FAILED:" "$logs/build.log" | head -30 | sed 's/^/  /'
    if [ $rc -eq 0 ]; then grep -E "Test +#" "$logs/test.log"; else head -200 "$logs/test.log"; fi
  } >"$logs/report.txt"
  [ -f "$logs/build.failed" ] && why+=("build failed ($logs/build.log)")
  [ -n "$failed" ] && why+=("failed: $failed")
  [ $rc -ne 0 ] && [ -z "$failed" ] && why+=("ctest exit $rc ($logs/test.log)")
  [ -z "$probe" ] && why+=("no kernel_probe output")
  # kernel_probe resolved the kernel as test_pvlstm does; test_pvlstm prints what it ran.
  ran=$(sed -n 's/^kernel: \([^ ]*\) .*/\1/p' "$last" 2>/dev/null | head -1)
  want=$(sed -n 's/.*, automatic \([^ ]*\) .*/\1/p' <<<"$probe")
  [ -n "$ran" ] && [ "$ran" != "$want" ] &&
    why+=("test_pvlstm ran kernel $ran, kernel_probe's automatic is ${want:-?}")
  read -r nfailed ntests <<<"${count:-? ?}"
  passed=$([ "$ntests" = "?" ] && echo "?" || echo $((ntests - nfailed)))
  desc="$t: ${probe:-kernels unknown}; tests $passed/$ntests passed"
  desc+=", build ${build_s}s, run $((SECONDS - start))s"
  if [ ${#why[@]} -eq 0 ]; then desc="PASS $desc"; else desc="FAIL $desc: $(IFS=';'; echo "${why[*]}")"; fi
  echo "$desc" >"$logs/summary.txt"
  progress "$desc"
}

start=$SECONDS
if [ $live -eq 1 ]; then
  . scripts/python.sh
  progress "live fixtures: tools/make_fixtures.py --set full --out $root/live_fixtures"
  mkdir -p "$root" && rm -rf "$root/live_fixtures"
  if ! "$BBOXPRED_PYTHON" tools/make_fixtures.py --set full --out "$root/live_fixtures" \
      >"$root/live_fixtures.log" 2>&1; then
    tail -5 "$root/live_fixtures.log"
    echo "isa_matrix.sh: live fixtures failed ($root/live_fixtures.log)" >&2
    exit 1
  fi
fi
# Emulated targets first: their slow tests then run while the next targets build.
schedule=()
for t in "${given[@]}"; do [[ $t == aarch64* ]] && schedule+=("$t"); done
for t in "${given[@]}"; do [[ $t == aarch64* ]] || schedule+=("$t"); done
for t in "${schedule[@]}"; do
  progress "$t: configure and build (-j $jobs)"
  s=$SECONDS
  build_target "$t" || { progress "$(cat "$root/$t/logs/summary.txt")"; continue; }
  progress "$t: built in $((SECONDS - s))s, testing"
  if [ "$jobs" -gt 1 ]; then test_target "$t" $((SECONDS - s)) & else test_target "$t" $((SECONDS - s)); fi
done
wait

nfail=0
summary=()
for t in "${given[@]}"; do
  printf '\n=== %s ===\n' "$t"
  cat "$root/$t/logs/report.txt" 2>/dev/null
  summary+=("$(cat "$root/$t/logs/summary.txt" 2>/dev/null || echo "FAIL $t: no result")")
  [[ ${summary[-1]} == PASS* ]] || nfail=$((nfail + 1))
done
printf '\n=== summary (%s targets, %ss, --jobs %s) ===\n' "${#given[@]}" $((SECONDS - start)) "$jobs"
printf '%s\n' "${summary[@]}"
echo "$(( ${#given[@]} - nfail )) passed, $nfail failed"
[ $nfail -eq 0 ]
