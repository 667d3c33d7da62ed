#!/usr/bin/env bash
# Builds and runs the unit and parity tests for CPU targets other than this machine's:
# one build directory per target, build-isa/<target>, Release, -DBBOXPRED_NATIVE=OFF and
# -march=<target> instead of -march=native. For each target a probe, compiled with the
# tests' own flags, prints two kernels (include/bboxpred/lstm.hpp):
#   - kernelInfo(Kernel::baseline), the Eigen code compiled for the target's -march. The
#     target fails when it is not the kernel that -march implies.
#   - kernelInfo(), the automatic kernel: on x86, the widest run-time kernel (avx2,
#     avx512, avx512bf16) this CPU has when it is wider than the baseline. Reported.
# Then it runs each test executable from tests/ as CTest does. The x86 -march targets
# run them with BBOXPRED_KERNEL=baseline, so that test_pvlstm exercises each level's
# compiled kernel (test_lstm checks every run-time kernel explicitly in any x86 build).
# The x86-64 target (plain -march=x86-64, the SSE2 baseline a BBOXPRED_NATIVE=OFF build
# gets) runs them on the automatic kernel instead: one binary that picks its kernel at
# run time. The target fails too when test_pvlstm reports another kernel than the one
# it should run. aarch64 has no run-time kernels: it is cross-compiled with Debian's
# g++-aarch64-linux-gnu (cmake/aarch64-linux-gnu.cmake, static executables) and run
# under qemu-aarch64. BBOXPRED_KERNEL from the caller's environment is never passed on.
# docs/platforms.md has the table of targets and results.
#
# usage: scripts/isa_matrix.sh [--targets "x86-64 x86-64-v2 haswell skylake-avx512 aarch64"]
#                              [--tests "test_lstm test_pvlstm ..." | --all] [--jobs N]
#                              [--timeout SECONDS] [--live] [--clean]
#   --targets  -march values for x86-64, or aarch64; TARGET@clang builds an x86 target
#              with clang++ instead of g++ (in build-isa/TARGET-clang). Default: the
#              list above. x86-64 (and x86-64@clang) tests the automatic kernel, every
#              other x86 target its baseline.
#   --tests    the test executables to build and run; default: the LSTM, parity,
#              file-format, allocation, hostile-input and geometry tests (all but test_metrics)
#   --all      every tests/test_*.cpp (adds test_metrics, about 40 s of build a target)
#   --jobs     parallel build jobs, and test executables run at once (default: nproc)
#   --timeout  seconds allowed to each test executable (default 900)
#   --live     also regenerate the full fixture set from PyTorch (hidden size 512
#              included; python3-torch) once into build-isa/live_fixtures, which
#              test_pvlstm of every target then reads, as CTest's live_fixtures does
#              (77 files, about 25 s; under qemu-aarch64 test_pvlstm then takes 200 s, not 140 s)
#   --clean    remove each target's build directory first
# Exit status 0 when every target built, reported its expected baseline kernel, ran
# test_pvlstm on the kernel it should and passed every test. The last line reads
# "N passed, M failed", counting targets.
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
. scripts/python.sh

targets="x86-64 x86-64-v2 haswell skylake-avx512 aarch64"
tests="test_lstm test_pvlstm test_portable test_safetensors test_allocations test_hostile
       test_baselines test_box_velocity test_oriented_iou"
jobs=$(nproc)
timeout_s=900
clean=0
live=0
while [ $# -gt 0 ]; do
  case "$1" in
    --targets) targets=$2; shift 2 ;;
    --tests) tests=$2; shift 2 ;;
    --all) tests=$(ls tests/test_*.cpp | sed 's|^tests/||; s|\.cpp$||'); shift ;;
    --jobs) jobs=$2; shift 2 ;;
    --timeout) timeout_s=$2; shift 2 ;;
    --clean) clean=1; shift ;;
    --live) live=1; shift ;;
    -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 0 ;;
    *) echo "isa_matrix.sh: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done

# Only the tests of this checkout.
present=()
for t in $tests; do
  if [ -f "tests/$t.cpp" ]; then present+=("$t"); else echo "note: tests/$t.cpp does not exist, skipped"; fi
done
[ ${#present[@]} -gt 0 ] || { echo "no test to run" >&2; exit 2; }

source scripts/deps.sh
ensure_deps

# The kernel a target must report, "name bits". Known targets by name; any other x86
# -march from the compiler's own predefined macros (the conditions of lstm.hpp).
expected_kernel() {
  local march=$1 cxx=$2
  case "$march" in
    aarch64) echo "neon 128"; return ;;
    x86-64) echo "sse2 128"; return ;;
    x86-64-v2|nehalem|westmere) echo "sse4.2 128"; return ;;
    haswell|x86-64-v3|broadwell|skylake) echo "avx2 256"; return ;;
    skylake-avx512|x86-64-v4|icelake-server|cascadelake) echo "avx512 512"; return ;;
    cooperlake|sapphirerapids) echo "avx512bf16 512"; return ;;
  esac
  local m
  m=$("$cxx" -march="$march" -dM -E -x c++ /dev/null 2>/dev/null) || { echo "unknown 0"; return; }
  has() { grep -q "#define $1 " <<<"$m"; }
  if has __AVX512BF16__ && has __AVX512F__; then echo "avx512bf16 512"
  elif has __AVX512F__; then echo "avx512 512"
  elif has __AVX2__; then echo "avx2 256"
  elif has __AVX__; then echo "avx 256"
  elif has __SSE4_2__; then echo "sse4.2 128"
  elif has __SSE2__; then echo "sse2 128"
  else echo "scalar 32"; fi
}

# value of KEY in a CMake Makefile-generator flags.make
flag_of() { sed -n "s/^$1 = //p" "$2"; }

now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.0f", b - a }'; }
progress() { echo "[$(date +%H:%M:%S)] $*"; }

root=build-isa
mkdir -p "$root"

# Phase one of a target, in the foreground: configure, build, kernel probe. Sets the
# variables phase two reads; writes its part of the report to $logs/report.txt.
build_target() {
  local spec=$1 compiler args cxx t cc_file fm lt link_flags probe_cmd out
  march=${spec%@*}
  compiler=gcc
  [ "$spec" != "$march" ] && compiler=${spec#*@}
  name=$march
  [ "$compiler" != gcc ] && name=$march-$compiler
  dir=$root/$name
  logs=$dir/logs
  fail=""
  runner=()
  kernel="?"
  bits="?"
  auto_kernel="?"
  auto_bits="?"
  auto_bf16=0
  compiler_id="?"
  build_s=0
  [ $clean -eq 1 ] && rm -rf "$dir"
  mkdir -p "$logs"
  rm -f "$logs/report.txt" "$logs/summary.txt"
  exec 3>"$logs/report.txt"
  echo "=== $name ===" >&3
  args=(-G "Unix Makefiles" -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_NATIVE=OFF
        -DBBOXPRED_BUILD_CLI=OFF -DBBOXPRED_BUILD_EXAMPLES=OFF -DBBOXPRED_BUILD_BENCHMARKS=OFF -DBBOXPRED_BUILD_TESTS=ON)
  if [ "$march" = aarch64 ]; then
    ensure_packages g++-aarch64-linux-gnu qemu-user || { fail="cross compiler or qemu-user missing"; return 1; }
    args+=(-DCMAKE_TOOLCHAIN_FILE=cmake/aarch64-linux-gnu.cmake)
    runner=(qemu-aarch64)
    cxx=aarch64-linux-gnu-g++
  else
    case "$compiler" in
      gcc) cxx=g++ ;;
      clang) cxx=clang++ ;;
      *) cxx=$compiler ;;
    esac
    command -v "$cxx" >/dev/null || { fail="$cxx not installed"; return 1; }
    args+=(-DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_CXX_FLAGS="-march=$march")
  fi
  # The environment of the tests: the caller's BBOXPRED_KERNEL never, the x86 -march
  # levels their baseline. x86-64 and aarch64 (no run-time kernels) run automatic.
  test_env=(env -u BBOXPRED_KERNEL)
  tested_as=automatic
  if [ "$march" != aarch64 ] && [ "$march" != x86-64 ]; then
    test_env=(env BBOXPRED_KERNEL=baseline)
    tested_as=BBOXPRED_KERNEL=baseline
  fi
  read -r want_kernel want_bits < <(expected_kernel "$march" "$cxx")

  local t0 t1
  t0=$(now)
  if ! cmake -S . -B "$dir" "${args[@]}" >"$logs/configure.log" 2>&1; then
    tail -20 "$logs/configure.log" >&3
    fail="configure failed ($logs/configure.log)"
    return 1
  fi
  # The tests' BBOXPRED_LIVE_FIXTURE_DIR is $dir/live_fixtures: the shared set, or none.
  if [ $live -eq 1 ]; then
    rm -rf "$dir/live_fixtures" && ln -s ../live_fixtures "$dir/live_fixtures"
  elif [ -L "$dir/live_fixtures" ]; then
    rm "$dir/live_fixtures"
  fi
  cc_file=$(ls "$dir"/CMakeFiles/*/CMakeCXXCompiler.cmake | head -1)
  compiler_id="$(sed -n 's/^set(CMAKE_CXX_COMPILER "\(.*\)")$/\1/p' "$cc_file" | xargs basename)"
  compiler_id="$compiler_id $(sed -n 's/^set(CMAKE_CXX_COMPILER_VERSION "\(.*\)")$/\1/p' "$cc_file")"

  # aarch64 links statically, but test_allocations replaces glibc's malloc and calls
  # __libc_malloc: libc.a defines both in one object, so it cannot link statically. Its
  # object is linked dynamically instead and run with the cross C library (qemu -L).
  local build_targets=()
  dynamic=()
  for t in "${present[@]}"; do
    if [ "$march" = aarch64 ] && [ "$t" = test_allocations ]; then dynamic+=("$t"); else build_targets+=("$t"); fi
  done
  # -k: a test that does not build fails alone, the others still run. The tests are
  # built by one make over CMake's Makefile2, as its `all` does: the top-level Makefile
  # is .NOTPARALLEL, so `cmake --build --target A B C` would build one test executable
  # (a single translation unit) after another, on one core whatever -j says.
  rm -f "${present[@]/#/$dir/tests/}"
  : >"$logs/build.log"
  if [ ${#build_targets[@]} -gt 0 ]; then
    local goals=() build_cmd
    for t in "${build_targets[@]}"; do goals+=("tests/CMakeFiles/$t.dir/all"); done
    if grep -q "^${goals[0]}:" "$dir/CMakeFiles/Makefile2" 2>/dev/null; then
      build_cmd=(make -C "$dir" -f CMakeFiles/Makefile2 -j "$jobs" -k "${goals[@]}")
    else  # another CMake layout: serial, but correct
      build_cmd=(cmake --build "$dir" -j "$jobs" --target "${build_targets[@]}" -- -k)
    fi
    if ! "${build_cmd[@]}" >"$logs/build.log" 2>&1; then
      grep -E "error|Error [0-9]" "$logs/build.log" | head -30 | sed 's/^/  /' >&3
      fail="build failed ($logs/build.log)"
    fi
  fi
  for t in "${dynamic[@]}"; do
    if ! (make -C "$dir/tests" "$t.o" && cd "$dir/tests" &&
          eval "$(sed 's/ -static / /' "CMakeFiles/$t.dir/link.txt")") >>"$logs/build.log" 2>&1; then
      fail="${fail:+$fail; }build of $t failed ($logs/build.log)"
    fi
  done

  # The kernel probe: compiled with the exact flags, defines and includes of test_lstm.
  fm=$dir/tests/CMakeFiles/test_lstm.dir/flags.make
  lt=$dir/tests/CMakeFiles/test_lstm.dir/link.txt
  [ -f "$fm" ] || fm=$(ls "$dir"/tests/CMakeFiles/test_*.dir/flags.make 2>/dev/null | head -1)
  if [ -n "$fm" ] && [ -f "$fm" ]; then
    [ -f "$lt" ] || lt=$(dirname "$fm")/link.txt
    cat >"$dir/kernel_probe.cpp" <<'PROBE'
// Generated by scripts/isa_matrix.sh: prints the kernel these flags compile (the
// baseline), then the one a cell built with Kernel::automatic runs on this CPU.
#include <bboxpred/lstm.hpp>
#include <cstdio>
int main() {
  for (bboxpred::Kernel r : {bboxpred::Kernel::baseline, bboxpred::Kernel::automatic}) {
    try {
      const bboxpred::KernelInfo k = bboxpred::kernelInfo(r);
      std::printf("%s %d %d\n", k.name, k.floatBits, k.bf16Inputs ? 1 : 0);
    } catch (const bboxpred::Error& e) {
      std::printf("? ? 0 %s\n", e.what());
    }
  }
}
PROBE
    link_flags=$(awk '{ for (i = 2; i <= NF; i++) if ($i ~ /^-(static|pthread|march=.*)$/) printf "%s ", $i }' "$lt")
    probe_cmd="$cxx $(flag_of CXX_DEFINES "$fm") $(flag_of CXX_INCLUDES "$fm") $(flag_of CXX_FLAGS "$fm")"
    if (cd "$dir" && eval "$probe_cmd kernel_probe.cpp -o kernel_probe $link_flags") >"$logs/probe.log" 2>&1 &&
       out=$({ cd "$dir" && env -u BBOXPRED_KERNEL "${runner[@]}" ./kernel_probe; } 2>>"$logs/probe.log"); then
      { read -r kernel bits _; read -r auto_kernel auto_bits auto_bf16 _; } <<<"$out"
    else
      sed 's/^/  /' "$logs/probe.log" >&3
    fi
    echo "compiler: $compiler_id, flags: $(flag_of CXX_FLAGS "$fm")" >&3
  fi
  t1=$(now)
  build_s=$(secs "$t0" "$t1")
  # The kernel test_pvlstm must report: the baseline, or the automatic one.
  run_kernel=$kernel
  [ "$tested_as" = automatic ] && run_kernel=$auto_kernel
  echo "kernel: baseline $kernel, $bits-bit float vectors (expected $want_kernel, $want_bits-bit); build ${build_s}s" >&3
  echo "automatic kernel here: $auto_kernel, $auto_bits-bit$([ "$auto_bf16" = 1 ] && echo ", BF16 inputs");" \
       "tests run $([ "$tested_as" = automatic ] && echo "on it" || echo "with $tested_as")" >&3
  if [ "$kernel" != "$want_kernel" ] || [ "$bits" != "$want_bits" ]; then
    fail="${fail:+$fail; }kernel $kernel/$bits, expected $want_kernel/$want_bits"
  fi
}

# One test executable, from tests/ like CTest (the fixtures are read relative to it).
run_test() {
  local t=$1 exe=../$dir/tests/$1 run=("${runner[@]}") s e rc
  case " ${dynamic[*]} " in *" $t "*) run=(qemu-aarch64 -L /usr/aarch64-linux-gnu) ;; esac
  s=$(now)
  (cd tests && timeout "$timeout_s" "${test_env[@]}" "${run[@]}" "$exe") >"$logs/$t.log" 2>&1
  rc=$?
  e=$(now)
  echo "$rc $(secs "$s" "$e")" >"$logs/$t.status"
}

# Phase two: the tests, up to --jobs at once (the longest, test_pvlstm, first), reported
# in order into $logs/report.txt; the target's summary line into $logs/summary.txt.
test_target() {
  local t order=() passed=0 failed=0 failed_names=() rc took line why t1 desc ran
  t1=$(now)
  for t in "${present[@]}"; do [ "$t" = test_pvlstm ] && order=("$t" "${order[@]}") || order+=("$t"); done
  for t in "${order[@]}"; do
    rm -f "$logs/$t.status"
    [ -x "$dir/tests/$t" ] || continue
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n; done
    run_test "$t" &
  done
  wait
  for t in "${present[@]}"; do
    if [ ! -f "$logs/$t.status" ]; then
      failed=$((failed + 1)); failed_names+=("$t")
      printf '  %-18s FAIL  not built\n' "$t" >&3
      continue
    fi
    read -r rc took <"$logs/$t.status"
    line=$(grep -a "^\[doctest\] assertions:" "$logs/$t.log" | tail -1 | sed 's/\[doctest\] //; s/ *| */, /g; s/, *$//')
    if [ "$rc" -eq 0 ]; then
      passed=$((passed + 1))
      printf '  %-18s PASS  %6ss  %s\n' "$t" "$took" "$line" >&3
    else
      failed=$((failed + 1))
      failed_names+=("$t")
      why="exit $rc"
      [ "$rc" -eq 124 ] && why="timed out after ${timeout_s}s"
      printf '  %-18s FAIL  %6ss  %s (%s)\n' "$t" "$took" "$line" "$why" >&3
      # doctest's report of each failing check (file:line, the expression, its values),
      # else the test case that was running when it crashed or timed out.
      awk '/^==========+$/ { if (b ~ /ERROR:|FATAL|signal/) { printf "%s", b; n++ } last = b; b = ""; next }
           !/^\[doctest\]/ { b = b $0 "\n" }
           END { if (b ~ /ERROR:|FATAL|signal/) { printf "%s", b; n++ } if (!n) printf "%s%s", last, b }' \
        "$logs/$t.log" | head -80 | sed 's/^/      /' >&3
    fi
  done
  [ $failed -gt 0 ] && fail="${fail:+$fail; }$failed test(s) failed: ${failed_names[*]}"
  # test_pvlstm prints the kernel its models run ("kernel: avx2 (256-bit)").
  if [ -f "$logs/test_pvlstm.log" ] && [ -f "$logs/test_pvlstm.status" ]; then
    ran=$(sed -n 's/^kernel: \([^ ]*\) .*/\1/p' "$logs/test_pvlstm.log" | head -1)
    printf '  test_pvlstm ran kernel %s (expected %s)\n' "${ran:-?}" "$run_kernel" >&3
    [ "$ran" = "$run_kernel" ] || fail="${fail:+$fail; }test_pvlstm ran kernel ${ran:-?}, expected $run_kernel"
  fi
  desc="$name: kernel $kernel ($bits-bit), automatic $auto_kernel ($auto_bits-bit), tests on $run_kernel"
  desc="$desc ($tested_as), $compiler_id, tests $passed/${#present[@]} passed, build ${build_s}s, run $(secs "$t1" "$(now)")s"
  [ ${#runner[@]} -gt 0 ] && desc="$desc (${runner[0]})"
  if [ -z "$fail" ]; then echo "PASS $desc"; else echo "FAIL $desc: $fail"; fi >"$logs/summary.txt"
  progress "$(cat "$logs/summary.txt")"
}

# Emulated targets first: with --jobs 2 or more their slow tests run in the background
# while the next targets build. Reported in the order given.
given=()
for spec in $targets; do given+=("$spec"); done
schedule=()
for spec in "${given[@]}"; do [ "${spec%@*}" = aarch64 ] && schedule+=("$spec"); done
for spec in "${given[@]}"; do [ "${spec%@*}" = aarch64 ] || schedule+=("$spec"); done

start=$(now)
if [ $live -eq 1 ]; then
  progress "live fixtures: tools/make_fixtures.py --set full --out $root/live_fixtures"
  rm -rf "$root/live_fixtures"
  "$BBOXPRED_PYTHON" tools/make_fixtures.py --set full --out "$root/live_fixtures" >"$root/live_fixtures.log" 2>&1 ||
    { tail -5 "$root/live_fixtures.log"; echo "live fixtures failed ($root/live_fixtures.log)" >&2; exit 1; }
fi
for spec in "${schedule[@]}"; do
  progress "$spec: configure and build (-j $jobs)"
  if ! build_target "$spec"; then
    echo "FAIL $name: $fail" >"$logs/summary.txt"
    progress "$(cat "$logs/summary.txt")"
    exec 3>&-
    continue
  fi
  progress "$name: built in ${build_s}s, kernel $kernel ($bits-bit), automatic $auto_kernel; tests running on $run_kernel"
  if [ "$jobs" -gt 1 ]; then
    test_target 3>>"$logs/report.txt" &
  else
    test_target 3>>"$logs/report.txt"
  fi
  exec 3>&-
done
wait

npass=0
nfail=0
summary=()
for spec in "${given[@]}"; do
  n=${spec%@*}
  [ "$spec" != "$n" ] && n=$n-${spec#*@}
  echo
  cat "$root/$n/logs/report.txt" 2>/dev/null
  s=$(cat "$root/$n/logs/summary.txt" 2>/dev/null || echo "FAIL $n: no result")
  summary+=("$s")
  case "$s" in PASS*) npass=$((npass + 1)) ;; *) nfail=$((nfail + 1)) ;; esac
done
echo
echo "=== summary (${#given[@]} targets, $(secs "$start" "$(now)")s, --jobs $jobs) ==="
printf '%s\n' "${summary[@]}"
echo "$npass passed, $nfail failed"
[ $nfail -eq 0 ]
