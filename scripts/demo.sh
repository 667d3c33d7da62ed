#!/usr/bin/env bash
# The main job of bboxpred, end to end on a fresh Debian 12 machine: installs what is
# missing, builds the command line, predicts synthetic JTA-like tracks with the shipped
# weights, prints a few predictions and the metrics beside the Zero-Vel and
# constant-velocity baselines, draws three (build/demo_plot.svg) and times the model.
# usage: scripts/demo.sh [weights.safetensors]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/deps.sh
ensure_deps
. scripts/python.sh
py=$BBOXPRED_PYTHON

cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DBBOXPRED_BUILD_CLI=ON >/dev/null
cmake --build build -j "$(nproc)" --target bboxpred
bin=build/cli/bboxpred
weights=${1:-weights/pvlstm_synthetic_jta_15x15.safetensors}

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" tools/synth_jta.py --out-dir "$work" --observe 15 --predict 15 --stride 15 --seed 7 \
    --scenes 1 1 2 --peds-per-scene 6 >/dev/null
tracks=$work/synth_jta_test_15_15_15.csv
n=$(($(wc -l < "$tracks") - 1))
rows="0,$((n / 3)),$((2 * n / 3))"  # different pedestrians

echo "== predict: $weights on $n synthetic tracks (30 fps, observe 0.5 s, predict 0.5 s)"
"$bin" predict --weights "$weights" --input "$tracks" --output "$work/predicted.csv"
"$py" - "$tracks" "$work/predicted.csv" "$rows" <<'PY'
import ast, csv, sys
obs = list(csv.DictReader(open(sys.argv[1], newline="")))
pred = list(csv.DictReader(open(sys.argv[2], newline="")))
names = ("standing", "moving", "sitting_lying_down")
for o, p in ((obs[i], pred[i]) for i in map(int, sys.argv[3].split(","))):
    last = ast.literal_eval(o["bounding_box"])[-1]
    fut = ast.literal_eval(p["predicted_bounding_box"])
    true = ast.literal_eval(o["future_bounding_box"])
    k = min(len(fut), len(true))
    print(f"pedestrian {o['ID']}: last observed box (x, y, z, w, h, d) = {[round(v, 3) for v in last]}")
    print(f"  predicted, +{k / 30:.2f} s: {[round(v, 3) for v in fut[k - 1]]}")
    print(f"  true,      +{k / 30:.2f} s: {[round(v, 3) for v in true[k - 1]]}")
    if "predicted_attribute" in p:
        a = ast.literal_eval(p["predicted_attribute"])[k - 1]
        truth = ast.literal_eval(o["future_attribute"])[k - 1]
        print(f"  attribute: {names[a.index(max(a))]} (p = {max(a):.2f}), true: {truth}")
PY

echo "== evaluate (metres; IoU of 3D boxes)"
"$bin" evaluate --input "$tracks" --weights "$weights" --attribute-target future
"$bin" evaluate --input "$tracks" --baseline zero-velocity
"$bin" evaluate --input "$tracks" --baseline constant-velocity

echo "== plot: three pedestrians seen from above -> build/demo_plot.svg (open it in a browser)"
"$bin" plot --input "$tracks" --weights "$weights" --rows "$rows" --output build/demo_plot.svg

echo "== latency on this machine"
"$bin" bench --weights "$weights" --batch 1 --seconds 1
"$bin" bench --weights "$weights" --batch 64 --seconds 1 | tail -n 1
