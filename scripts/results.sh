#!/bin/sh
# Evaluates Zero-Vel, constant velocity, P-LSTM and PV-LSTM on the test sets with
# `bboxpred evaluate --json --per-step` and writes docs/results.md and its plots through
# tools/results_report.py: the ETH/UCY leave-one-scene-out folds (the baselines and the fold
# models of scripts/loso_train.sh on each fold's test scene), the ETH/UCY temporal split, the
# synthetic JTA-like sets, JAAD (the 2D task: its validation videos, pooled and with
# --batch-mean 100, the public test.py's mean of per-batch means) and the shipped models'
# calibrated uncertainty, whose one-line verdicts also go to the Results block of the
# uncertainty.md beside --md (docs/).
#
#   scripts/results.sh [options]
#
#   --samples DIR        the sample CSVs: DIR/ethucy (tools/ethucy_to_csv.py, temporal and
#                        --protocol loso), DIR/synth (tools/synth_jta.py), DIR/jaad
#                        (tools/jaad_to_csv.py); default $BBOXPRED_SAMPLES, else out/samples
#   --runs DIR           tools/train.py's outputs for the weights not shipped in weights/;
#                        default $BBOXPRED_RUNS, else out/runs
#   --loso-hidden "H.."  the fold models' widths, <runs>/loso_<recipe>_<scene>_h<H>.safetensors
#                        (default "128 512": rows at a further width where its files exist)
#   --loso-only          evaluate the folds alone and replace only their sections of --md
#                        (a run with fold models of F or G only keeps the comparison block)
#   --jaad-only          likewise for the JAAD section alone
#   --uncertainty-only   likewise for the uncertainty section alone (the shipped PV-LSTM files)
#   --bboxpred BIN       default build/cli/bboxpred (not rebuilt here)
#   --module DIR         the bboxpred Python module's directory, for tools/calibrate_uncertainty.py
#                        (σ on an unseen scene); default build-python/python, rows left out without it
#   --out-dir DIR        evaluate's JSON outputs, default build/results
#   --md FILE            default docs/results.md (plots go beside it)
#
# The weights files are named below. A missing shipped or P-LSTM file gives a "not trained
# yet" row, a missing ablation, second JAAD recipe or fold model no row; the 15 x 60 set is
# left out without its PV-LSTM. Every other <runs>/pvlstm_jaad_16x16_*.safetensors adds a row to
# the JAAD intention table (recipes and seeds tried).
# The report shows paths under the roots as $BBOXPRED_SAMPLES/... and $BBOXPRED_RUNS/...
#
# Environment: PYTHON or BBOXPRED_PYTHON (scripts/python.sh); BBOXPRED_SAMPLES, BBOXPRED_RUNS
# (above); BBOXPRED_DATA, the raw datasets (ethucy/, jaad/), only quoted in the commands that
# make missing test data.
set -eu

cd "$(dirname "$0")/.."
COMMAND="scripts/results.sh${*:+ $*}"
SAMPLES=${BBOXPRED_SAMPLES:-out/samples}
RUNS=${BBOXPRED_RUNS:-out/runs}
LOSO_HIDDEN="128 512" ONLY=
BBOXPRED=build/cli/bboxpred MODULE=build-python/python
OUT=build/results
MD=docs/results.md
while [ $# -gt 0 ]; do
  case "$1" in
    --samples) SAMPLES=${2:?$1 needs a directory} ;;
    --runs) RUNS=${2:?$1 needs a directory} ;;
    --loso-hidden) LOSO_HIDDEN=${2:?$1 needs a number} ;;
    --loso-only|--jaad-only|--uncertainty-only)
      mode=${1#--}
      if [ -n "$ONLY" ] && [ "$ONLY" != "${mode%-only}" ]; then
        echo "results.sh: --loso-only, --jaad-only and --uncertainty-only each regenerate one section;" \
          "run them one after the other" >&2
        exit 2
      fi
      ONLY=${mode%-only}
      shift
      continue ;;
    --bboxpred) BBOXPRED=${2:?$1 needs a file} ;;
    --module) MODULE=${2:?$1 needs a directory} ;;
    --out-dir) OUT=${2:?$1 needs a directory} ;;
    --md) MD=${2:?$1 needs a file} ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "results.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift 2
done
ETHUCY_TEST=$SAMPLES/ethucy/ethucy_test_8_12.csv
LOSO_DIR=$SAMPLES/ethucy
SYNTH15_TEST=$SAMPLES/synth/synth_jta_test_15_15_5.csv
SYNTH60_TEST=$SAMPLES/synth/synth_jta_test_15_60_10.csv
JAAD_VAL=$SAMPLES/jaad/jaad_val_16_16_16.csv
# The shipped files; the ETH/UCY one judged by the folds, the one shipped before the
# leave-one-scene-out protocol (trained on the temporal split) scored on that split.
SHIPPED_ETHUCY=weights/pvlstm_ethucy_8x12.safetensors
PVLSTM_ETHUCY=weights/previous/pvlstm_ethucy_8x12_temporal.safetensors
PVLSTM_SYNTH15=weights/pvlstm_synthetic_jta_15x15.safetensors
PVLSTM_SYNTH60=weights/pvlstm_synthetic_jta_15x60.safetensors
PVLSTM_JAAD=weights/pvlstm_jaad_16x16.safetensors
# The second JAAD recipe (lr 1e-3 with the plateau schedule): a row once it is trained.
PVLSTM_JAAD_LR1E3=$RUNS/pvlstm_jaad_16x16_lr1e-3.safetensors
# The run the shipped JAAD file was exported from (<runs>/pvlstm_jaad_16x16_<this>.safetensors).
JAAD_SHIPPED_RUN=posw_auc_lr1e-3_hflip
. scripts/python.sh
PYTHON=$BBOXPRED_PYTHON
export LC_ALL=C
# The verdicts go to the uncertainty.md beside the report, when there is one (docs/).
UNCERTAINTY_DOC=
[ ! -f "$(dirname "$MD")/uncertainty.md" ] || UNCERTAINTY_DOC="--uncertainty-doc $(dirname "$MD")/uncertainty.md"

if [ ! -x "$BBOXPRED" ]; then
  echo "results.sh: no bboxpred binary at $BBOXPRED; build it with" >&2
  echo "  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release && cmake --build build --target bboxpred -j2" >&2
  exit 1
fi

# The data is not in the repository (it is generated, into out/ by default), so say
# how to make a missing file rather than fail inside bboxpred with a bare "cannot open".
need_data() { # file, the arguments of the tool that makes it, the names it writes
  [ -f "$1" ] && return 0
  echo "results.sh: test data $1 not found (the data is not in the repository)." >&2
  echo "Make it with (it writes $3 into that directory):" >&2
  echo "  $BBOXPRED_PYTHON $2" >&2
  echo "or pass another --samples (see scripts/results.sh --help)." >&2
  exit 1
}
DATA=${BBOXPRED_DATA:-<datasets>}
synth_data() { # file, predict, stride
  make="tools/synth_jta.py --out-dir $(dirname "$1") --observe 15"
  need_data "$1" "$make --predict $2 --stride $3 --seed 0" "synth_jta_{train,val,test}_15_$2_$3.csv"
}
ethucy_data() { # file, the names it writes[, --protocol loso]
  make="tools/ethucy_to_csv.py ${3:+$3 }--data-dir $DATA/ethucy --out-dir $(dirname "$1")"
  need_data "$1" "$make --observe 8 --predict 12" "$2"
}
# One section alone needs only its own data.
[ -n "$ONLY" ] || ethucy_data "$ETHUCY_TEST" "ethucy_{train,val,test}_8_12.csv"
if [ "$ONLY" != jaad ]; then
  for scene in eth hotel univ zara1; do
    ethucy_data "$LOSO_DIR/ethucy_loso_${scene}_test_8_12.csv" \
      "ethucy_loso_<scene>_{train,val,test}_8_12.csv" "--protocol loso"
  done
fi
case $ONLY in ''|uncertainty) synth_data "$SYNTH15_TEST" 15 5 ;; esac
if [ "$ONLY" != loso ]; then
  make="tools/jaad_to_csv.py --data-dir $DATA/jaad --out-dir $(dirname "$JAAD_VAL")"
  need_data "$JAAD_VAL" "$make --input 16 --output 16 --stride 16" "jaad_{train,val}_16_16_16.csv"
fi

STARTED=$(date -u +%Y-%m-%dT%H:%M:%SZ)
REVISION="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$( [ -z "$(git status --porcelain 2>/dev/null)" ] || echo ' + uncommitted changes')"
mkdir -p "$OUT"
MANIFEST="$OUT/manifest.tsv"
: >"$MANIFEST"

# One evaluate run; the manifest keeps the command exactly as run (eval), so the
# report cannot quote a command other than the one that produced the numbers.
run_evaluate() { # set, model, command: runs it into <set>/<model>.json and records it
  json="$OUT/$1/$2.json"
  echo "== $1 / $2: $3"
  mkdir -p "$OUT/$1"
  eval "$3" >"$json.tmp"
  mv "$json.tmp" "$json"
  printf '%s\t%s\tok\t%s\t%s\n' "$1" "$2" "$json" "$3" >>"$MANIFEST"
}
missing() { # set, model, weights[, skipped: the whole set is left out]: a row marked not trained
  echo "== $1 / $2: no weights file at $3 (${4:-missing})"
  printf '%s\t%s\t%s\t%s\t\n' "$1" "$2" "${4:-missing}" "$3" >>"$MANIFEST"
}
# Attribute target future: our models' attribute heads are trained on future_label.
evaluate() { # set, model, input, source arguments
  run_evaluate "$1" "$2" "$BBOXPRED evaluate --input $3 $4 --json --per-step --attribute-target future"
}
model() { # set, model, input, weights (may be missing)
  if [ -f "$4" ]; then evaluate "$1" "$2" "$3" "--weights $4"; else missing "$1" "$2" "$4"; fi
}
extra() { # set, model, input, weights: an ablation row, left out when its file is missing
  if [ -f "$4" ]; then evaluate "$1" "$2" "$3" "--weights $4"; fi
}
test_set() { # set, input, P-LSTM weights, PV-LSTM weights
  evaluate "$1" zero-velocity "$2" "--baseline zero-velocity"
  evaluate "$1" constant-velocity "$2" "--baseline constant-velocity"
  model "$1" plstm "$2" "$3"
  model "$1" pvlstm "$2" "$4"
}
report() { # the options of this run's mode
  BBOXPRED_SAMPLES=$SAMPLES BBOXPRED_RUNS=$RUNS "$PYTHON" tools/results_report.py --manifest "$MANIFEST" --md "$MD" \
    --command "$COMMAND" --started "$STARTED" --revision "$REVISION" "$@"
}

# JAAD, the 2D task: no --attribute-target (its CSV has crossing labels, no actions).
# Set jaad_16x16 holds the pooled means, jaad_16x16_batch_mean the public test.py's
# mean of per-batch means over batches of 100.
evaluate_2d() { # model, source arguments
  run_evaluate jaad_16x16 "$1" "$BBOXPRED evaluate --input $JAAD_VAL $2 --json --per-step"
  run_evaluate jaad_16x16_batch_mean "$1" \
    "$BBOXPRED evaluate --input $JAAD_VAL $2 --json --per-step --batch-mean 100"
}
jaad_section() {
  evaluate_2d zero-velocity "--baseline zero-velocity"
  evaluate_2d constant-velocity "--baseline constant-velocity"
  if [ -f "$PVLSTM_JAAD" ]; then
    evaluate_2d pvlstm "--weights $PVLSTM_JAAD"
  else
    missing jaad_16x16 pvlstm "$PVLSTM_JAAD"
  fi
  [ ! -f "$PVLSTM_JAAD_LR1E3" ] || evaluate_2d pvlstm-lr1e-3 "--weights $PVLSTM_JAAD_LR1E3"
  # Every other JAAD run in --runs: its intention figures, pooled. The shipped file's own run
  # (the same network) is its row above.
  for w in "$RUNS"/pvlstm_jaad_16x16_*.safetensors; do
    name=${w##*/pvlstm_jaad_16x16_}
    name=${name%.safetensors}
    case $name in '*'|lr1e-3|"$JAAD_SHIPPED_RUN") continue ;; esac
    run_evaluate jaad_16x16_tried "pvlstm-$name" "$BBOXPRED evaluate --input $JAAD_VAL --weights $w --json"
  done
}
# sigma on a scene neither the network nor the fit saw: each fold model of the first recipe with
# all four folds at H = 128, calibrated on its fold's validation CSV, evaluated on its test scene.
unseen_sigma() {
  if ! PYTHONPATH=$MODULE "$PYTHON" -c 'import bboxpred' 2>/dev/null; then
    echo "== sigma_*: no bboxpred Python module in $MODULE (--module): no unseen-scene rows"
    return 0
  fi
  for recipe in last_observed_aug_patient last_observed_aug_scale ''; do
    [ -n "$recipe" ] || { echo "== sigma_*: no recipe with all four fold models at H = 128"; return 0; }
    found=0
    for scene in eth hotel univ zara1; do
      [ ! -f "$RUNS/loso_${recipe}_${scene}_h128.safetensors" ] || found=$((found + 1))
    done
    [ "$found" -lt 4 ] || break
  done
  mkdir -p "$OUT/sigma"
  for scene in eth hotel univ zara1; do
    fold=loso_${recipe}_${scene}_h128.safetensors
    run_evaluate "sigma_$scene" "loso-$recipe" "PYTHONPATH=$MODULE $PYTHON tools/calibrate_uncertainty.py \
$RUNS/$fold $LOSO_DIR/ethucy_loso_${scene}_val_8_12.csv -o $OUT/sigma/$fold --force >&2 && $BBOXPRED evaluate \
--input $LOSO_DIR/ethucy_loso_${scene}_test_8_12.csv --weights $OUT/sigma/$fold --json --per-step --attribute-target future"
  done
}
# The shipped files alone, with the commands a whole run gives them: their sigma's coverage.
if [ "$ONLY" = uncertainty ]; then
  model synth_15x15 pvlstm "$SYNTH15_TEST" "$PVLSTM_SYNTH15"
  if [ -f "$PVLSTM_SYNTH60" ]; then
    synth_data "$SYNTH60_TEST" 60 10
    model synth_15x60 pvlstm "$SYNTH60_TEST" "$PVLSTM_SYNTH60"
  fi
  if [ -f "$PVLSTM_JAAD" ]; then
    run_evaluate jaad_16x16 pvlstm "$BBOXPRED evaluate --input $JAAD_VAL --weights $PVLSTM_JAAD --json --per-step"
  fi
  unseen_sigma
  report --splice-uncertainty $UNCERTAINTY_DOC
  exit 0
fi
if [ "$ONLY" = jaad ]; then
  jaad_section
  report --splice-jaad
  exit 0
fi

# Leave one scene out.
for scene in eth hotel univ zara1; do
  input=$LOSO_DIR/ethucy_loso_${scene}_test_8_12.csv
  evaluate "loso_$scene" zero-velocity "$input" "--baseline zero-velocity"
  evaluate "loso_$scene" constant-velocity "$input" "--baseline constant-velocity"
  first=yes
  for hidden in $LOSO_HIDDEN; do
    for recipe in absolute last_observed last_observed_aug absolute_aug last_observed_aug_patient \
        last_observed_aug_scale last_observed_aug_scale_wide; do
      w=$RUNS/loso_${recipe}_${scene}_h${hidden}.safetensors
      # The first width's rows are loso-<recipe>, a further width's loso-<recipe>-h<H>.
      name=loso-$recipe
      [ -n "$first" ] || name=loso-$recipe-h$hidden
      if [ -f "$w" ]; then
        evaluate "loso_$scene" "$name" "$input" "--weights $w"
      else
        echo "== loso_$scene / $recipe, H = $hidden: no fold model at $w"
      fi
    done
    first=
  done
done

if [ "$ONLY" = loso ]; then
  report --shipped-ethucy "$SHIPPED_ETHUCY" --previous-ethucy "$PVLSTM_ETHUCY" --splice-loso
  exit 0
fi

# The P-LSTM files, then extra rows when their files exist: train.py --augment runs, PV-LSTM
# without the attribute head, the files shipped before the longer training.
test_set ethucy_8x12 "$ETHUCY_TEST" "$RUNS/plstm_ethucy_8x12_s3.safetensors" "$PVLSTM_ETHUCY"
extra ethucy_8x12 pvlstm-augmented "$ETHUCY_TEST" "$RUNS/pvlstm_ethucy_8x12_aug.safetensors"
extra ethucy_8x12 pvlstm-augmented-light "$ETHUCY_TEST" "$RUNS/pvlstm_ethucy_8x12_aug10.safetensors"
test_set synth_15x15 "$SYNTH15_TEST" "$RUNS/plstm_synthetic_jta_15x15.safetensors" "$PVLSTM_SYNTH15"
extra synth_15x15 pvlstm-single "$SYNTH15_TEST" "$RUNS/pvlstm_single_synthetic_jta_15x15.safetensors"
extra synth_15x15 pvlstm-earlier "$SYNTH15_TEST" "$RUNS/pvlstm_synthetic_jta_15x15_budget35.safetensors"
if [ -f "$PVLSTM_SYNTH60" ]; then
  synth_data "$SYNTH60_TEST" 60 10
  test_set synth_15x60 "$SYNTH60_TEST" "$RUNS/plstm_synthetic_jta_15x60.safetensors" "$PVLSTM_SYNTH60"
  extra synth_15x60 pvlstm-earlier "$SYNTH60_TEST" "$RUNS/pvlstm_synthetic_jta_15x60_budget50.safetensors"
else
  missing synth_15x60 pvlstm "$PVLSTM_SYNTH60" skipped
fi
jaad_section
unseen_sigma

# The shipped models drawn on their test sets (docs/plots/, linked from the report).
BBOXPRED_SAMPLES=$SAMPLES scripts/plots.sh --bboxpred "$BBOXPRED"
report --shipped-ethucy "$SHIPPED_ETHUCY" $UNCERTAINTY_DOC
