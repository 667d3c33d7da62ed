# Sourced by the CLI test scripts: `bin` (the bboxpred program, $1), `here` (the
# repository), `py`, a temporary directory `tmp` removed on exit, ok/bad counters and
# `finish`, which prints the "N passed, M failed" line and fails if any check did.
bin=$(realpath "$1")
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
py=${PYTHON:-/usr/bin/python3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pass=0 fail=0
ok() { pass=$((pass + 1)); echo "ok   $1"; }
bad() { fail=$((fail + 1)); echo "FAIL $1"; }
finish() {
  echo "$pass passed, $fail failed"
  [ "$fail" -eq 0 ]
}
