#!/usr/bin/env bash
# Peak memory and time of `bboxpred predict` over a large synthetic tracks CSV: the
# streaming check of docs/errors.md. Fails when the peak resident set exceeds the bound.
# usage: scripts/stream_memory.sh BBOXPRED [--weights W] [--tracks N] [--threads K]
#                                 [--max-rss-mb M] [--compare OTHER_BBOXPRED]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "$1")
shift
weights=tests/fixtures/h96_o4p4_attr_last.safetensors tracks=200000 threads=1 max=128 other=""
while [ $# -gt 0 ]; do
  case $1 in
    --weights) weights=$2; shift 2 ;;
    --tracks) tracks=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --max-rss-mb) max=$2; shift 2 ;;
    --compare) other=$(realpath "$2"); shift 2 ;;
    *) echo "stream_memory.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. scripts/python.sh
py=$BBOXPRED_PYTHON
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
observe=$("$py" -c "
import json, struct, sys
f = open(sys.argv[1], 'rb'); n = struct.unpack('<Q', f.read(8))[0]
print(json.loads(f.read(n)).get('__metadata__', {}).get('observe', 4))" "$weights")
"$py" tools/make_tracks.py "$tmp/tracks.csv" --tracks "$tracks" --observe "$observe"
mb=$(( $(stat -c %s "$tmp/tracks.csv") / 1048576 ))
run() {  # run <binary> -> "peak_kB seconds"
  /usr/bin/time -f '%M %e' -o "$tmp/time" "$1" predict --weights "$weights" --input "$tmp/tracks.csv" \
    --output "$tmp/out.csv" --threads "$threads" 2>/dev/null
  cat "$tmp/time"
}
read -r rss secs < <(run "$bin")
echo "predict over $tracks tracks ($mb MB CSV, $(basename "$weights"), $threads thread(s)): peak RSS $((rss / 1024)) MB, $secs s"
if [ -n "$other" ]; then
  mv "$tmp/out.csv" "$tmp/ours.csv"
  read -r orss osecs < <(run "$other")
  same=$(cmp -s "$tmp/ours.csv" "$tmp/out.csv" && echo "identical output" || echo "OUTPUT DIFFERS")
  echo "compared with $other: peak RSS $((orss / 1024)) MB, $osecs s ($same)"
fi
if [ $((rss / 1024)) -gt "$max" ]; then
  echo "FAIL: peak RSS $((rss / 1024)) MB exceeds $max MB" >&2
  exit 1
fi
echo "1 passed, 0 failed"
