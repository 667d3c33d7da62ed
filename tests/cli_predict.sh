#!/usr/bin/env bash
# End-to-end checks of `bboxpred predict`: CSV in, PyTorch's boxes out, clear errors.
# usage: tests/cli_predict.sh path/to/bboxpred
set -euo pipefail
source "$(dirname "$0")/cli_lib.sh"

fixture=$here/tests/fixtures/h96_o4p4_attr_last.safetensors
plain=$here/tests/fixtures/h96_o15p60_attr_last_bf16.safetensors

# The fixture's self-test tracks as the public repository's CSV, with a multi-line
# quoted K cell as nuScenes files have, then PyTorch's float64 output to compare with.
"$py" - "$fixture" "$tmp" <<'PY'
import json, struct, sys, csv
path, out = sys.argv[1], sys.argv[2]
with open(path, "rb") as f:
    n = struct.unpack("<Q", f.read(8))[0]
    meta = json.loads(f.read(n))["__metadata__"]
st = json.loads(meta["selftest"])
with open(f"{out}/tracks.csv", "w", newline="") as f:
    w = csv.writer(f, quoting=csv.QUOTE_MINIMAL)
    w.writerow(["", "bounding_box", "future_bounding_box", "K"])
    for i, obs in enumerate(st["observed"]):
        w.writerow([i, str(obs), str(st["predicted"][i]), "[[1266.4 0. 816.2]\n [0. 1266.4 491.5]\n [0. 0. 1.]]"])
json.dump(st, open(f"{out}/selftest.json", "w"))
PY

compare() {  # compare <predictions.csv> <tolerance>
  "$py" - "$tmp/selftest.json" "$1" "$2" <<'PY'
import ast, csv, json, sys
st = json.load(open(sys.argv[1]))
rows = list(csv.DictReader(open(sys.argv[2], newline="")))
tol = float(sys.argv[3])
assert len(rows) == len(st["predicted"]), (len(rows), len(st["predicted"]))
err = aerr = 0.0
for i, r in enumerate(rows):
    assert int(r["row"]) == i
    p = ast.literal_eval(r["predicted_bounding_box"])
    a = ast.literal_eval(r["predicted_attribute"])
    err = max(err, max(abs(x - y) for b, c in zip(p, st["predicted"][i]) for x, y in zip(b, c)))
    aerr = max(aerr, max(abs(x - y) for b, c in zip(a, st["attributes"][i]) for x, y in zip(b, c)))
print(f"max box error {err:.3g}, attribute error {aerr:.3g}")
sys.exit(0 if err <= tol and aerr <= tol else 1)
PY
}

if "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/out.csv" --double 2>/dev/null &&
   compare "$tmp/out.csv" 1e-9; then ok "double CLI output equals PyTorch float64 to 1e-9"; else bad "double CLI parity"; fi
if "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/outf.csv" --batch 2 --threads 2 2>/dev/null &&
   compare "$tmp/outf.csv" 2e-5; then ok "float CLI with batches and threads"; else bad "float CLI parity"; fi
# The summary line names the input frame applied: the file's, or the option's.
relative=$here/tests/fixtures/h96_o8p12_attr_last_relative.safetensors
if "$bin" predict --weights "$relative" --input "$tmp/tracks.csv" --output "$tmp/outl.csv" 2>"$tmp/err" &&
   grep -Eq "task 3D_bounding_box-attribute, input frame last_observed, float weights, kernel [a-z0-9.]+( \([a-z0-9.]+\))? -> " "$tmp/err" &&
   "$bin" predict --weights "$relative" --input "$tmp/tracks.csv" --output "$tmp/outa.csv" --input-frame absolute 2>"$tmp/err" &&
   grep -q ", input frame absolute, float weights, kernel " "$tmp/err" &&
   "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/outa.csv" 2>"$tmp/err" &&
   grep -q ", input frame absolute, float weights, kernel " "$tmp/err"; then ok "the summary names the input frame"; else bad "input frame in the summary: $(cat "$tmp/err")"; fi
# ... and the weights' form and the kernel that ran.
if "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/outa.csv" --int8 2>"$tmp/err" &&
   grep -Eq ", int8 weights \((VNNI products|widened)\), kernel [a-z0-9.]+( \([a-z0-9.]+\))? -> " "$tmp/err" &&
   "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/outa.csv" --bf16 --kernel baseline 2>"$tmp/err" &&
   grep -Eq ", BF16 weights, kernel baseline \([a-z0-9.]+\) -> " "$tmp/err" &&
   "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/outa.csv" --double 2>"$tmp/err" &&
   grep -Eq ", double, kernel baseline \([a-z0-9.]+\) -> " "$tmp/err"; then ok "the summary names the weights' form and kernel"; else bad "weights form in the summary: $(cat "$tmp/err")"; fi
rm -f "$tmp/outl.csv" "$tmp/outa.csv"
# --int8: within its documented sanity bound, and not the float numbers.
if "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/out8.csv" --int8 --batch 3 --threads 2 2>/dev/null &&
   compare "$tmp/out8.csv" 2e-2 && ! cmp -s "$tmp/out8.csv" "$tmp/outf.csv"; then ok "int8 CLI within 2e-2 of PyTorch"; else bad "int8 CLI"; fi

# --opt=value is --opt value.
if "$bin" predict --weights="$fixture" --input="$tmp/tracks.csv" --output="$tmp/outeq.csv" --batch=2 --threads=2 2>/dev/null &&
   cmp -s "$tmp/outf.csv" "$tmp/outeq.csv"; then ok "--opt=value gives the same output"; else bad "--opt=value"; fi

# A plain save_file(state_dict) file (no metadata) needs --task and --horizon.
PYTHONPATH="$here/tools" "$py" -c "
import sys; from safetensors_io import load_file, save_file
t, m = load_file(sys.argv[1]); save_file(t, sys.argv[2], None)" "$plain" "$tmp/plain.safetensors"
if ! "$bin" predict --weights "$tmp/plain.safetensors" --input "$tmp/tracks.csv" --output "$tmp/p.csv" 2>"$tmp/err" &&
   grep -q "no 'task'" "$tmp/err" && [ ! -e "$tmp/p.csv" ]; then ok "plain file without --task is refused"; else bad "plain file without --task"; fi
if "$bin" predict --weights "$tmp/plain.safetensors" --input "$tmp/tracks.csv" --output "$tmp/p.csv" \
     --task 3D_bounding_box --horizon 3 2>/dev/null && head -1 "$tmp/p.csv" | grep -qx "row,predicted_bounding_box" &&
   [ "$(wc -l < "$tmp/p.csv")" -eq 6 ]; then ok "plain file with --task and --horizon"; else bad "plain file with flags"; fi
if ! "$bin" predict --weights "$fixture" --input "$tmp/tracks.csv" --output "$tmp/q.csv" --task 2D_bounding_box-intention 2>"$tmp/err" &&
   grep -q "task 2D_bounding_box-intention asked, but the tensors take 6-wide boxes" "$tmp/err"; then ok "2D task on 3D weights refused"; else bad "2D task on 3D weights message"; fi

# Bad rows: file, line and column named, non-zero exit, no output file.
expect_error() {  # expect_error <name> <csv text> <pattern>
  printf '%b' "$2" > "$tmp/bad.csv"
  rm -f "$tmp/bad_out.csv"
  if ! "$bin" predict --weights "$fixture" --input "$tmp/bad.csv" --output "$tmp/bad_out.csv" 2>"$tmp/err" &&
     grep -q -- "$3" "$tmp/err" && [ ! -e "$tmp/bad_out.csv" ] && [ ! -e "$tmp/bad_out.csv.tmp" ]; then
    ok "$1"
  else
    bad "$1: $(cat "$tmp/err")"
  fi
}
good='"[[0.0, 1.0, 10.0, 0.6, 1.7, 0.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]"'
expect_error "malformed number" "id,bounding_box\n0,$good\n1,\"[[0.0, 1.0, x, 0.6, 1.7, 0.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]\"\n" \
  "bad.csv:3: row 1, column 'bounding_box': expected a number"
expect_error "track of one box" "id,bounding_box\n0,$good\n1,\"[[0.0, 1.0, 10.0, 0.6, 1.7, 0.7]]\"\n" \
  "bad.csv:3: row 1, column 'bounding_box': 1 entry, fewer than 2 (the model needs at least 2 observed boxes)"
expect_error "box of five numbers" "id,bounding_box\n0,\"[[0.0, 1.0, 10.0, 0.6, 1.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]\"\n" \
  "bad.csv:2: row 0, column 'bounding_box'"
expect_error "NaN in a box" "id,bounding_box\n0,\"[[nan, 1.0, 10.0, 0.6, 1.7, 0.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]\"\n" \
  "non-finite value in box 0"
expect_error "missing column" "id,boxes\n0,$good\n" "no column 'bounding_box'"
expect_error "wrong field count" "id,bounding_box\n0,$good,extra\n" "bad.csv:2: row 0 has 3 fields"
expect_error "unterminated quote" "id,bounding_box\n0,\"[[0.0\n" "unterminated quoted field"
if ! "$bin" predict --weights "$tmp/nonexistent.safetensors" --input "$tmp/tracks.csv" --output "$tmp/x.csv" 2>"$tmp/err" &&
   grep -q "nonexistent.safetensors: cannot open" "$tmp/err"; then ok "missing weights file named"; else bad "missing weights file"; fi

# ---- the 2D task (JAAD): boxes (x, y, w, h) in pixels, crossing probabilities --------
fx=$here/tests/fixtures
ht2=$fx/h96_o16p16_2d_feedback_ht2_f16_used.safetensors    # F16, hardtanh 2 px, saturated
last2d=$fx/h100_o16p16_2d_last_bf16_used.safetensors       # BF16, decoder last_velocity
fb2d=$fx/h21_o16p16_2d_feedback.safetensors                # F32, feedback, limit 100
plain2d=$fx/h21_o16p16_2d_feedback_plain.safetensors       # h21's tensors, no metadata
# Each file's self-test tracks as tools/jaad_to_csv.py writes them (ID '1.0', lists of
# floats, crossing_obs / crossing_true lists, label a float), and its self-test as JSON.
"$py" - "$tmp" "$ht2" "$last2d" "$fb2d" <<'PY'
import csv, json, os, struct, sys
out = sys.argv[1]
for path in sys.argv[2:]:
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        st = json.loads(json.loads(f.read(n))["__metadata__"]["selftest"])
    stem = os.path.basename(path).split("_")[0]
    json.dump(st, open(f"{out}/st_{stem}.json", "w"))
    with open(f"{out}/2d_{stem}.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["ID", "bounding_box", "future_bounding_box", "crossing_obs", "crossing_true", "label"])
        for i, (o, p) in enumerate(zip(st["observed"], st["predicted"])):
            w.writerow([f"{i + 1}.0", str(o), str(p), str([0.0] * len(o)), str([float(i % 2)] * len(p)), f"{i % 2}.0"])
PY
# compare2d <predictions.csv> <selftest.json> <tolerance: 'double' or 'float'>: the columns,
# rows in order, boxes and crossing probabilities within the loader's own self-test bounds
# (1e-9 x max(1, max |predicted|) in double, 2 x PyTorch's float32 error, at least 1e-5,
# in float), probabilities that sum to 1, and predicted_intention = the argmax of the
# row's last step (0 on a tie).
compare2d() {
  "$py" - "$1" "$2" "$3" <<'PY'
import ast, csv, json, sys
rows = list(csv.reader(open(sys.argv[1], newline="")))
st = json.load(open(sys.argv[2]))
mode = sys.argv[3]
assert rows[0] == ["row", "predicted_bounding_box", "predicted_crossing", "predicted_intention"], rows[0]
rows = rows[1:]
assert len(rows) == len(st["predicted"]), (len(rows), len(st["predicted"]))
big = max(abs(x) for t in st["predicted"] for b in t for x in b)
if mode == "double":
    tol_box = tol_p = 1e-9 * max(1.0, big)
else:
    tol_box = 2 * max(st["f32_error"], 1e-5)
    tol_p = 2 * max(st["f32_crossing_error"], 1e-5)
err = perr = 0.0
for i, r in enumerate(rows):
    assert r[0] == str(i), r[0]
    boxes, probs, intention = ast.literal_eval(r[1]), ast.literal_eval(r[2]), r[3]
    assert len(boxes) == len(st["predicted"][i]) and all(len(b) == 4 for b in boxes), "box shape"
    assert len(probs) == len(boxes) and all(len(p) == 2 for p in probs), "crossing shape"
    err = max(err, max(abs(x - y) for b, c in zip(boxes, st["predicted"][i]) for x, y in zip(b, c)))
    perr = max(perr, max(abs(x - y) for b, c in zip(probs, st["crossing"][i]) for x, y in zip(b, c)))
    assert all(abs(p[0] + p[1] - 1) < 1e-6 and min(p) >= 0 for p in probs), "probabilities"
    assert intention == ("1" if probs[-1][1] > probs[-1][0] else "0"), (i, intention, probs[-1])
    ref = st["crossing"][i][-1]
    if abs(ref[1] - ref[0]) > 2 * tol_p:
        assert intention == ("1" if ref[1] > ref[0] else "0"), (i, "intention differs from the self-test's")
print(f"max box error {err:.3g} (tolerance {tol_box:.3g}), crossing error {perr:.3g} (tolerance {tol_p:.3g})")
sys.exit(0 if err <= tol_box and perr <= tol_p else 1)
PY
}
for stem in h96 h100 h21; do
  w=$(ls "$fx/${stem}_o16p16_2d_"*.safetensors | grep -v plain)
  if "$bin" predict --weights "$w" --input "$tmp/2d_$stem.csv" --output "$tmp/2d_${stem}_d.csv" --double 2>/dev/null &&
     compare2d "$tmp/2d_${stem}_d.csv" "$tmp/st_$stem.json" double; then ok "2D $stem: double CLI output equals PyTorch float64"
  else bad "2D $stem: double parity"; fi
  if "$bin" predict --weights "$w" --input "$tmp/2d_$stem.csv" --output "$tmp/2d_${stem}_f.csv" --batch 2 --threads 2 2>/dev/null &&
     compare2d "$tmp/2d_${stem}_f.csv" "$tmp/st_$stem.json" float; then ok "2D $stem: float CLI with batches and threads"
  else bad "2D $stem: float parity"; fi
done

# A plain save_file(state_dict) 2D file: 4-wide tensors are the 2D task (no --task), but
# the horizon must be given; then it is its twin's self-test.
if ! "$bin" predict --weights "$plain2d" --input "$tmp/2d_h21.csv" --output "$tmp/p2d.csv" 2>"$tmp/err" &&
   grep -q "no 'predict' in the metadata: give the horizon (--horizon)" "$tmp/err" && [ ! -e "$tmp/p2d.csv" ]; then
  ok "plain 2D file without --horizon is refused"
else bad "plain 2D file without --horizon: $(cat "$tmp/err")"; fi
if "$bin" predict --weights "$plain2d" --input "$tmp/2d_h21.csv" --output "$tmp/p2d.csv" --horizon 16 --double 2>/dev/null &&
   compare2d "$tmp/p2d.csv" "$tmp/st_h21.json" double; then ok "plain 2D file with --horizon equals its twin's self-test"
else bad "plain 2D file with --horizon"; fi

# max_step_change <predictions.csv>: the largest |box[t+1] - box[t]| over every row and
# component (the clamp, 1-Lipschitz, cannot raise it); max_centre <csv>: max x, max y.
max_step_change() {
  "$py" -c '
import ast, csv, sys
rows = list(csv.DictReader(open(sys.argv[1], newline="")))
print(max(abs(b[k] - a[k]) for r in rows for bs in [ast.literal_eval(r["predicted_bounding_box"])]
          for a, b in zip(bs, bs[1:]) for k in range(4)))' "$1"
}
max_centre() {
  "$py" -c '
import ast, csv, sys
rows = list(csv.DictReader(open(sys.argv[1], newline="")))
bs = [b for r in rows for b in ast.literal_eval(r["predicted_bounding_box"])]
print(max(b[0] for b in bs), max(b[1] for b in bs), min(min(b[0], b[1]) for b in bs))' "$1"
}
le() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a <= b) }'; }
# The saturated fixture: its steps reach its limit of 2 px and no more; raised to 100 the
# velocities are no longer bounded at 2.
m=$(max_step_change "$tmp/2d_h96_d.csv")
if le "$m" 2.000000001 && le 1.999999 "$m"; then ok "hardtanh 2: steps saturate at 2 px ($m)"; else bad "hardtanh 2: max step $m"; fi
"$bin" predict --weights "$ht2" --input "$tmp/2d_h96.csv" --output "$tmp/2d_h96_l100.csv" --double --hardtanh-limit 100 2>/dev/null
m=$(max_step_change "$tmp/2d_h96_l100.csv")
if le 2.05 "$m"; then ok "--hardtanh-limit 100 lifts the file's 2 px bound ($m)"; else bad "--hardtanh-limit 100: max step $m"; fi
m=$(max_step_change "$tmp/2d_h21_d.csv")
"$bin" predict --weights "$fb2d" --input "$tmp/2d_h21.csv" --output "$tmp/2d_h21_l05.csv" --double --hardtanh-limit=0.5 2>/dev/null
m05=$(max_step_change "$tmp/2d_h21_l05.csv")
if le 0.6 "$m" && le "$m05" 0.500000001 && le 0.499999 "$m05"; then ok "--hardtanh-limit 0.5 bounds the steps ($m -> $m05)"
else bad "--hardtanh-limit 0.5: $m -> $m05"; fi
# --image-size: the centres stay in the smaller image (they did not before).
read -r mx my _ <<<"$(max_centre "$tmp/2d_h21_d.csv")"
"$bin" predict --weights "$fb2d" --input "$tmp/2d_h21.csv" --output "$tmp/2d_h21_img.csv" --double --image-size 640x360 2>/dev/null
read -r ix iy imin <<<"$(max_centre "$tmp/2d_h21_img.csv")"
if le 641 "$mx" && le 361 "$my" && le "$ix" 640 && le "$iy" 360 && le 0 "$imin" && le 639.99 "$ix" && le 359.99 "$iy"; then
  ok "--image-size 640x360 clamps the centres to it (max x $mx -> $ix, y $my -> $iy)"
else bad "--image-size 640x360: max x $mx -> $ix, y $my -> $iy, min $imin"; fi

# Tracks observed over another length than the file's 'observe' (16): one warning, a
# full output; refused under --strict, with no output.
"$py" -c '
import csv, sys
rows = list(csv.reader(open(sys.argv[1], newline="")))
w = csv.writer(open(sys.argv[2], "w", newline=""), lineterminator="\n")
w.writerow(rows[0])
import ast
for r in rows[1:]:
    r[1] = str(ast.literal_eval(r[1])[-8:])
    w.writerow(r)' "$tmp/2d_h21.csv" "$tmp/2d_obs8.csv"
if "$bin" predict --weights "$fb2d" --input "$tmp/2d_obs8.csv" --output "$tmp/o8.csv" 2>"$tmp/err" &&
   [ "$(grep -c "^warning: .*2d_obs8\.csv:2: row 0, column 'bounding_box': 8 observed boxes, but the model was trained on 16 (metadata 'observe')" "$tmp/err")" -eq 1 ] &&
   [ "$(grep -c warning "$tmp/err")" -eq 1 ] && [ "$(wc -l < "$tmp/o8.csv")" -eq 6 ]; then ok "8 observed boxes on a 16-box model: one warning"
else bad "observe warning: $(cat "$tmp/err")"; fi
if ! "$bin" predict --weights "$fb2d" --input "$tmp/2d_obs8.csv" --output "$tmp/o8s.csv" --strict 2>"$tmp/err" &&
   grep -q "8 observed boxes, but the model was trained on 16 (metadata 'observe'); refused under --strict" "$tmp/err" &&
   [ ! -e "$tmp/o8s.csv" ]; then ok "--strict refuses another observed length"
else bad "--strict: $(cat "$tmp/err")"; fi
if "$bin" predict --weights "$fb2d" --input "$tmp/2d_h21.csv" --output "$tmp/o16s.csv" --strict 2>"$tmp/err" &&
   ! grep -q warning "$tmp/err"; then ok "--strict with the trained length runs without a warning"; else bad "--strict, 16 boxes: $(cat "$tmp/err")"; fi

# The other task's model or boxes: refused by name, exit 1, no output.
refused() {  # refused <name> <pattern> args...
  local name=$1 pattern=$2
  shift 2
  rm -f "$tmp/r.csv"
  local st=0
  "$bin" predict "$@" --output "$tmp/r.csv" 2>"$tmp/err" || st=$?
  if [ "$st" -eq 1 ] && grep -q -- "$pattern" "$tmp/err" && [ ! -e "$tmp/r.csv" ]; then ok "$name"
  else bad "$name: exit $st: $(cat "$tmp/err")"; fi
}
refused "a 3D model on 2D boxes" "2d_h21\.csv:2: row 0, column 'bounding_box': boxes of 4 numbers (2D), but the model's task 3D_bounding_box-attribute takes 6" \
  --weights "$fixture" --input "$tmp/2d_h21.csv"
refused "a 2D model on 3D boxes" "tracks\.csv:2: row 0, column 'bounding_box': boxes of 6 numbers (3D), but the model's task 2D_bounding_box-intention takes 4" \
  --weights "$fb2d" --input "$tmp/tracks.csv"
refused "a 2D file with --task 3D_bounding_box" "h21_o16p16_2d_feedback\.safetensors: task 3D_bounding_box asked, but the tensors take 4-wide boxes (the 2D task)" \
  --weights "$fb2d" --input "$tmp/2d_h21.csv" --task 3D_bounding_box
refused "a plain 2D file with --task 3D_bounding_box-attribute" "task 3D_bounding_box-attribute asked, but the tensors take 4-wide boxes" \
  --weights "$plain2d" --input "$tmp/2d_h21.csv" --task 3D_bounding_box-attribute --horizon 4
refused "a 2D file with --input-frame last_observed" "the 2D task takes absolute image coordinates only" \
  --weights "$fb2d" --input "$tmp/2d_h21.csv" --input-frame last_observed

finish
