#!/usr/bin/env bash
# Draws each shipped model on a few pedestrians of its test set with `bboxpred plot`,
# into docs/plots/<weights name>.svg (shown in docs/cli.md and docs/results.md). The rows are
# chosen from the data, not by hand: the largest group of test rows that share a scene
# and a first frame (pedestrians seen at the same time), up to 5 of them; for the JAAD
# model (2D, drawn in the image plane) a crossing and two not-crossing pedestrians apart.
#
#   scripts/plots.sh [--bboxpred BIN]
#
# BIN defaults to build/cli/bboxpred. The test sets are made as in tools/README.md
# (scripts/results.sh says how when one is missing), under $BBOXPRED_SAMPLES
# (default out/samples): ethucy/, synth/ and jaad/ (jaad_val_16_16_16.csv).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python.sh
bin=build/cli/bboxpred
while [ $# -gt 0 ]; do
  case "$1" in
    --bboxpred) bin=${2:?--bboxpred needs a program}; shift ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "plots.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
samples=${BBOXPRED_SAMPLES:-out/samples}
[ -x "$bin" ] || { echo "plots.sh: no $bin; build it with cmake --build build --target bboxpred" >&2; exit 1; }
mkdir -p docs/plots

# rows CSV: the chosen rows as a --rows list.
rows() {
  "$BBOXPRED_PYTHON" - "$1" <<'PY'
import ast, csv, sys
from collections import defaultdict
groups = defaultdict(list)
with open(sys.argv[1], newline="") as f:
    for i, r in enumerate(csv.DictReader(f)):
        groups[(r["scene"], ast.literal_eval(r["frame"])[0])].append(i)
best = max(groups.values(), key=lambda g: (len(g), -g[0]))
print(",".join(str(i) for i in best[:5]))
PY
}

# rows_jaad CSV: in file order, the first crossing pedestrian (label 1), then the first
# two not-crossing ones (label 0) whose tracks (every box, observed and future) keep
# 100 px of x clear of those already taken, as a --rows list.
rows_jaad() {
  "$BBOXPRED_PYTHON" - "$1" <<'PY'
import ast, csv, sys
with open(sys.argv[1], newline="") as f:
    rows = list(csv.DictReader(f))
def span(r):
    boxes = ast.literal_eval(r["bounding_box"]) + ast.literal_eval(r["future_bounding_box"])
    return min(x - w / 2 for x, _, w, _ in boxes), max(x + w / 2 for x, _, w, _ in boxes)
taken = {}
for label in (1.0, 0.0, 0.0):
    for i, r in enumerate(rows):
        lo, hi = span(r)
        if float(r["label"]) == label and i not in taken and \
                all(lo > h + 100 or hi < l - 100 for l, h in taken.values()):
            taken[i] = (lo, hi)
            break
print(",".join(str(i) for i in sorted(taken)))
PY
}

plot() {  # plot WEIGHTS TEST_CSV [ROWS_FUNCTION [OPTIONS...]]: docs/plots/<weights name>.svg
  local weights=$1 test=$2 pick=${3:-rows}
  shift $(( $# < 3 ? $# : 3 ))
  if [ ! -f "$test" ]; then
    echo "plots.sh: $test not found: make the test sets as in tools/README.md" >&2
    exit 1
  fi
  local r name
  r=$("$pick" "$test")
  name=$(basename "$weights" .safetensors)
  "$bin" plot --input "$test" --weights "$weights" --rows "$r" "$@" --output "docs/plots/$name.svg"
}

# The shipped ETH/UCY model has seen every scene (leave one scene out chose its recipe):
# a drawing of it on these tracks would be in-sample, so its temporal-split predecessor
# is drawn on its own test set.
plot weights/previous/pvlstm_ethucy_8x12_temporal.safetensors "$samples/ethucy/ethucy_test_8_12.csv"
plot weights/pvlstm_synthetic_jta_15x15.safetensors "$samples/synth/synth_jta_test_15_15_5.csv"
plot weights/pvlstm_synthetic_jta_15x60.safetensors "$samples/synth/synth_jta_test_15_60_10.csv"

# JAAD has a train and a validation split only (tools/jaad_to_csv.py, the public code's);
# the shipped model's epoch was chosen on the validation loss, its weights never trained
# on these rows. Drawn in the image plane, 1400 px wide so that the 1920 x 1080 frame
# leaves the pedestrians readable.
jaad_val="$samples/jaad/jaad_val_16_16_16.csv"
if [ ! -f "$jaad_val" ]; then
  echo "plots.sh: $jaad_val not found: make it with" >&2
  echo "  $BBOXPRED_PYTHON tools/jaad_to_csv.py --data-dir \"\$BBOXPRED_DATA/jaad\" --out-dir \"$samples/jaad\" --input 16 --output 16 --stride 16" >&2
  echo "(tools/README.md, section JAAD; the data directory holds jaad_annotations.tar.xz)" >&2
  exit 1
fi
plot weights/pvlstm_jaad_16x16.safetensors "$jaad_val" rows_jaad --width 1400
