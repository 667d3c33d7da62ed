#!/usr/bin/env bash
# Replays the busiest provided ETH/UCY scene (students001: 49 pedestrians at the median
# frame) through bboxpred::Tracker beside predict() on the same active sets
# (bench/bench_tracker.cpp), and writes the "Streaming" section of docs/benchmarks.md
# between its markers (tools/replay_report.py). scripts/bench.sh runs it last.
# usage: scripts/bench_replay.sh [--build-dir DIR]   (default build-bench)
# Environment: BBOXPRED_DATA (default ../shared/data beside the checkout).
set -euo pipefail
cd "$(dirname "$0")/.."
build=build-bench
[ "${1:-}" = --build-dir ] && build=$2
data=${BBOXPRED_DATA:-../shared/data}
. scripts/python.sh
py=$BBOXPRED_PYTHON
loadavg=$(cut -d' ' -f1-3 /proc/loadavg)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_BENCHMARKS=ON >/dev/null
cmake --build "$build" --target bench_tracker -j "${JOBS:-2}"
out=$build/replay
mkdir -p "$out"
"$py" tools/ethucy_to_detections.py --data-dir "$data/ethucy" --out-dir "$out" --files students001
BBOXPRED_REPLAY_DETECTIONS=$out/ethucy_students001_detections.csv "$build/bench/bench_tracker" \
  --benchmark_out="$out/tracker.json" --benchmark_out_format=json
"$py" tools/replay_report.py "$out/tracker.json" --scene "ETH/UCY students001" --md docs/benchmarks.md \
  --command "scripts/bench_replay.sh" --loadavg "$loadavg"
