#!/usr/bin/env bash
# The main job of bboxpred, end to end on a fresh Debian 12 machine: installs what is
# missing, builds the command line, makes sample pedestrian tracks with the synthetic
# JTA-like generator, predicts their future 3D boxes with the shipped weights, and
# prints a few predictions, the metrics against the true future (beside the Zero-Vel
# and constant-velocity baselines), draws three of them (build/demo_plot.svg) and
# prints the per-pedestrian latency.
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
if [ ! -f "$weights" ]; then
  # Before trained weights exist: random weights from the fixture exporter, UNTRAINED.
  weights=build/demo_untrained_h512.safetensors
  if [ ! -f "$weights" ]; then
    PYTHONPATH=tools "$py" -c "import sys, torch; from pvlstm_torch import PVLSTM; torch.manual_seed(0);
torch.save(PVLSTM(512).state_dict(), sys.argv[1])" build/demo_untrained.pkl
    "$py" tools/export_weights.py build/demo_untrained.pkl --task 3D_bounding_box-attribute --observe 15 \
        --predict 15 --fps 30 --training "UNTRAINED: random initialisation, a demo placeholder" -o "$weights" >/dev/null
  fi
  echo "NOTE: no trained weights found; using UNTRAINED random weights ($weights)"
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" tools/synth_jta.py --out-dir "$work" --observe 15 --predict 15 --stride 15 --seed 7 \
    --scenes 1 1 2 --peds-per-scene 6 >/dev/null
tracks=$work/synth_jta_test_15_15_15.csv

echo "== predict: $weights on $(($(wc -l < "$tracks") - 1)) synthetic tracks (30 fps, observe 0.5 s, predict 0.5 s)"
"$bin" predict --weights "$weights" --input "$tracks" --output "$work/predicted.csv"
"$py" - "$tracks" "$work/predicted.csv" <<'PY'
import ast, csv, sys
obs = list(csv.DictReader(open(sys.argv[1], newline="")))
pred = list(csv.DictReader(open(sys.argv[2], newline="")))
names = ("standing", "moving", "sitting_lying_down")
rows = list(zip(obs, pred))
for o, p in (rows[0], rows[len(rows) // 3], rows[2 * len(rows) // 3]):  # different pedestrians
    last = ast.literal_eval(o["bounding_box"])[-1]
    fut = ast.literal_eval(p["predicted_bounding_box"])
    true = ast.literal_eval(o["future_bounding_box"])
    k = min(len(fut), len(true))
    print(f"pedestrian {o['ID']}: last observed box (x, y, z, w, h, d) = {[round(v, 3) for v in last]}")
    print(f"  predicted, +{k / 30:.2f} s: {[round(v, 3) for v in fut[k - 1]]}")
    print(f"  true,      +{k / 30:.2f} s: {[round(v, 3) for v in true[k - 1]]}")
    if "predicted_attribute" in p:
        a = ast.literal_eval(p["predicted_attribute"])[k - 1]
        truth = ast.literal_eval(o["future_attribute"])[k - 1] if "future_attribute" in o else "?"
        print(f"  attribute: {names[a.index(max(a))]} (p = {max(a):.2f}), true: {truth}")
PY

echo "== evaluate (metres; IoU of 3D boxes)"
"$bin" evaluate --input "$tracks" --weights "$weights" --attribute-target future
"$bin" evaluate --input "$tracks" --baseline zero-velocity
"$bin" evaluate --input "$tracks" --baseline constant-velocity

echo "== plot: three pedestrians seen from above -> build/demo_plot.svg (open it in a browser)"
"$bin" plot --input "$tracks" --weights "$weights" --rows 0,$(( ($(wc -l < "$tracks") - 1) / 3 )),$(( 2 * ($(wc -l < "$tracks") - 1) / 3 )) \
    --output build/demo_plot.svg

echo "== latency on this machine"
"$bin" bench --weights "$weights" --batch 1 --seconds 1
"$bin" bench --weights "$weights" --batch 64 --seconds 1 | tail -n 1
