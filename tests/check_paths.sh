#!/usr/bin/env bash
# Fails when a tracked text file names an absolute path of the machine it was written
# on: anything under the top-level directories work, root, home or mnt, or
# a named file or directory in tmp. Such paths point at data and training runs a reader
# does not have; data and run directories are arguments or environment variables
# (BBOXPRED_DATA, BBOXPRED_SAMPLES, BBOXPRED_RUNS: tools/README.md).
#
# usage: tests/check_paths.sh [--untracked] [REPO]
#   REPO         the repository root (default: the parent of this script's directory)
#   --untracked  also search untracked files that .gitignore does not exclude (new
#                files before their first commit)
#
# Searches the working-tree contents of the files `git ls-files` lists, with git grep;
# binary files are skipped, but the JSON header of every .safetensors file (its
# metadata) is searched. System paths (the ones under usr, etc,
# dev, proc, lib, opt) are not matched. The only allowance under tmp is a mktemp
# template (a name holding XXX) or a name built from a shell variable. Matches inside
# URLs or relative paths (a letter, digit, dot, tilde or slash before the slash) do
# not count. Exit status: 0 clean, 1 machine paths found (listed as file:line: path),
# 2 bad usage or git failure, 77 not a git checkout (CTest: skipped).
set -euo pipefail

untracked=()
root=
for arg in "$@"; do
  case "$arg" in
    --untracked) untracked=(--untracked) ;;
    -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "check_paths.sh: unknown option '$arg' (see --help)" >&2; exit 2 ;;
    *) [ -z "$root" ] || { echo "check_paths.sh: one repository only" >&2; exit 2; }; root=$arg ;;
  esac
done
root=${root:-$(cd "$(dirname "$0")/.." && pwd)}

if ! git -C "$root" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  echo "check_paths.sh: $root is not a git checkout: skipped" >&2
  exit 77
fi

# The character before the path must not continue a word, a URL or a relative path;
# the rest of the path is matched too, to be shown. Written so that this file's own
# text does not match it.
pattern='(^|[^A-Za-z0-9_.~/-])(/(work|root|home|mnt)(/[^][:space:]"'"'"'`<>|;,(){}]*)?([^A-Za-z0-9_-]|$)|/tmp/[A-Za-z0-9_.-]+(/[^][:space:]"'"'"'`<>|;,(){}]*)?)'

search() { git -C "$root" grep --full-name -n -I -o -E "${untracked[@]}" -e "$pattern" -- ':/'; }
set +e
hits=$(search 2>/dev/null)
rc=$?
set -e
if [ $rc -gt 1 ]; then  # 1 is "no match"; show git's own message
  echo "check_paths.sh: git grep failed with status $rc:" >&2
  search >/dev/null || true
  exit 2
fi

# file:line:match -> file:line: path, without the delimiter before the path; mktemp
# templates under tmp are generic.
report=$(printf '%s\n' "$hits" | awk '
  NF == 0 { next }
  {
    i = index($0, ":"); file = substr($0, 1, i - 1); rest = substr($0, i + 1)
    j = index(rest, ":"); line = substr(rest, 1, j - 1); m = substr(rest, j + 1)
    sub(/^[^\/]/, "", m)
    sub(/[^A-Za-z0-9_\/-]$/, "", m)
    if (m ~ /^\/tmp\// && m ~ /XXX/) next
    print file ":" line ": " m
  }')

# Weights files are binary, but their JSON header (the metadata: training commands, data
# paths) is text a reader sees: searched too, as file: metadata: path.
while IFS= read -r -d '' f; do
  [ -f "$root/$f" ] || continue
  n=$(od -An -t u8 -N8 "$root/$f" | tr -d ' ')
  [ -n "$n" ] && [ "$n" -gt 0 ] && [ "$n" -lt 100000000 ] || continue
  found=$(head -c $((8 + n)) "$root/$f" | tail -c "$n" | grep -a -o -E -e "$pattern" |
          sed -E 's/^[^/]//; s/[^A-Za-z0-9_/-]$//' | grep -v '^/tm[p]/.*XXX' || true)
  [ -z "$found" ] || report+=${report:+$'\n'}$(printf '%s\n' "$found" | sed "s|^|$f: metadata: |")
done < <(git -C "$root" ls-files -z "${untracked[@]/--untracked/--others}" -- '*.safetensors')

if [ -n "$report" ]; then
  printf '%s\n' "$report"
  n=$(printf '%s\n' "$report" | wc -l)
  echo "check_paths.sh: $n machine-specific absolute path(s) in the files searched: use a path" \
       "relative to the repository, an argument or BBOXPRED_DATA / BBOXPRED_SAMPLES / BBOXPRED_RUNS" >&2
  exit 1
fi
if [ ${#untracked[@]} -gt 0 ]; then
  files=$(git -C "$root" ls-files --cached --others --exclude-standard | wc -l)
else
  files=$(git -C "$root" ls-files | wc -l)
fi
echo "check_paths.sh: no machine-specific paths in $files files"
