#!/usr/bin/env bash
# Draws each shipped model on a few pedestrians of its test set with `bboxpred plot`, into
# docs/plots/<weights name>.svg: the largest group of test rows sharing a scene and a first
# frame (seen at the same time), up to 5; for the JAAD model (2D, the image plane) a
# crossing and two not-crossing pedestrians apart. The test sets are made as in
# tools/README.md, under $BBOXPRED_SAMPLES (default out/samples).
#   scripts/plots.sh [--bboxpred BIN]   (default build/cli/bboxpred)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python.sh
bin=build/cli/bboxpred
while [ $# -gt 0 ]; do
  case "$1" in
    --bboxpred) bin=${2:?--bboxpred needs a program}; shift ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "plots.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
samples=${BBOXPRED_SAMPLES:-out/samples}
fail() { echo "plots.sh: $*" >&2; exit 1; }
[ -x "$bin" ] || fail "no $bin; build it with cmake --build build --target bboxpred"
mkdir -p docs/plots

# plot WEIGHTS TEST_CSV group|jaad [OPTIONS...]: docs/plots/<weights name>.svg.
plot() {
  local weights=$1 test=$2 pick=$3 rows
  shift 3
  [ -f "$test" ] || fail "$test not found: make the test sets as in tools/README.md"
  rows=$("$BBOXPRED_PYTHON" - "$test" "$pick" <<'PY'
import ast, csv, sys
from collections import defaultdict
with open(sys.argv[1], newline="") as f:
    rows = list(csv.DictReader(f))
if sys.argv[2] == "group":
    groups = defaultdict(list)
    for i, r in enumerate(rows):
        groups[(r["scene"], ast.literal_eval(r["frame"])[0])].append(i)
    print(",".join(str(i) for i in max(groups.values(), key=lambda g: (len(g), -g[0]))[:5]))
    sys.exit()
# jaad: in file order, the first crossing pedestrian (label 1), then the first two not-crossing
# ones (label 0) whose tracks (every box, observed and future) keep 100 px of x clear of the others.
taken = {}
for label in (1.0, 0.0, 0.0):
    for i, r in enumerate(rows):
        boxes = ast.literal_eval(r["bounding_box"]) + ast.literal_eval(r["future_bounding_box"])
        lo, hi = min(x - w / 2 for x, _, w, _ in boxes), max(x + w / 2 for x, _, w, _ in boxes)
        if float(r["label"]) == label and i not in taken and \
                all(lo > h + 100 or hi < l - 100 for l, h in taken.values()):
            taken[i] = (lo, hi)
            break
print(",".join(str(i) for i in sorted(taken)))
PY
)
  "$bin" plot --input "$test" --weights "$weights" --rows "$rows" "$@" \
    --output "docs/plots/$(basename "$weights" .safetensors).svg"
}

# The shipped ETH/UCY model has seen every scene (leave one scene out chose its recipe):
# a drawing of it on these tracks would be in-sample, so its temporal-split predecessor
# is drawn on its own test set.
plot weights/previous/pvlstm_ethucy_8x12_temporal.safetensors "$samples/ethucy/ethucy_test_8_12.csv" group
plot weights/pvlstm_synthetic_jta_15x15.safetensors "$samples/synth/synth_jta_test_15_15_5.csv" group
plot weights/pvlstm_synthetic_jta_15x60.safetensors "$samples/synth/synth_jta_test_15_60_10.csv" group
# JAAD has a train and a validation split only (tools/jaad_to_csv.py, the public code's);
# the shipped model's epoch was chosen on the validation loss, its weights never trained
# on these rows. Drawn in the image plane, 1400 px wide so that the 1920 x 1080 frame
# leaves the pedestrians readable.
plot weights/pvlstm_jaad_16x16.safetensors "$samples/jaad/jaad_val_16_16_16.csv" jaad --width 1400
