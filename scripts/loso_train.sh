#!/bin/sh
# Trains the leave-one-scene-out folds of one training recipe with tools/train.py, one
# fold after the other, on one thread under nice.
#
#   scripts/loso_train.sh RECIPE [SCENE...]
#
# RECIPE: absolute (option A: the public code's input frame, no augmentation),
#   last_observed (B: --input-frame last_observed), last_observed_aug (C: B with
#   --augment --augment-reflect, whole-track rotation up to 180 degrees and mirroring),
#   absolute_aug (D: that augmentation, with the default +-2 m shift, in the absolute
#   frame), last_observed_aug_patient (E: C with --early-stop 15, train.py's default, and
#   20 minutes per fold), last_observed_aug_scale (F: E with --augment-scale $AUG_SCALE,
#   default 0.2, and $MAX_MINUTES if given), last_observed_aug_scale_wide (G: F at 0.5).
# SCENE: eth hotel univ zara1 (default: all four, univ last as the smallest training
#   set), each the test scene of its fold.
#
# Reads $BBOXPRED_SAMPLES/ethucy/ethucy_loso_<scene>_{train,val,test}_8_12.csv
# (tools/ethucy_to_csv.py --protocol loso) and writes the run directory and weights file
# $BBOXPRED_RUNS/loso_<recipe>_<scene>_h<H>{/,.safetensors}. Fold recipe (the paper's
# network at a width that fits two cores): H = $HIDDEN (default 128), selected on val
# ADE, --early-stop $EARLY_STOP (default 4), --max-minutes $MAX_MINUTES (default 8) per
# fold; $RESUME=1 adds --resume.
set -eu
cd "$(dirname "$0")/.."
. scripts/python.sh
case "${1:-}" in -h|--help) sed -n '2,22p' "$0"; exit 0 ;; "") sed -n '2,22p' "$0" >&2; exit 2 ;; esac
RECIPE=$1
shift
[ $# -gt 0 ] || set -- eth hotel zara1 univ
SAMPLES=${BBOXPRED_SAMPLES:-out/samples}
RUNS=${BBOXPRED_RUNS:-out/runs}
GIVEN_MAX_MINUTES=${MAX_MINUTES:-}
HIDDEN=${HIDDEN:-128} EARLY_STOP=${EARLY_STOP:-4} MAX_MINUTES=${MAX_MINUTES:-8}
# Seeds: the relative-frame recipes use seed 1 at H = 128 because with seed 0 the
# attribute head's ReLU before the softmax started dead for the 'moving' class in that
# frame, so the encoders trained on the velocity loss alone. Seed 1 is the first whose
# 'moving' unit starts alive (checked at initialisation only, never on a result).
LAST="--input-frame last_observed" AUG="--augment --augment-reflect"
case "$RECIPE" in
  absolute) FLAGS= SEED=${SEED:-0} ;;
  absolute_aug) FLAGS=$AUG SEED=${SEED:-0} ;;
  last_observed) FLAGS=$LAST SEED=${SEED:-1} ;;
  last_observed_aug) FLAGS="$LAST $AUG" SEED=${SEED:-1} ;;
  last_observed_aug_patient) FLAGS="$LAST $AUG" SEED=${SEED:-1} EARLY_STOP=15 MAX_MINUTES=20 ;;
  last_observed_aug_scale) FLAGS="$LAST $AUG --augment-scale ${AUG_SCALE:-0.2}" SEED=${SEED:-1} EARLY_STOP=15
    MAX_MINUTES=${GIVEN_MAX_MINUTES:-20} ;;
  last_observed_aug_scale_wide) FLAGS="$LAST $AUG --augment-scale 0.5" SEED=${SEED:-1} EARLY_STOP=15
    MAX_MINUTES=${GIVEN_MAX_MINUTES:-20} ;;
  *) echo "loso_train.sh: unknown recipe '$RECIPE'" >&2; exit 2 ;;
esac
export LD_LIBRARY_PATH=${LD_LIBRARY_PATH:-/usr/lib/x86_64-linux-gnu/openblas-pthread} OPENBLAS_NUM_THREADS=1
for scene in "$@"; do
  d=$SAMPLES/ethucy/ethucy_loso_${scene}
  name=loso_${RECIPE}_${scene}_h${HIDDEN}
  # shellcheck disable=SC2086
  nice -n 10 "$BBOXPRED_PYTHON" tools/train.py --train "${d}_train_8_12.csv" --val "${d}_val_8_12.csv" \
    --test "${d}_test_8_12.csv" --observe 8 --predict 12 --fps 2.5 --attribute --monitor ade \
    --hidden-size "$HIDDEN" --early-stop "$EARLY_STOP" --max-minutes "$MAX_MINUTES" --threads 1 \
    --seed "$SEED" $FLAGS ${RESUME:+--resume} --out "$RUNS/$name.safetensors" --run-dir "$RUNS/$name"
done
