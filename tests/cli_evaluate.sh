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

# A huge ADE printed in full stays a column apart from the FDE.
cat >"$TMP/far.csv" <<'EOF2'
ID,bounding_box,future_bounding_box
0,"[[0.0, 0.0, 10.0, 0.5, 1.7, 0.4], [0.1, 0.0, 10.0, 0.5, 1.7, 0.4]]","[[1e29, 0.0, 10.0, 0.5, 1.7, 0.4], [2e29, 0.0, 10.0, 0.5, 1.7, 0.4]]"
EOF2
run far_table 0 --input "$TMP/far.csv" --baseline zero-velocity
expect_out far_table '^zero-velocity +[0-9]{29,}\.[0-9]{4} +[0-9]{29,}\.[0-9]{4} +0\.0000 +0\.0000'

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
if grep -q '^model:' "$TMP/pred_table.out" || grep -q '"weights_form"' "$TMP/pred_obs.out"; then
  fail "a predictions file said a weights form"; else pass; fi
# Attribute probabilities outside [0, 1]: the column, step and entry named.
sed '3s/\[0\.7, 0\.2, 0\.1\]\]/[0.7, 1.2, 0.1]]/' "$TMP/pred.csv" >"$TMP/pred_p12.csv"
run pred_p12 1 --input "$TMP/small.csv" --predictions "$TMP/pred_p12.csv"
expect_err pred_p12 "pred_p12\.csv:3: row 1, column 'predicted_attribute', step 1: predicted attribute probability 1\.2 \(entry 1\) outside \[0, 1\]"
# plot reads them as evaluate does (it draws no attributes, but the file is as bad).
"$BIN" plot --input "$TMP/small.csv" --predictions "$TMP/pred_p12.csv" --rows 1 --output "$TMP/p12.svg" 2>"$TMP/plot_p12.err"
if [ $? -eq 1 ] && [ ! -e "$TMP/p12.svg" ] &&
   grep -q "pred_p12\.csv:3: row 1, column 'predicted_attribute', step 1: predicted attribute probability 1\.2 (entry 1)" "$TMP/plot_p12.err"; then
  pass
else
  fail "plot pred_p12: $(cat "$TMP/plot_p12.err")"
fi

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

# ---- the 2D task (JAAD layout: boxes of 4 in pixels, crossing_true, label) -------------
FX=$ROOT/tests/fixtures
W2D=$FX/h21_o16p16_2d_feedback.safetensors
if [ "$have_numpy" = 1 ]; then
  # keys2d NAME : the 2D JSON keys are there, the 3D attribute ones are not.
  keys2d() {
    for key in ade fde aiou fiou count state_accuracy state_recall state_precision intention_accuracy; do
      grep -q "\"$key\"" "$TMP/$1.out" && pass || fail "$1: no key '$key'"
    done
    if grep -q '"accuracy"' "$TMP/$1.out"; then fail "$1: an attribute accuracy for 2D boxes"; else pass; fi
    [ "$(json_get "$1" box_dim)" = 4 ] && pass || fail "$1: box_dim $(json_get "$1" box_dim)"
  }
  # same NAME1 NAME2 RELTOL : the 2D figures of two runs agree.
  same() {
    "$PY" - "$TMP/$1.out" "$TMP/$2.out" "$3" <<'PYEOF' && pass || fail "$1 vs $2 differ"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
tol = float(sys.argv[3])
keys = ("ade", "fde", "aiou", "fiou", "count", "state_accuracy", "state_recall", "state_precision", "intention_accuracy")
bad = [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in keys
       if k not in a or k not in b or abs(a[k] - b[k]) > tol * max(abs(b[k]), 1.0)]
print("\n".join(bad), file=sys.stderr)
sys.exit(1 if bad else 0)
PYEOF
  }
  # The fixture's self-test tracks with a made-up truth (its predictions shifted by a
  # few pixels a step), crossing states and labels; the reference figures recomputed
  # from the self-test's PyTorch float64 predictions with tools/metrics_ref.py's port of
  # test_2d (pooled, and batches of 2 with the last partial one dropped).
  "$PY" - "$W2D" "$TMP" "$ROOT/tools" <<'PYEOF' || fail "could not write the 2D self-test set"
import csv, json, struct, sys
import numpy as np
sys.path.insert(0, sys.argv[3])
import metrics_ref as ref
b = open(sys.argv[1], "rb").read()
n = struct.unpack("<Q", b[:8])[0]
st = json.loads(json.loads(b[8:8 + n])["__metadata__"]["selftest"])
obs, pred, probs = (np.array(st[k]) for k in ("observed", "predicted", "crossing"))
N, T, _ = pred.shape
t = np.arange(T)[None, :]
true = pred.copy()
true[..., 0] += 3.0 * (1 + np.arange(N))[:, None] * np.sqrt(1 + t)
true[..., 1] -= 2.0 * t
true[..., 2] *= 1.1
true[..., 3] -= 4.0
true = np.round(true, 2)
cross = np.zeros((N, T))
cross[0, T - 3:] = 1          # a crossing that starts late
cross[N - 1, :] = 1           # one crossing all along
label = (cross.max(axis=1) == 1).astype(float)
with open(f"{sys.argv[2]}/e2d.csv", "w", newline="") as f:
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename", "crossing_obs",
                "crossing_true", "label"])
    for i in range(N):
        w.writerow([f"{i + 1}.0", str(obs[i].tolist()), str(true[i].tolist()), str(["scene/0001"] * len(obs[i])),
                    str([f"{k:04d}.png" for k in range(len(obs[i]))]), str([0.0] * len(obs[i])),
                    str(cross[i].tolist()), str(label[i])])
out = {"pooled": ref.pooled(pred, true, crossing=(probs, cross, label)),
       "b2": ref.batch_mean(pred, true, 2, crossing=(probs, cross, label))}
json.dump(out, open(f"{sys.argv[2]}/e2d_ref.json", "w"))
PYEOF
  # vs_ref NAME MODE TOL : NAME's JSON against e2d_ref.json's MODE (pooled, b2).
  vs_ref() {
    "$PY" - "$TMP/$1.out" "$TMP/e2d_ref.json" "$2" "$3" <<'PYEOF' && pass || fail "$1: differs from the recomputed $2 figures"
import json, sys
cpp, r = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))[sys.argv[3]]
tol = float(sys.argv[4])
bad = [f"{k}: {cpp.get(k)!r} vs {r[k]!r}" for k in ("ade", "fde", "aiou", "fiou", "state_accuracy", "state_recall",
                                                     "state_precision", "intention_accuracy")
       if abs(cpp.get(k, float("nan")) - r[k]) > tol * max(abs(r[k]), 1.0)]
if cpp["count"] != r["count"]:
    bad.append(f"count {cpp['count']} vs {r['count']}")
print("\n".join(bad), file=sys.stderr)
sys.exit(1 if bad else 0)
PYEOF
  }
  run w2d 0 --input "$TMP/e2d.csv" --weights "$W2D" --double --json
  keys2d w2d
  vs_ref w2d pooled 1e-9
  # The figures are not trivial: some states and intentions right, some wrong.
  for k in state_recall intention_accuracy; do
    v=$(json_get w2d $k); awk -v v="$v" 'BEGIN { exit !(v > 0 && v < 1) }' && pass || fail "w2d: $k = $v, not in (0, 1)"
  done
  run w2d_b2 0 --input "$TMP/e2d.csv" --weights "$W2D" --double --json --batch-mean 2
  vs_ref w2d_b2 b2 1e-9
  [ "$(json_get w2d_b2 dropped)" = 1 ] && pass || fail "w2d_b2: dropped $(json_get w2d_b2 dropped)"
  run w2d_f 0 --input "$TMP/e2d.csv" --weights "$W2D" --json
  vs_ref w2d_f pooled 1e-5
  run w2d_table 0 --input "$TMP/e2d.csv" --weights "$W2D" --per-step
  expect_out w2d_table 'ADE px +FDE px +AIOU +FIOU +state +recall +precis\. +intent\.'
  expect_out w2d_table '^size error \|w\| \|h\|: [0-9.]+ [0-9.]+ px'
  # The weights' form and kernel: in the table and the JSON, for a model only.
  expect_out w2d_table '^model: float weights, kernel [a-z0-9.]+( \([a-z0-9.]+\))?$'
  expect_out w2d '"weights_form": "double, kernel baseline \([a-z0-9.]+\)"'
  run w2d_i8 0 --input "$TMP/e2d.csv" --weights "$W2D" --json --int8
  expect_out w2d_i8 '"weights_form": "int8 weights \((VNNI products|widened)\), kernel '

  # evaluate --predictions of predict's own output: the same figures as --weights.
  "$BIN" predict --weights "$W2D" --input "$TMP/e2d.csv" --output "$TMP/e2d_pred.csv" --double 2>/dev/null ||
    fail "predict on e2d.csv"
  run p2d 0 --input "$TMP/e2d.csv" --predictions "$TMP/e2d_pred.csv" --json
  same p2d w2d 1e-12
  run p2d_b2 0 --input "$TMP/e2d.csv" --predictions "$TMP/e2d_pred.csv" --json --batch-mean 2
  same p2d_b2 w2d_b2 1e-12
  "$BIN" predict --weights "$W2D" --input "$TMP/e2d.csv" --output "$TMP/e2d_predf.csv" 2>/dev/null || fail "predict (float)"
  run p2d_f 0 --input "$TMP/e2d.csv" --predictions "$TMP/e2d_predf.csv" --json
  same p2d_f w2d_f 1e-6

  # The intention as a binary decision (scikit-learn's definitions), and the crossing
  # threshold: predict, evaluate --weights and evaluate --predictions agree on it.
  for key in intention_auc intention_average_precision intention_f1 intention_precision intention_recall \
             intention_balanced_accuracy; do
    grep -q "\"$key\"" "$TMP/p2d.out" && pass || fail "p2d: no key '$key'"
  done
  "$PY" - "$TMP/e2d.csv" "$TMP/e2d_pred.csv" "$TMP/p2d.out" <<'PYEOF' && pass || fail "intention_* against scikit-learn"
import ast, csv, json, sys
rows, preds, got = list(csv.DictReader(open(sys.argv[1]))), list(csv.DictReader(open(sys.argv[2]))), json.load(open(sys.argv[3]))
try:
    from sklearn.metrics import roc_auc_score, balanced_accuracy_score
except ImportError:
    sys.exit(0)
labels = [float(r["label"]) for r in rows]
scores = [ast.literal_eval(p["predicted_crossing"])[-1][1] for p in preds]
if len(set(labels)) == 2:
    assert abs(got["intention_auc"] - roc_auc_score(labels, scores)) < 1e-9, got["intention_auc"]
decided = [int(s > 0.5) for s in scores]
assert abs(got["intention_balanced_accuracy"] - balanced_accuracy_score(labels, decided)) < 1e-9
PYEOF
  run p2d_t 0 --input "$TMP/e2d.csv" --predictions "$TMP/e2d_pred.csv" --json --crossing-threshold 0.01
  run w2d_t 0 --input "$TMP/e2d.csv" --weights "$W2D" --double --json --crossing-threshold 0.01
  same p2d_t w2d_t 1e-12
  "$BIN" predict --weights "$W2D" --input "$TMP/e2d.csv" --output "$TMP/e2d_pred_t.csv" --double --crossing-threshold 0.01 \
    2>/dev/null || fail "predict --crossing-threshold"
  "$PY" - "$TMP/e2d_pred_t.csv" <<'PYEOF' && pass || fail "predict --crossing-threshold 0.01: predicted_intention is not P(crossing) > 0.01"
import ast, csv, sys
for r in csv.DictReader(open(sys.argv[1])):
    assert int(r["predicted_intention"]) == int(ast.literal_eval(r["predicted_crossing"])[-1][1] > 0.01), r
PYEOF
  for bad in 0 1 -0.5 nan 2; do
    run "ct_bad_$bad" 2 --input "$TMP/e2d.csv" --weights "$W2D" --crossing-threshold "$bad"
  done
  run ct_3d 2 --input "$TMP/rand.csv" --weights "$ROOT/tests/fixtures/h96_o4p4_attr_last.safetensors" --crossing-threshold 0.3
  expect_err ct_3d "--crossing-threshold: applies to the 2D task"

  # --hardtanh-limit and --image-size change the model's figures.
  run w2d_ht 0 --input "$TMP/e2d.csv" --weights "$W2D" --double --json --hardtanh-limit 0.25
  run w2d_img 0 --input "$TMP/e2d.csv" --weights "$W2D" --double --json --image-size=640x360
  for r in w2d_ht w2d_img; do
    if near "$(json_get $r ade)" "$(json_get w2d ade)" 1e-3; then fail "$r: ade unchanged ($(json_get $r ade))"; else pass; fi
  done
  for bad in 0 -1 nan inf 1e999 abc 0x10; do
    run "ht_bad_$bad" 2 --input "$TMP/e2d.csv" --weights "$W2D" --hardtanh-limit "$bad"
    expect_err "ht_bad_$bad" "usage error: --hardtanh-limit = '$bad' is not a finite positive number"
  done
  for bad in 0x0 x 640 640x -1x5 1e999x5 640x360x2; do
    run "img_bad_$bad" 2 --input "$TMP/e2d.csv" --weights "$W2D" --image-size "$bad"
    expect_err "img_bad_$bad" "usage error: --image-size( \\((width|height)\\))? = "
  done
  run ht_baseline 2 --input "$TMP/e2d.csv" --baseline zero-velocity --hardtanh-limit 5
  expect_err ht_baseline '--hardtanh-limit applies only to --weights'
  run img_baseline 2 --input "$TMP/e2d.csv" --predictions "$TMP/e2d_pred.csv" --image-size 640x360
  expect_err img_baseline '--image-size applies only to --weights'

  # The observed length: a warning by default, refused under --strict.
  "$PY" -c '
import ast, csv, sys
rows = list(csv.reader(open(sys.argv[1], newline="")))
w = csv.writer(open(sys.argv[2], "w", newline=""), lineterminator="\n")
w.writerow(rows[0])
for r in rows[1:]:
    r[1] = str(ast.literal_eval(r[1])[-8:])
    w.writerow(r)' "$TMP/e2d.csv" "$TMP/e2d_obs8.csv"
  run obs8 0 --input "$TMP/e2d_obs8.csv" --weights "$W2D" --json
  expect_err obs8 "^warning: .*e2d_obs8\.csv: row 0: 8 observed boxes, but the model was trained on 16 \(metadata 'observe'\)"
  run obs8_strict 1 --input "$TMP/e2d_obs8.csv" --weights "$W2D" --strict
  expect_err obs8_strict "8 observed boxes, but the model was trained on 16 \(metadata 'observe'\); refused under --strict"
  run obs16_strict 0 --input "$TMP/e2d.csv" --weights "$W2D" --strict --json
  if grep -q warning "$TMP/obs16_strict.err"; then fail "obs16_strict: a warning"; else pass; fi

  # The other task's model, or a 3D task asked of a 2D file: refused by name.
  run m3d_on_2d 1 --input "$TMP/e2d.csv" --weights "$FX/h96_o4p4_attr_last.safetensors"
  expect_err m3d_on_2d "e2d\.csv: boxes of 4 numbers, but .*h96_o4p4_attr_last\.safetensors is a model of the task 3D_bounding_box-attribute \(6\)"
  run m2d_on_3d 1 --input "$TMP/small.csv" --weights "$W2D"
  expect_err m2d_on_3d "small\.csv: boxes of 6 numbers, but .*h21_o16p16_2d_feedback\.safetensors is a model of the task 2D_bounding_box-intention \(4\)"
  run task3d_2d 1 --input "$TMP/e2d.csv" --weights "$W2D" --task 3D_bounding_box
  expect_err task3d_2d "task 3D_bounding_box asked, but the tensors take 4-wide boxes \(the 2D task\)"
  run pred3d_on_2d 1 --input "$TMP/e2d.csv" --predictions "$TMP/pred.csv"
  expect_err pred3d_on_2d "pred\.csv: a predicted_attribute column, but .*e2d\.csv holds 2D boxes"

  # A random JAAD-like set, 257 tracks: the predictions it holds, and the baselines,
  # against metrics_ref.py pooled and with test.py's batch means (57 tracks dropped at
  # B = 100).
  "$PY" "$ROOT/tools/metrics_ref.py" --random 257 6 --observe 5 --box-dim 4 --seed 12 --write-csv "$TMP/r2d.csv" >/dev/null ||
    fail "metrics_ref.py --random --box-dim 4 failed"
  cmp2d() {  # cmp2d NAME REF_JSON MODE CROSSING(0/1)
    "$PY" - "$TMP/$1.out" "$2" "$3" "$4" <<'PYEOF' && pass || fail "$1: differs from metrics_ref.py ($3)"
import json, sys
cpp, ref = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
r = ref["pooled"] if sys.argv[3] == "pooled" else ref["batch_mean"][sys.argv[3]]
keys = ["ade", "fde", "aiou", "fiou"]
if sys.argv[4] == "1":
    keys += ["state_accuracy", "state_recall", "state_precision", "intention_accuracy"]
elif "state_accuracy" in cpp:
    print("crossing figures without predicted crossing", file=sys.stderr); sys.exit(1)
bad = [f"{k}: {cpp.get(k)!r} vs {r[k]!r}" for k in keys if abs(cpp.get(k, float("nan")) - r[k]) > 1e-9 * max(abs(r[k]), 1e-300)]
if cpp["count"] != r["count"]:
    bad.append(f"count {cpp['count']} vs {r['count']}")
print("\n".join(bad), file=sys.stderr)
sys.exit(1 if bad else 0)
PYEOF
  }
  "$PY" "$ROOT/tools/metrics_ref.py" --csv "$TMP/r2d.csv" --batch-size 100 --batch-size 16 >"$TMP/r2d_ref.json"
  run r2d 0 --input "$TMP/r2d.csv" --predictions "$TMP/r2d.csv" --json
  cmp2d r2d "$TMP/r2d_ref.json" pooled 1
  for b in 100 16; do
    run "r2d_b$b" 0 --input "$TMP/r2d.csv" --predictions "$TMP/r2d.csv" --json --batch-mean $b
    cmp2d "r2d_b$b" "$TMP/r2d_ref.json" $b 1
  done
  [ "$(json_get r2d_b100 dropped)" = 57 ] && pass || fail "r2d_b100: dropped $(json_get r2d_b100 dropped)"
  for base in zero-velocity constant-velocity; do
    "$PY" "$ROOT/tools/metrics_ref.py" --csv "$TMP/r2d.csv" --baseline "$base" --batch-size 100 >"$TMP/r2d_$base.json"
    run "r2d_$base" 0 --input "$TMP/r2d.csv" --baseline "$base" --json
    cmp2d "r2d_$base" "$TMP/r2d_$base.json" pooled 0
    run "r2d_${base}_b100" 0 --input "$TMP/r2d.csv" --baseline "$base" --json --batch-mean 100
    cmp2d "r2d_${base}_b100" "$TMP/r2d_$base.json" 100 0
  done
  run r2d_cv_table 0 --input "$TMP/r2d.csv" --baseline constant-velocity
  expect_out r2d_cv_table '^constant-velocity +[0-9]+\.[0-9]{2} +[0-9]+\.[0-9]{2} +0\.[0-9]{4} +0\.[0-9]{4}$'
else
  echo "note: /usr/bin/python3 with numpy not available, the 2D checks skipped"
fi

echo "cli_evaluate: $checks checks passed, $failures failed"
[ "$failures" -eq 0 ]
