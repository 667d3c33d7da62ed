#!/bin/sh
# Trains the leave-one-scene-out folds of one training recipe with
# tools/train.py, one fold after the other, on one thread under nice.
#
#   scripts/loso_train.sh RECIPE [SCENE...]
#
# RECIPE: absolute          the public code's input frame, no augmentation (option A)
#         last_observed     --input-frame last_observed (option B)
#         last_observed_aug --input-frame last_observed --augment --augment-reflect
#                           (whole-track rotation up to 180 degrees and mirroring; option C)
#         absolute_aug      --augment --augment-reflect in the absolute frame (option D:
#                           rotation, mirroring and the default +-2 m shift of whole tracks)
#         last_observed_aug_patient  option C with --early-stop 15 (train.py's default
#                           patience) and a 20-minute budget per fold (option E)
#         last_observed_aug_scale  option E plus --augment-scale $AUG_SCALE (default 0.2):
#                           each track's ground displacements and box sizes scaled by a
#                           factor uniform in [0.8, 1.2], with E's rotation up to 180
#                           degrees and mirroring, --early-stop 15 and 20 minutes per
#                           fold unless $MAX_MINUTES says otherwise (option F)
#         last_observed_aug_scale_wide  option F with --augment-scale 0.5 (factors in
#                           [0.5, 1.5]; option G)
# SCENE:  eth hotel univ zara1 (default: all four provided scenes, univ last as it is
#         the smallest training set), each the test scene of its fold.
#
# Reads $BBOXPRED_SAMPLES/ethucy/ethucy_loso_<scene>_{train,val,test}_8_12.csv
# (tools/ethucy_to_csv.py --protocol loso) and writes the run directory and weights file
# $BBOXPRED_RUNS/loso_<recipe>_<scene>_h<H>{/,.safetensors}. Fold recipe (the network as
# the paper defines it, at a smaller width to fit two cores): H = $HIDDEN (default 128),
# selected on val ADE, --early-stop $EARLY_STOP (default 4), --max-minutes $MAX_MINUTES
# (default 8) per fold. Add --resume through $RESUME=1 to continue runs. Each run's
# output goes to its run directory's log.jsonl (and this script's stdout).
set -eu
cd "$(dirname "$0")/.."
. scripts/python.sh
case "${1:-}" in -h|--help) sed -n '2,31p' "$0"; exit 0 ;; "") sed -n '2,31p' "$0" >&2; exit 2 ;; esac
RECIPE=$1
shift
[ $# -gt 0 ] || set -- eth hotel zara1 univ
SAMPLES=${BBOXPRED_SAMPLES:-out/samples}
RUNS=${BBOXPRED_RUNS:-out/runs}
GIVEN_MAX_MINUTES=${MAX_MINUTES:-}
HIDDEN=${HIDDEN:-128} EARLY_STOP=${EARLY_STOP:-4} MAX_MINUTES=${MAX_MINUTES:-8}
# Seeds: the relative-frame recipes use seed 1 at H = 128 because with seed 0 the
# attribute head's ReLU before the softmax started dead for the 'moving' class in that
# frame (its logits barely vary between tracks at initialisation), so the head died in
# the first batches and the encoders trained on the velocity loss alone. Seed 1 is the
# first seed whose 'moving' unit starts alive; this was checked at initialisation only,
# never on a result. The shipped H = 512 model's seed 0 starts with that unit alive.
case "$RECIPE" in
  absolute) FLAGS= SEED=${SEED:-0} ;;
  last_observed) FLAGS="--input-frame last_observed" SEED=${SEED:-1} ;;
  last_observed_aug) FLAGS="--input-frame last_observed --augment --augment-reflect" SEED=${SEED:-1} ;;
  absolute_aug) FLAGS="--augment --augment-reflect" SEED=${SEED:-0} ;;
  last_observed_aug_patient) FLAGS="--input-frame last_observed --augment --augment-reflect" SEED=${SEED:-1}
    EARLY_STOP=15 MAX_MINUTES=20 ;;
  last_observed_aug_scale) FLAGS="--input-frame last_observed --augment --augment-reflect --augment-scale ${AUG_SCALE:-0.2}"
    SEED=${SEED:-1} EARLY_STOP=15 MAX_MINUTES=${GIVEN_MAX_MINUTES:-20} ;;
  last_observed_aug_scale_wide) FLAGS="--input-frame last_observed --augment --augment-reflect --augment-scale 0.5"
    SEED=${SEED:-1} EARLY_STOP=15 MAX_MINUTES=${GIVEN_MAX_MINUTES:-20} ;;
  *) echo "loso_train.sh: unknown recipe '$RECIPE'" >&2; exit 2 ;;
esac
export LD_LIBRARY_PATH=${LD_LIBRARY_PATH:-/usr/lib/x86_64-linux-gnu/openblas-pthread} OPENBLAS_NUM_THREADS=1
for scene in "$@"; do
  d=$SAMPLES/ethucy/ethucy_loso_${scene}
  name=loso_${RECIPE}_${scene}_h${HIDDEN}
  # shellcheck disable=SC2086
  nice -n 10 "$BBOXPRED_PYTHON" tools/train.py --train "${d}_train_8_12.csv" --val "${d}_val_8_12.csv" \
    --test "${d}_test_8_12.csv" --observe 8 --predict 12 --fps 2.5 --attribute --monitor ade \
    --hidden-size "$HIDDEN" --early-stop "$EARLY_STOP" --max-minutes "$MAX_MINUTES" --threads 1 --seed "$SEED" $FLAGS \
    ${RESUME:+--resume} --out "$RUNS/$name.safetensors" --run-dir "$RUNS/$name"
done
