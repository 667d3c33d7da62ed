#!/usr/bin/env bash
# Peak memory of `bboxpred replay` over a long synthetic stream with track churn: the
# streaming check of docs/streaming.md. Fails when the peak resident set exceeds the bound.
# usage: scripts/replay_memory.sh BBOXPRED [--rows N] [--max-rss-mb M]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "$1")
shift
rows=1000000 max=64
while [ $# -gt 0 ]; do
  case $1 in
    --rows) rows=$2; shift 2 ;;
    --max-rss-mb) max=$2; shift 2 ;;
    *) echo "replay_memory.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. scripts/python.sh
py=$BBOXPRED_PYTHON
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# 40 pedestrians in view at 10 Hz, each for 6 to 30 frames, then a new id: every id is
# new once, so the tracker evicts all the time and the id map must not grow.
"$py" - "$tmp/det.csv" "$rows" <<'PY'
import random, sys
path, rows = sys.argv[1], int(sys.argv[2])
rng = random.Random(1)
live = {}
next_id = written = frame = 0
with open(path, "w") as f:
    f.write("timestamp,id,x,y,z,w,h,d\n")
    while written < rows:
        while len(live) < 40:
            live[f"ped-{next_id}"] = [rng.randint(6, 30), rng.uniform(-5, 5), rng.uniform(5, 20)]
            next_id += 1
        for pid in list(live):
            left, x, z = live[pid]
            f.write(f"{frame / 10:.1f},{pid},{x + 0.1 * (30 - left):.3f},1.0,{z:.3f},0.6,1.7,0.7\n")
            written += 1
            live[pid][0] -= 1
            if live[pid][0] == 0:
                del live[pid]
        frame += 1
print(f"{written} rows, {frame} frames, {next_id} ids", file=sys.stderr)
PY
/usr/bin/time -f '%M %e' -o "$tmp/time" "$bin" replay --weights tests/fixtures/h96_o4p4_attr_last.safetensors \
  --detections "$tmp/det.csv" --output "$tmp/out.csv" --fps 10 2>/dev/null
read -r rss secs < "$tmp/time"
echo "replay over $rows rows with churn: peak RSS $((rss / 1024)) MB, $secs s"
if [ $((rss / 1024)) -gt "$max" ]; then
  echo "FAIL: peak RSS $((rss / 1024)) MB exceeds $max MB" >&2
  exit 1
fi
echo "1 passed, 0 failed"
