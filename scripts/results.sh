#!/bin/sh
# Evaluates Zero-Vel, constant velocity, P-LSTM and PV-LSTM on the test sets with
# `bboxpred evaluate --json --per-step` and writes docs/results.md and
# docs/results_<set>_per_step.png through tools/results_report.py. The ETH/UCY
# leave-one-scene-out folds (tools/ethucy_to_csv.py --protocol loso, models of
# scripts/loso_train.sh) come first: the baselines and each recipe's fold models on each
# fold's test scene. The JAAD section (the 2D task) evaluates the baselines and
# the 2D PV-LSTM file(s) on the JAAD validation videos, pooled and with --batch-mean 100.
# The last section, the shipped models' calibrated uncertainty (metadata `uncertainty`,
# tools/calibrate_uncertainty.py), is read from those same evaluations of the shipped
# files (their per-step within_1sigma / within_2sigma / mean_std) beside the
# cross-validated validation coverage in each file's metadata; its one-line verdicts
# also go to the Results block at the end of the uncertainty.md beside --md (docs/).
#
#   scripts/results.sh [options]
#
# Roots (the data and the runs are not in the repository; defaults are relative to it,
# and out/ is ignored by git). The report shows paths under them as $BBOXPRED_SAMPLES/...
# and $BBOXPRED_RUNS/..., never as this machine's absolute paths:
#   --samples DIR         the sample CSVs of tools/ethucy_to_csv.py (DIR/ethucy),
#                         tools/synth_jta.py (DIR/synth) and tools/jaad_to_csv.py
#                         (DIR/jaad); default $BBOXPRED_SAMPLES, else out/samples
#   --runs DIR            tools/train.py's outputs for the weights not shipped in
#                         weights/; default $BBOXPRED_RUNS, else out/runs
# Test data (made by tools/ethucy_to_csv.py, tools/synth_jta.py; see tools/README.md):
#   --ethucy-test CSV     default <samples>/ethucy/ethucy_test_8_12.csv
#   --synth15-test CSV    default <samples>/synth/synth_jta_test_15_15_5.csv
#   --synth60-test CSV    default <samples>/synth/synth_jta_test_15_60_10.csv
#                         (only read when the 15 x 60 PV-LSTM weights exist)
#   --loso-dir DIR        the leave-one-scene-out CSVs ethucy_loso_<scene>_test_8_12.csv,
#                         default <samples>/ethucy
#   --loso-hidden "H..."  the fold models' widths: <runs>/loso_<recipe>_<scene>_h<H>.safetensors
#                         for the recipes A-E of the comparison and the later F, G
#                         (scripts/loso_train.sh; F and G get a block of their own after it)
#                         (default "128 512": every recipe at 128, rows at a further width
#                         where its files exist); a missing fold model leaves its cell empty,
#                         and a recipe with none of its fold models (a fresh clone) has no row. A model
#                         whose input_frame this bboxpred does not apply (no --input-frame in
#                         `bboxpred evaluate --help`) gets train.py's own test figures (its
#                         metadata) instead; a bboxpred figure is checked against those
#   --shipped-ethucy W    the shipped ETH/UCY file the fold verdict judges, default
#                         weights/pvlstm_ethucy_8x12.safetensors
# JAAD, the 2D task (tools/jaad_to_csv.py --input 16 --output 16 --stride 16; the public
# test.py evaluates on the val split, videos 0243-0311; the test videos are withheld):
#   --jaad-val CSV        default <samples>/jaad/jaad_val_16_16_16.csv
#   --pvlstm-jaad W       default weights/pvlstm_jaad_16x16.safetensors (the shipped file;
#                         missing: a "not trained yet" row)
#   --pvlstm-jaad-lr1e-3 W  default <runs>/pvlstm_jaad_16x16_lr1e-3.safetensors (the second
#                         recipe, lr 1e-3 with the plateau schedule: an extra row when the
#                         file exists, so rerunning once it is trained adds it)
#                         Each model is evaluated twice: pooled over all samples, and with
#                         --batch-mean 100 (the public test.py's mean of per-batch means,
#                         the last partial batch dropped).
# Weights (a missing file gives a "not trained yet" row; the 15 x 60 set is left out
# without its PV-LSTM):
#   --pvlstm-ethucy W     default weights/previous/pvlstm_ethucy_8x12_temporal.safetensors
#                         (the model shipped before the leave-one-scene-out protocol, trained on the temporal split:
#                         the temporal test set is the end of scenes the shipped model saw)
#   --pvlstm-synth15 W    default weights/pvlstm_synthetic_jta_15x15.safetensors
#   --pvlstm-synth60 W    default weights/pvlstm_synthetic_jta_15x60.safetensors
#   --plstm-ethucy W      default <runs>/plstm_ethucy_8x12_s3.safetensors
#   --plstm-synth15 W     default <runs>/plstm_synthetic_jta_15x15.safetensors
#   --plstm-synth60 W     default <runs>/plstm_synthetic_jta_15x60.safetensors
#   --pvlstm-single-synth15 W          default <runs>/pvlstm_single_synthetic_jta_15x15.safetensors
#                         (PV-LSTM without the attribute head: an extra row when the file exists)
#   --pvlstm-augmented-ethucy W        default <runs>/pvlstm_ethucy_8x12_aug.safetensors
#   --pvlstm-augmented-light-ethucy W  default <runs>/pvlstm_ethucy_8x12_aug10.safetensors
#                         (train.py --augment runs: extra rows when the files exist)
#   --pvlstm-earlier-synth15 W         default <runs>/pvlstm_synthetic_jta_15x15_budget35.safetensors
#   --pvlstm-earlier-synth60 W         default <runs>/pvlstm_synthetic_jta_15x60_budget50.safetensors
#                         (the files shipped before the longer training: extra rows when they exist)
# Other:
#   --loso-only           evaluate the leave-one-scene-out folds alone and replace only that
#                         section of the existing report (tools/results_report.py
#                         --splice-loso), for when the other sets' weights are not at hand;
#                         a run with fold models of F or G only (none of A-E's) replaces
#                         F and G's block and keeps the comparison block as it was
#   --jaad-only           likewise for the JAAD section alone (tools/results_report.py
#                         --splice-jaad): only the JAAD CSV and 2D weights are needed
#   --uncertainty-only    likewise for the shipped models' uncertainty section alone
#                         (tools/results_report.py --splice-uncertainty): evaluates only
#                         the shipped PV-LSTM files, on the synthetic test sets and the JAAD
#                         validation CSV (the ETH/UCY file has no held-out set), with the
#                         commands a whole run uses
#   --bboxpred BIN        default build/cli/bboxpred (not rebuilt here)
#   --out-dir DIR         evaluate's JSON outputs, default build/results
#   --md FILE             default docs/results.md (plots go beside it)
#
# Environment: PYTHON or BBOXPRED_PYTHON (default: scripts/python.sh's, with numpy and matplotlib);
# BBOXPRED_SAMPLES, BBOXPRED_RUNS (above); BBOXPRED_DATA, the directory of the raw
# datasets (ethucy/, jaad/), only quoted in the commands that make missing test data.
set -eu

cd "$(dirname "$0")/.."
COMMAND="scripts/results.sh${*:+ $*}"
SAMPLES=${BBOXPRED_SAMPLES:-out/samples}
RUNS=${BBOXPRED_RUNS:-out/runs}
# Empty: derived from the roots once the options are read.
ETHUCY_TEST= SYNTH15_TEST= SYNTH60_TEST=
PVLSTM_ETHUCY=weights/previous/pvlstm_ethucy_8x12_temporal.safetensors
SHIPPED_ETHUCY=weights/pvlstm_ethucy_8x12.safetensors
LOSO_DIR= LOSO_HIDDEN="128 512" LOSO_ONLY= UNCERTAINTY_ONLY=
JAAD_VAL= PVLSTM_JAAD=weights/pvlstm_jaad_16x16.safetensors PVLSTM_JAAD_LR1E3= JAAD_ONLY=
PVLSTM_SYNTH15=weights/pvlstm_synthetic_jta_15x15.safetensors
PVLSTM_SYNTH60=weights/pvlstm_synthetic_jta_15x60.safetensors
PLSTM_ETHUCY= PLSTM_SYNTH15= PLSTM_SYNTH60= PVLSTM_AUG_ETHUCY= PVLSTM_SINGLE_SYNTH15=
PVLSTM_AUG_LIGHT_ETHUCY= PVLSTM_EARLIER_SYNTH15= PVLSTM_EARLIER_SYNTH60=
BBOXPRED=build/cli/bboxpred
OUT=build/results
MD=docs/results.md
while [ $# -gt 0 ]; do
  case "$1" in
    --samples) SAMPLES=${2:?$1 needs a directory} ;;
    --runs) RUNS=${2:?$1 needs a directory} ;;
    --ethucy-test) ETHUCY_TEST=${2:?$1 needs a file} ;;
    --loso-only) LOSO_ONLY=yes; shift; continue ;;
    --loso-dir) LOSO_DIR=${2:?$1 needs a directory} ;;
    --jaad-only) JAAD_ONLY=yes; shift; continue ;;
    --uncertainty-only) UNCERTAINTY_ONLY=yes; shift; continue ;;
    --jaad-val) JAAD_VAL=${2:?$1 needs a file} ;;
    --pvlstm-jaad) PVLSTM_JAAD=${2:?$1 needs a file} ;;
    --pvlstm-jaad-lr1e-3) PVLSTM_JAAD_LR1E3=${2:?$1 needs a file} ;;
    --loso-hidden) LOSO_HIDDEN=${2:?$1 needs a number} ;;
    --shipped-ethucy) SHIPPED_ETHUCY=${2:?$1 needs a file} ;;
    --synth15-test) SYNTH15_TEST=${2:?$1 needs a file} ;;
    --synth60-test) SYNTH60_TEST=${2:?$1 needs a file} ;;
    --pvlstm-ethucy) PVLSTM_ETHUCY=${2:?$1 needs a file} ;;
    --pvlstm-synth15) PVLSTM_SYNTH15=${2:?$1 needs a file} ;;
    --pvlstm-synth60) PVLSTM_SYNTH60=${2:?$1 needs a file} ;;
    --plstm-ethucy) PLSTM_ETHUCY=${2:?$1 needs a file} ;;
    --plstm-synth15) PLSTM_SYNTH15=${2:?$1 needs a file} ;;
    --plstm-synth60) PLSTM_SYNTH60=${2:?$1 needs a file} ;;
    --pvlstm-augmented-ethucy) PVLSTM_AUG_ETHUCY=${2:?$1 needs a file} ;;
    --pvlstm-single-synth15) PVLSTM_SINGLE_SYNTH15=${2:?$1 needs a file} ;;
    --pvlstm-augmented-light-ethucy) PVLSTM_AUG_LIGHT_ETHUCY=${2:?$1 needs a file} ;;
    --pvlstm-earlier-synth15) PVLSTM_EARLIER_SYNTH15=${2:?$1 needs a file} ;;
    --pvlstm-earlier-synth60) PVLSTM_EARLIER_SYNTH60=${2:?$1 needs a file} ;;
    --bboxpred) BBOXPRED=${2:?$1 needs a file} ;;
    --out-dir) OUT=${2:?$1 needs a directory} ;;
    --md) MD=${2:?$1 needs a file} ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "results.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift 2
done
: "${ETHUCY_TEST:=$SAMPLES/ethucy/ethucy_test_8_12.csv}"
: "${LOSO_DIR:=$SAMPLES/ethucy}"
: "${JAAD_VAL:=$SAMPLES/jaad/jaad_val_16_16_16.csv}"
: "${PVLSTM_JAAD_LR1E3:=$RUNS/pvlstm_jaad_16x16_lr1e-3.safetensors}"
: "${SYNTH15_TEST:=$SAMPLES/synth/synth_jta_test_15_15_5.csv}"
: "${SYNTH60_TEST:=$SAMPLES/synth/synth_jta_test_15_60_10.csv}"
: "${PLSTM_ETHUCY:=$RUNS/plstm_ethucy_8x12_s3.safetensors}"
: "${PLSTM_SYNTH15:=$RUNS/plstm_synthetic_jta_15x15.safetensors}"
: "${PLSTM_SYNTH60:=$RUNS/plstm_synthetic_jta_15x60.safetensors}"
: "${PVLSTM_AUG_ETHUCY:=$RUNS/pvlstm_ethucy_8x12_aug.safetensors}"
: "${PVLSTM_SINGLE_SYNTH15:=$RUNS/pvlstm_single_synthetic_jta_15x15.safetensors}"
: "${PVLSTM_AUG_LIGHT_ETHUCY:=$RUNS/pvlstm_ethucy_8x12_aug10.safetensors}"
: "${PVLSTM_EARLIER_SYNTH15:=$RUNS/pvlstm_synthetic_jta_15x15_budget35.safetensors}"
: "${PVLSTM_EARLIER_SYNTH60:=$RUNS/pvlstm_synthetic_jta_15x60_budget50.safetensors}"
. scripts/python.sh
PYTHON=$BBOXPRED_PYTHON
export LC_ALL=C
# The verdicts go to the uncertainty.md beside the report, when there is one (docs/).
UNCERTAINTY_DOC=
[ ! -f "$(dirname "$MD")/uncertainty.md" ] || UNCERTAINTY_DOC="--uncertainty-doc $(dirname "$MD")/uncertainty.md"
case "$LOSO_ONLY$JAAD_ONLY$UNCERTAINTY_ONLY" in yesyes*)
  echo "results.sh: --loso-only, --jaad-only and --uncertainty-only each regenerate one section; run them one after the other" >&2
  exit 2 ;;
esac

if [ ! -x "$BBOXPRED" ]; then
  echo "results.sh: no bboxpred binary at $BBOXPRED; build it with" >&2
  echo "  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release && cmake --build build --target bboxpred -j2" >&2
  exit 1
fi

# The data is not in the repository (it is generated, into out/ by default), so say
# how to make a missing file rather than fail inside bboxpred with a bare "cannot open".
need_data() { # file, command that makes it, the names it writes
  [ -f "$1" ] && return 0
  echo "results.sh: test data $1 not found (the data is not in the repository)." >&2
  echo "Make it with (it writes $3 into that directory):" >&2
  echo "  $2" >&2
  echo "or pass another path (see scripts/results.sh --help)." >&2
  exit 1
}
ETHUCY_MAKE="$BBOXPRED_PYTHON tools/ethucy_to_csv.py --data-dir ${BBOXPRED_DATA:-<datasets>}/ethucy --out-dir $(dirname "$ETHUCY_TEST") --observe 8 --predict 12"
SYNTH15_MAKE="$BBOXPRED_PYTHON tools/synth_jta.py --out-dir $(dirname "$SYNTH15_TEST") --observe 15 --predict 15 --stride 5 --seed 0"
SYNTH60_MAKE="$BBOXPRED_PYTHON tools/synth_jta.py --out-dir $(dirname "$SYNTH60_TEST") --observe 15 --predict 60 --stride 10 --seed 0"
LOSO_MAKE="$BBOXPRED_PYTHON tools/ethucy_to_csv.py --protocol loso --data-dir ${BBOXPRED_DATA:-<datasets>}/ethucy --out-dir $LOSO_DIR --observe 8 --predict 12"
JAAD_MAKE="$BBOXPRED_PYTHON tools/jaad_to_csv.py --data-dir ${BBOXPRED_DATA:-<datasets>}/jaad --out-dir $(dirname "$JAAD_VAL") --input 16 --output 16 --stride 16"
# One section alone (--loso-only, --jaad-only, --uncertainty-only) needs only its own data.
ALL=yes
[ -z "$LOSO_ONLY$JAAD_ONLY$UNCERTAINTY_ONLY" ] || ALL=
[ -z "$ALL" ] || need_data "$ETHUCY_TEST" "$ETHUCY_MAKE" "ethucy_{train,val,test}_8_12.csv"
if [ -z "$JAAD_ONLY$UNCERTAINTY_ONLY" ]; then
  for scene in eth hotel univ zara1; do
    need_data "$LOSO_DIR/ethucy_loso_${scene}_test_8_12.csv" "$LOSO_MAKE" "ethucy_loso_<scene>_{train,val,test}_8_12.csv"
  done
fi
[ -z "$ALL$UNCERTAINTY_ONLY" ] || need_data "$SYNTH15_TEST" "$SYNTH15_MAKE" "synth_jta_{train,val,test}_15_15_5.csv"
[ -z "$ALL$JAAD_ONLY$UNCERTAINTY_ONLY" ] || need_data "$JAAD_VAL" "$JAAD_MAKE" "jaad_{train,val}_16_16_16.csv"

STARTED=$(date -u +%Y-%m-%dT%H:%M:%SZ)
REVISION="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$( [ -z "$(git status --porcelain 2>/dev/null)" ] || echo ' + uncommitted changes')"
mkdir -p "$OUT"
MANIFEST="$OUT/manifest.tsv"
: >"$MANIFEST"

# One evaluate run; the manifest keeps the command exactly as run (eval), so the
# report cannot quote a command other than the one that produced the numbers.
# Attribute target future: our models' attribute heads are trained on future_label.
run_evaluate() { # set, model, command: runs it into <set>/<model>.json and records it
  json="$OUT/$1/$2.json"
  echo "== $1 / $2: $3"
  mkdir -p "$OUT/$1"
  eval "$3" >"$json.tmp"
  mv "$json.tmp" "$json"
  printf '%s\t%s\tok\t%s\t%s\n' "$1" "$2" "$json" "$3" >>"$MANIFEST"
}
evaluate() { # set, model, input, source arguments
  run_evaluate "$1" "$2" "$BBOXPRED evaluate --input $3 $4 --json --per-step --attribute-target future"
}
model() { # set, model, input, weights (may be empty or missing)
  if [ -n "$4" ] && [ -f "$4" ]; then
    evaluate "$1" "$2" "$3" "--weights $4"
  else
    echo "== $1 / $2: no weights file${4:+ at $4}, row marked not trained"
    printf '%s\t%s\tmissing\t%s\t\n' "$1" "$2" "$4" >>"$MANIFEST"
  fi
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

# JAAD, the 2D task: no --attribute-target (its CSV has crossing labels, no actions).
# Set jaad_16x16 holds the pooled means, jaad_16x16_batch_mean the public test.py's
# mean of per-batch means over batches of 100 (--batch-mean 100).
evaluate_2d() { # model, source arguments
  for agg in pooled batch_mean; do
    if [ "$agg" = pooled ]; then set=jaad_16x16 more=; else set=jaad_16x16_batch_mean more=" --batch-mean 100"; fi
    run_evaluate "$set" "$1" "$BBOXPRED evaluate --input $JAAD_VAL $2 --json --per-step$more"
  done
}
jaad_section() {
  evaluate_2d zero-velocity "--baseline zero-velocity"
  evaluate_2d constant-velocity "--baseline constant-velocity"
  if [ -f "$PVLSTM_JAAD" ]; then
    evaluate_2d pvlstm "--weights $PVLSTM_JAAD"
  else
    echo "== jaad_16x16 / pvlstm: no weights file at $PVLSTM_JAAD, row marked not trained"
    printf '%s\t%s\tmissing\t%s\t\n' jaad_16x16 pvlstm "$PVLSTM_JAAD" >>"$MANIFEST"
  fi
  # The second recipe: a row once its file exists.
  if [ -f "$PVLSTM_JAAD_LR1E3" ]; then
    evaluate_2d pvlstm-lr1e-3 "--weights $PVLSTM_JAAD_LR1E3"
  else
    echo "== jaad_16x16 / pvlstm-lr1e-3: no weights file at $PVLSTM_JAAD_LR1E3 yet, row left out"
  fi
}
# The shipped files alone, with the commands a whole run gives them: their sigma's coverage.
if [ -n "$UNCERTAINTY_ONLY" ]; then
  model synth_15x15 pvlstm "$SYNTH15_TEST" "$PVLSTM_SYNTH15"
  if [ -f "$PVLSTM_SYNTH60" ]; then
    need_data "$SYNTH60_TEST" "$SYNTH60_MAKE" "synth_jta_{train,val,test}_15_60_10.csv"
    model synth_15x60 pvlstm "$SYNTH60_TEST" "$PVLSTM_SYNTH60"
  fi
  if [ -f "$PVLSTM_JAAD" ]; then
    run_evaluate jaad_16x16 pvlstm "$BBOXPRED evaluate --input $JAAD_VAL --weights $PVLSTM_JAAD --json --per-step"
  fi
  BBOXPRED_SAMPLES=$SAMPLES BBOXPRED_RUNS=$RUNS "$PYTHON" tools/results_report.py --manifest "$MANIFEST" --md "$MD" \
    --command "$COMMAND" --started "$STARTED" --revision "$REVISION" --splice-uncertainty $UNCERTAINTY_DOC
  exit 0
fi
if [ -n "$JAAD_ONLY" ]; then
  jaad_section
  BBOXPRED_SAMPLES=$SAMPLES BBOXPRED_RUNS=$RUNS "$PYTHON" tools/results_report.py --manifest "$MANIFEST" --md "$MD" \
    --command "$COMMAND" --started "$STARTED" --revision "$REVISION" --splice-jaad
  exit 0
fi

# Leave one scene out. Does this bboxpred apply a weights file's input_frame?
if "$BBOXPRED" evaluate --help 2>&1 | grep -q -- '--input-frame'; then APPLIES_FRAME=yes; else APPLIES_FRAME=no; fi
input_frame_of() { # weights file -> its metadata input_frame (absolute when absent)
  "$PYTHON" -c 'import sys; sys.path.insert(0, "tools"); from safetensors_io import read_header
print(read_header(sys.argv[1])[1].get("input_frame", "absolute"))' "$1"
}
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
      [ -f "$w" ] || { echo "== loso_$scene / $recipe, H = $hidden: no fold model at $w"; continue; }
      if [ "$(input_frame_of "$w")" = absolute ] || [ "$APPLIES_FRAME" = yes ]; then
        evaluate "loso_$scene" "$name" "$input" "--weights $w"
      else
        echo "== loso_$scene / $name: this bboxpred does not apply $w's input_frame; train.py's test figures"
        printf '%s\t%s\ttorch\t%s\t\n' "loso_$scene" "$name" "$w" >>"$MANIFEST"
      fi
    done
    first=
  done
done

if [ -n "$LOSO_ONLY" ]; then
  BBOXPRED_SAMPLES=$SAMPLES BBOXPRED_RUNS=$RUNS "$PYTHON" tools/results_report.py --manifest "$MANIFEST" --md "$MD" \
    --command "$COMMAND" --started "$STARTED" --revision "$REVISION" --shipped-ethucy "$SHIPPED_ETHUCY" \
    --previous-ethucy "$PVLSTM_ETHUCY" --splice-loso
  exit 0
fi

test_set ethucy_8x12 "$ETHUCY_TEST" "$PLSTM_ETHUCY" "$PVLSTM_ETHUCY"
extra ethucy_8x12 pvlstm-augmented "$ETHUCY_TEST" "$PVLSTM_AUG_ETHUCY"
extra ethucy_8x12 pvlstm-augmented-light "$ETHUCY_TEST" "$PVLSTM_AUG_LIGHT_ETHUCY"
test_set synth_15x15 "$SYNTH15_TEST" "$PLSTM_SYNTH15" "$PVLSTM_SYNTH15"
extra synth_15x15 pvlstm-single "$SYNTH15_TEST" "$PVLSTM_SINGLE_SYNTH15"
extra synth_15x15 pvlstm-earlier "$SYNTH15_TEST" "$PVLSTM_EARLIER_SYNTH15"
if [ -f "$PVLSTM_SYNTH60" ]; then
  need_data "$SYNTH60_TEST" "$SYNTH60_MAKE" "synth_jta_{train,val,test}_15_60_10.csv"
  test_set synth_15x60 "$SYNTH60_TEST" "$PLSTM_SYNTH60" "$PVLSTM_SYNTH60"
  extra synth_15x60 pvlstm-earlier "$SYNTH60_TEST" "$PVLSTM_EARLIER_SYNTH60"
else
  echo "== synth_15x60: no PV-LSTM weights at $PVLSTM_SYNTH60, set left out"
  printf '%s\t%s\tskipped\t%s\t\n' synth_15x60 pvlstm "$PVLSTM_SYNTH60" >>"$MANIFEST"
fi
jaad_section

# The shipped models drawn on their test sets (docs/plots/, linked from the report).
BBOXPRED_SAMPLES=$SAMPLES scripts/plots.sh --bboxpred "$BBOXPRED"

# The report shows paths under the roots relative to them ($BBOXPRED_SAMPLES/...).
BBOXPRED_SAMPLES=$SAMPLES BBOXPRED_RUNS=$RUNS "$PYTHON" tools/results_report.py --manifest "$MANIFEST" --md "$MD" --command "$COMMAND" \
  --started "$STARTED" --revision "$REVISION" --shipped-ethucy "$SHIPPED_ETHUCY" $UNCERTAINTY_DOC
