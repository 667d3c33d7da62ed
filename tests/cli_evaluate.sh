#!/usr/bin/env bash
# Tests of `bboxpred evaluate`: cli_evaluate.sh /path/to/bboxpred
#
# Builds small CSV files in a temporary directory and checks outputs and exit codes:
# hand-computed Zero-Vel numbers, JSON keys, errors naming file:line and column for
# malformed rows and mismatched lengths, degenerate-box warnings, and (when Debian's
# /usr/bin/python3 has numpy) baseline and prediction-file numbers equal to
# tools/metrics_ref.py on the same file, pooled and with --batch-mean.
set -u
BIN=${1:?usage: cli_evaluate.sh /path/to/bboxpred}
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(dirname "$HERE")
PY=/usr/bin/python3
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
failures=0
checks=0

fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }
pass() { checks=$((checks + 1)); }

# run NAME EXPECTED_RC ARGS... : runs bboxpred evaluate, keeps stdout/stderr in $TMP/NAME.{out,err}
run() {
  local name=$1 want=$2
  shift 2
  "$BIN" evaluate "$@" >"$TMP/$name.out" 2>"$TMP/$name.err"
  local rc=$?
  if [ "$rc" -ne "$want" ]; then
    fail "$name: exit $rc, expected $want: $(head -c 400 "$TMP/$name.err")"
  else
    pass
  fi
}
# expect_err NAME REGEX : stderr of NAME matches REGEX
expect_err() {
  if grep -Eq -- "$2" "$TMP/$1.err"; then pass; else fail "$1: stderr does not match '$2': $(head -c 400 "$TMP/$1.err")"; fi
}
expect_out() {
  if grep -Eq -- "$2" "$TMP/$1.out"; then pass; else fail "$1: stdout does not match '$2': $(head -c 400 "$TMP/$1.out")"; fi
}

have_numpy=0
if [ -z "${BBOXPRED_NO_PYTHON:-}" ] && "$PY" -c 'import numpy' >/dev/null 2>&1; then have_numpy=1; fi
have_python=0
if [ -z "${BBOXPRED_NO_PYTHON:-}" ] && [ -x "$PY" ]; then have_python=1; fi

# json_get NAME KEY : prints stdout JSON value of KEY (python when available, else sed).
json_get() {
  if [ "$have_python" = 1 ]; then
    "$PY" -c 'import json,sys; v=json.load(open(sys.argv[1])); k=sys.argv[2].split("."); [v:=v[x] for x in k]; print(v if not isinstance(v,float) else repr(v))' "$TMP/$1.out" "$2" 2>/dev/null
  else
    sed -n "s/^ *\"$2\": \([^,]*\),\{0,1\}$/\1/p" "$TMP/$1.out" | head -1
  fi
}
# near A B TOL : |A - B| <= TOL
near() { awk -v a="$1" -v b="$2" -v t="$3" 'BEGIN { d = a - b; if (d < 0) d = -d; exit !(d <= t) }'; }

# ---- a hand-made file: 2 tracks, 2 observed + 2 future boxes --------------------------
cat >"$TMP/small.csv" <<'EOF'
ID,bounding_box,future_bounding_box,label,future_label
0,"[[0.0, 0.0, 10.0, 0.5, 1.7, 0.4], [0.1, 0.0, 10.0, 0.5, 1.7, 0.4]]","[[0.2, 0.0, 10.0, 0.5, 1.7, 0.4], [0.3, 0.0, 10.0, 0.5, 1.7, 0.4]]","[[0, 1, 0], [0, 1, 0]]","[[0, 1, 0], [1, 0, 0]]"
1,"[[5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5]]","[[5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5]]","[[1, 0, 0], [1, 0, 0]]","[[1, 0, 0], [0, 0, 1]]"
EOF
# Zero-Vel: track 0 is 0.1 and 0.2 m off in x (IoU 0.4/0.6 and 0.3/0.7), track 1 exact.
run zv_json 0 --input "$TMP/small.csv" --baseline zero-velocity --json --per-step
for key in ade fde aiou fiou count degenerate per_step horizon; do
  if grep -q "\"$key\"" "$TMP/zv_json.out"; then pass; else fail "zv_json: no key '$key'"; fi
done
near "$(json_get zv_json ade)" 0.075 1e-12 && pass || fail "zv_json: ade $(json_get zv_json ade) != 0.075"
near "$(json_get zv_json fde)" 0.1 1e-12 && pass || fail "zv_json: fde != 0.1"
near "$(json_get zv_json aiou)" "$(awk 'BEGIN { print (2/3 + 3/7 + 2) / 4 }')" 1e-6 && pass || fail "zv_json: aiou $(json_get zv_json aiou)"
near "$(json_get zv_json fiou)" "$(awk 'BEGIN { print (3/7 + 1) / 2 }')" 1e-6 && pass || fail "zv_json: fiou"
[ "$(json_get zv_json count)" = 2 ] && pass || fail "zv_json: count $(json_get zv_json count)"
[ "$(json_get zv_json degenerate)" = 0 ] && pass || fail "zv_json: degenerate"
if grep -q '"accuracy"' "$TMP/zv_json.out"; then fail "zv_json: accuracy without predicted attributes"; else pass; fi

run zv_table 0 --input "$TMP/small.csv" --baseline zero-velocity
expect_out zv_table '^zero-velocity +0\.0750 +0\.1000 +0\.7738 +0\.7143'

# --horizon 1: first step only.
run zv_h1 0 --input "$TMP/small.csv" --baseline=zero-velocity --horizon=1 --json
near "$(json_get zv_h1 fde)" 0.05 1e-12 && pass || fail "zv_h1: fde $(json_get zv_h1 fde)"
run horizon_too_long 1 --input "$TMP/small.csv" --baseline zero-velocity --horizon 3
expect_err horizon_too_long 'small\.csv.*exceeds the 2 future boxes'

# Constant velocity: track 0 moves 0.1 m/frame, so it is exact; track 1 stands.
run cv 0 --input "$TMP/small.csv" --baseline constant-velocity --json
near "$(json_get cv ade)" 0 1e-12 && pass || fail "cv: ade $(json_get cv ade)"
run cv_window 1 --input "$TMP/small.csv" --baseline constant-velocity --window 2
expect_err cv_window 'needs at least 3 observed boxes'

# Predictions file with attributes: accuracy against label[0..T-1] (default) or future_label.
cat >"$TMP/pred.csv" <<'EOF'
ID,predicted_bounding_box,predicted_attribute
0,"[[0.2, 0.0, 10.0, 0.5, 1.7, 0.4], [0.3, 0.0, 10.0, 0.5, 1.7, 0.4]]","[[0.1, 0.8, 0.1], [0.1, 0.8, 0.1]]"
1,"[[5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5]]","[[0.7, 0.2, 0.1], [0.7, 0.2, 0.1]]"
EOF
run pred_obs 0 --input "$TMP/small.csv" --predictions "$TMP/pred.csv" --json --per-step
near "$(json_get pred_obs accuracy)" 1 1e-12 && pass || fail "pred_obs: accuracy $(json_get pred_obs accuracy)"
near "$(json_get pred_obs aiou)" 1 1e-12 && pass || fail "pred_obs: aiou"
grep -q '"confusion"' "$TMP/pred_obs.out" && pass || fail "pred_obs: no confusion matrix"
run pred_fut 0 --input "$TMP/small.csv" --predictions "$TMP/pred.csv" --json --attribute-target future
near "$(json_get pred_fut accuracy)" 0 1e-12 && pass || fail "pred_fut: accuracy $(json_get pred_fut accuracy)"
near "$(json_get pred_fut accuracy_all_steps)" 0.5 1e-12 && pass || fail "pred_fut: accuracy_all_steps"
run pred_table 0 --input "$TMP/small.csv" --predictions "$TMP/pred.csv"
expect_out pred_table 'ADE +FDE +AIOU +FIOU +action'
expect_out pred_table '100\.0 %'

# ---- errors -------------------------------------------------------------------------
# Malformed row (line 3): a box with 5 numbers.
sed '3s/\[\[5\.0, 1\.0, 20\.0, 0\.6, 1\.8, 0\.5\], /[[5.0, 1.0, 20.0, 0.6, 1.8], /' "$TMP/small.csv" >"$TMP/bad_box.csv"
run bad_box 1 --input "$TMP/bad_box.csv" --baseline zero-velocity
expect_err bad_box "bad_box\.csv:3: row 1, column 'bounding_box'"
# Malformed CSV: a row with a missing field.
printf '%s\n' "$(head -2 "$TMP/small.csv")" '2,"[[0.0, 0.0, 1.0, 1.0, 1.0, 1.0]]"' >"$TMP/bad_fields.csv"
run bad_fields 1 --input "$TMP/bad_fields.csv" --baseline zero-velocity
expect_err bad_fields 'bad_fields\.csv:3: row 1 has 2 fields'
# Not a number.
sed '2s/0\.2, 0\.0, 10\.0/0.2, abc, 10.0/' "$TMP/small.csv" >"$TMP/nan_text.csv"
run nan_text 1 --input "$TMP/nan_text.csv" --baseline zero-velocity
expect_err nan_text "nan_text\.csv:2: row 0, column 'future_bounding_box'.*expected a number"
# Lengths that disagree between rows: row 1 (line 3) has 3 future boxes.
cat >"$TMP/bad_len.csv" <<'EOF2'
ID,bounding_box,future_bounding_box
0,"[[0.0, 0.0, 10.0, 0.5, 1.7, 0.4], [0.1, 0.0, 10.0, 0.5, 1.7, 0.4]]","[[0.2, 0.0, 10.0, 0.5, 1.7, 0.4], [0.3, 0.0, 10.0, 0.5, 1.7, 0.4]]"
1,"[[5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5]]","[[5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5], [5.0, 1.0, 20.0, 0.6, 1.8, 0.5]]"
EOF2
run bad_len 1 --input "$TMP/bad_len.csv" --baseline zero-velocity
expect_err bad_len "bad_len\.csv:3: row 1, column 'future_bounding_box': 3 entries, expected 2"
# Predictions shorter than the future.
sed '3s/, \[5\.0, 1\.0, 20\.0, 0\.6, 1\.8, 0\.5\]\]/]/' "$TMP/pred.csv" >"$TMP/pred_short.csv"
run pred_short 1 --input "$TMP/small.csv" --predictions "$TMP/pred_short.csv"
expect_err pred_short "pred_short\.csv:3: row 1, column 'predicted_bounding_box': 1 entry, expected 2"
# Row counts and identities that do not match.
head -2 "$TMP/pred.csv" >"$TMP/pred_rows.csv"
run pred_rows 1 --input "$TMP/small.csv" --predictions "$TMP/pred_rows.csv"
expect_err pred_rows 'pred_rows\.csv: 1 data rows, but .*small\.csv has 2'
sed '3s/^1,/7,/' "$TMP/pred.csv" >"$TMP/pred_id.csv"
run pred_id 1 --input "$TMP/small.csv" --predictions "$TMP/pred_id.csv"
expect_err pred_id "pred_id\.csv:3: row 1, column 'ID': '7' does not match"
# Missing columns.
cut -d, -f1 "$TMP/small.csv" >"$TMP/no_cols.csv"
run no_cols 1 --input "$TMP/no_cols.csv" --baseline zero-velocity
expect_err no_cols "no column 'bounding_box'"
head -3 "$TMP/bad_len.csv" | sed '3s/, \[5\.0, 1\.0, 20\.0, 0\.6, 1\.8, 0\.5\]\]"$/]"/' >"$TMP/nolabel.csv"
run nolabel 0 --input "$TMP/nolabel.csv" --predictions "$TMP/pred.csv"
expect_out nolabel "no 'label' column in the input, no accuracy"
run no_future_label 1 --input "$TMP/nolabel.csv" --baseline zero-velocity --attribute-target future
expect_err no_future_label "nolabel\.csv: --attribute-target future needs a 'future_label' column"
# Label shorter than the horizon (the reference-compatible target needs label[0..T-1]).
sed '2s/"\[\[0, 1, 0\], \[0, 1, 0\]\]"/"[[0, 1, 0]]"/' "$TMP/small.csv" >"$TMP/short_label.csv"
run short_label 1 --input "$TMP/short_label.csv" --predictions "$TMP/pred.csv"
expect_err short_label "short_label\.csv:2: row 0, column 'label': 1 entry, fewer than 2.*--attribute-target future"
run short_label_future 0 --input "$TMP/short_label.csv" --predictions "$TMP/pred.csv" --attribute-target future
# Batch mean with fewer tracks than a batch: nothing to average.
run batch_too_big 1 --input "$TMP/small.csv" --baseline zero-velocity --batch-mean 3
expect_err batch_too_big 'no complete batch of 3'
run batch_one 0 --input "$TMP/small.csv" --baseline zero-velocity --batch-mean 1 --json
near "$(json_get batch_one ade)" 0.075 1e-12 && pass || fail "batch_one: ade"

# Degenerate box: evaluated (IoU 0), reported with its place, exit 0.
sed '3s/\[5\.0, 1\.0, 20\.0, 0\.6, 1\.8, 0\.5\]\]","\[\[1/[5.0, 1.0, 20.0, 0.0, 1.8, 0.5]]","[[1/' "$TMP/small.csv" >"$TMP/degenerate.csv"
run degenerate 0 --input "$TMP/degenerate.csv" --baseline zero-velocity --json
expect_err degenerate "degenerate\.csv:3: row 1, column 'future_bounding_box', step 1: degenerate ground-truth box"
[ "$(json_get degenerate degenerate)" = 1 ] && pass || fail "degenerate: count $(json_get degenerate degenerate)"
# --batch-mean: a degenerate box in the dropped last partial batch is neither counted
# nor warned about; in a complete batch it is both.
{ sed -n 1,2p "$TMP/small.csv"; sed -n 2p "$TMP/small.csv"; sed -n 3p "$TMP/degenerate.csv"; } >"$TMP/degenerate_dropped.csv"
run degenerate_dropped 0 --input "$TMP/degenerate_dropped.csv" --baseline zero-velocity --batch-mean 2 --json
if grep -q "degenerate" "$TMP/degenerate_dropped.err"; then fail "degenerate_dropped: warned: $(cat "$TMP/degenerate_dropped.err")"; else pass; fi
[ "$(json_get degenerate_dropped degenerate)" = 0 ] && pass || fail "degenerate_dropped: count $(json_get degenerate_dropped degenerate)"
run degenerate_kept 0 --input "$TMP/degenerate_dropped.csv" --baseline zero-velocity --batch-mean 1 --json
expect_err degenerate_kept "degenerate_dropped\.csv:4: row 2, column 'future_bounding_box', step 1: degenerate ground-truth box"
[ "$(json_get degenerate_kept degenerate)" = 1 ] && pass || fail "degenerate_kept: count $(json_get degenerate_kept degenerate)"
near "$(json_get degenerate fiou)" "$(awk 'BEGIN { print 3/14 }')" 1e-6 && pass || fail "degenerate: fiou $(json_get degenerate fiou)"
run degenerate_table 0 --input "$TMP/degenerate.csv" --baseline zero-velocity
expect_out degenerate_table '^degenerate: 1 '

# Usage errors: exit 2.
run usage_none 2
run usage_both 2 --input "$TMP/small.csv" --baseline zero-velocity --predictions "$TMP/pred.csv"
run usage_baseline 2 --input "$TMP/small.csv" --baseline lstm
run usage_unknown 2 --input "$TMP/small.csv" --baseline zero-velocity --frobnicate
run usage_horizon 2 --input "$TMP/small.csv" --baseline zero-velocity --horizon 0
run usage_target 2 --input "$TMP/small.csv" --baseline zero-velocity --attribute-target past
run missing_file 1 --input "$TMP/nope.csv" --baseline zero-velocity
expect_err missing_file 'nope\.csv: cannot open'

# ---- against the NumPy port of the public code ----------------------------------------
if [ "$have_numpy" = 1 ]; then
  "$PY" "$ROOT/tools/metrics_ref.py" --random 257 6 --observe 7 --seed 31 --write-csv "$TMP/rand.csv" >/dev/null ||
    fail "metrics_ref.py --random failed"
  compare() {  # compare NAME REF_JSON MODE : C++ JSON vs metrics_ref mode ("pooled" or batch size)
    "$PY" - "$TMP/$1.out" "$2" "$3" <<'PYEOF' && pass || fail "$1: differs from metrics_ref.py ($3)"
import json, sys
cpp = json.load(open(sys.argv[1]))
ref = json.load(open(sys.argv[2]))
mode = sys.argv[3]
r = ref["pooled"] if mode == "pooled" else ref["batch_mean"][mode]
bad = []
for k in ("ade", "fde", "aiou", "fiou") + (("accuracy", "accuracy_all_steps") if "accuracy" in r else ()):
    if abs(cpp[k] - r[k]) > 1e-9 * max(abs(r[k]), 1e-300):
        bad.append(f"{k}: {cpp[k]!r} vs {r[k]!r}")
if cpp["count"] != r["count"]:
    bad.append(f"count {cpp['count']} vs {r['count']}")
if bad:
    print("\n".join(bad), file=sys.stderr)
    sys.exit(1)
PYEOF
  }
  for base in zero-velocity constant-velocity; do
    "$PY" "$ROOT/tools/metrics_ref.py" --csv "$TMP/rand.csv" --baseline "$base" --batch-size 100 --batch-size 16 >"$TMP/ref_$base.json"
    run "np_$base" 0 --input "$TMP/rand.csv" --baseline "$base" --json
    compare "np_$base" "$TMP/ref_$base.json" pooled
    run "np_${base}_b100" 0 --input "$TMP/rand.csv" --baseline "$base" --json --batch-mean 100
    compare "np_${base}_b100" "$TMP/ref_$base.json" 100
    [ "$(json_get "np_${base}_b100" dropped)" = 57 ] && pass || fail "np_${base}_b100: dropped"
    run "np_${base}_b16" 0 --input "$TMP/rand.csv" --baseline "$base" --json --batch-mean 16
    compare "np_${base}_b16" "$TMP/ref_$base.json" 16
  done
  "$PY" "$ROOT/tools/metrics_ref.py" --csv "$TMP/rand.csv" --horizon 4 --batch-size 100 >"$TMP/ref_pred.json"
  run np_pred 0 --input "$TMP/rand.csv" --predictions "$TMP/rand.csv" --horizon 4 --json --batch-mean 100
  compare np_pred "$TMP/ref_pred.json" 100
  run np_pred_pooled 0 --input "$TMP/rand.csv" --predictions "$TMP/rand.csv" --horizon 4 --json
  compare np_pred_pooled "$TMP/ref_pred.json" pooled
else
  echo "note: /usr/bin/python3 with numpy not available, metrics_ref.py comparisons skipped"
fi

echo "cli_evaluate: $checks checks passed, $failures failed"
[ "$failures" -eq 0 ]
