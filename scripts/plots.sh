#!/usr/bin/env bash
# Draws each shipped model on a few pedestrians of its test set with `bboxpred plot`,
# into docs/plots/<weights name>.svg (shown in the README and docs/results.md). The rows are
# chosen from the data, not by hand: the largest group of test rows that share a scene
# and a first frame (pedestrians seen at the same time), up to 5 of them.
#
#   scripts/plots.sh [--bboxpred BIN]
#
# BIN defaults to build/cli/bboxpred. The test sets are made as in tools/README.md
# (scripts/results.sh says how when one is missing), under $BBOXPRED_SAMPLES
# (default out/samples).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/cli/bboxpred
while [ $# -gt 0 ]; do
  case "$1" in
    --bboxpred) bin=${2:?--bboxpred needs a program}; shift ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "plots.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
samples=${BBOXPRED_SAMPLES:-out/samples}
[ -x "$bin" ] || { echo "plots.sh: no $bin; build it with cmake --build build --target bboxpred" >&2; exit 1; }
mkdir -p docs/plots

# rows CSV: the chosen rows as a --rows list.
rows() {
  /usr/bin/python3 - "$1" <<'PY'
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

plot() {  # plot WEIGHTS TEST_CSV: docs/plots/<weights name>.svg
  local weights=$1 test=$2
  if [ ! -f "$test" ]; then
    echo "plots.sh: $test not found: make the test sets as in tools/README.md" >&2
    exit 1
  fi
  local r name
  r=$(rows "$test")
  name=$(basename "$weights" .safetensors)
  "$bin" plot --input "$test" --weights "$weights" --rows "$r" --output "docs/plots/$name.svg"
}

# The shipped ETH/UCY model has seen every scene (leave one scene out chose its recipe):
# a drawing of it on these tracks would be in-sample, so its temporal-split predecessor
# is drawn on its own test set.
plot weights/previous/pvlstm_ethucy_8x12_temporal.safetensors "$samples/ethucy/ethucy_test_8_12.csv"
plot weights/pvlstm_synthetic_jta_15x15.safetensors "$samples/synth/synth_jta_test_15_15_5.csv"
plot weights/pvlstm_synthetic_jta_15x60.safetensors "$samples/synth/synth_jta_test_15_60_10.csv"
