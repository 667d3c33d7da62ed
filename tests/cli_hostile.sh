#!/usr/bin/env bash
# The CLI as a hostile user drives it: crafted weights, malformed CSVs, bad paths and
# options, refused threads and memory, signals and kill -9 mid-run. Each case asserts
# the exit status (1 bad input, 2 usage; never a signal or 3), that the message names
# the input or option, and that no existing file changed. docs/errors.md states the
# contract.
# usage: tests/cli_hostile.sh path/to/bboxpred
set -uo pipefail
source "$(dirname "$0")/cli_lib.sh"
cc=${CC:-cc}

fixture=$here/tests/fixtures/h96_o4p4_attr_last.safetensors
cp "$fixture" "$tmp/w.safetensors"
# The self-test tracks as a tracks CSV, and a sentinel output that must survive.
"$py" - "$fixture" "$tmp" <<'PY'
import json, struct, sys
path, out = sys.argv[1], sys.argv[2]
with open(path, "rb") as f:
    n = struct.unpack("<Q", f.read(8))[0]
st = json.loads(json.loads(open(path, "rb").read()[8:8 + n])["__metadata__"]["selftest"])
with open(f"{out}/tracks.csv", "w") as f:
    f.write(",bounding_box,future_bounding_box\n")
    for i, (o, p) in enumerate(zip(st["observed"], st["predicted"])):
        f.write(f'{i},"{o}","{p}"\n')
PY
echo sentinel > "$tmp/out.csv"
snapshot() { (cd "$tmp" && find . -type f ! -name '*.err' -print0 | sort -z | xargs -0 sha256sum); }

# check <name> <status> <pattern> -- args...: runs bboxpred, asserts the status, the
# message (unless it is empty), and that every file in $tmp is as before.
check() {
  local name=$1 want=$2 pattern=$3
  shift 4
  local before after st
  before=$(snapshot)
  "$bin" "$@" >"$tmp/stdout.err" 2>"$tmp/stderr.err"
  st=$?
  after=$(snapshot)
  if [ "$st" -ne "$want" ]; then bad "$name: exit $st, expected $want: $(head -c 300 "$tmp/stderr.err")"; return; fi
  if [ -n "$pattern" ] && ! grep -qE -- "$pattern" "$tmp/stderr.err"; then bad "$name: stderr does not match '$pattern': $(head -c 300 "$tmp/stderr.err")"; return; fi
  if [ "$before" != "$after" ]; then bad "$name: files changed: $(diff <(echo "$before") <(echo "$after") | head -5)"; return; fi
  ok "$name"
}
predict() { echo predict --weights "$1" --input "$2" --output "$3"; }

# --- crafted weights files -------------------------------------------------------
craft() {  # craft <name> <python editing h (header dict) and d (data bytes)>
  "$py" - "$fixture" "$tmp/$1.safetensors" "$2" <<'PY'
import json, struct, sys
src, dst, code = sys.argv[1:4]
b = open(src, "rb").read()
n = struct.unpack("<Q", b[:8])[0]
h, d = json.loads(b[8:8 + n]), b[8 + n:]
m = h["__metadata__"]
st = json.loads(m["selftest"])
raw = None
exec(code)
m["selftest"] = json.dumps(st) if not isinstance(st, str) else st
if raw is None:
    hb = json.dumps(h).encode()
    hb += b" " * (-len(hb) % 8)
    raw = struct.pack("<Q", len(hb)) + hb + d
open(dst, "wb").write(raw)
PY
}
craft truncated 'raw = b[: len(b) // 2]'
craft hugeheader 'raw = struct.pack("<Q", 1 << 62) + b[8:]'
craft header17m 'raw = struct.pack("<Q", 17 << 20) + b[8:] + b" " * (17 << 20)'
craft dtype 'h["fc_speed.bias"]["dtype"] = "I64"'
craft nan 'import array; a = array.array("f", d[h["fc_speed.weight"]["data_offsets"][0]:][:8]); a[1] = float("nan"); s = h["fc_speed.weight"]["data_offsets"][0]; d = d[:s] + a.tobytes() + d[s + 8:]'
craft shape 'h["fc_speed.bias"]["shape"] = [3, 2]'
craft hidden 'm["hidden_size"] = "512"'
craft contradict 'm["task"] = "3D_bounding_box"'
craft notask 'del m["task"]'
craft f32string 'st["f32_error"] = "0.1"'
craft f32null 'st["f32_attr_error"] = None'
craft f32bool 'st["f32_error"] = True'
craft predicthuge 'm["predict"] = "3000000"; del m["selftest"]; st = ""'
craft predict1e12 'm["predict"] = "1000000000000"; del m["selftest"]; st = ""'
for w in truncated hugeheader header17m dtype nan shape hidden contradict f32string f32null f32bool predicthuge predict1e12; do
  check "weights: $w" 1 "$w\.safetensors" -- $(predict "$tmp/$w.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
done
if "$bin" $(predict "$tmp/notask.safetensors" "$tmp/tracks.csv" "$tmp/new.csv") --task 3D_bounding_box 2>/dev/null &&
   head -1 "$tmp/new.csv" | grep -qx 'row,predicted_bounding_box'; then
  ok "weights: self-test attributes with --task 3D_bounding_box runs the box task"
else
  bad "weights: self-test attributes with --task 3D_bounding_box"
fi
rm -f "$tmp/new.csv"
# Every later check hashes the files of $tmp: hashing these each time was most of this
# suite's time.
for w in truncated hugeheader header17m dtype nan shape hidden contradict notask f32string f32null f32bool predicthuge predict1e12; do
  rm -f "$tmp/$w.safetensors"
done
check "weights: a directory" 1 "is a directory" -- $(predict "$tmp" "$tmp/tracks.csv" "$tmp/out.csv")
mkfifo "$tmp/fifo.pipe"
check "weights: a FIFO does not block" 1 "not a regular file" -- $(predict "$tmp/fifo.pipe" "$tmp/tracks.csv" "$tmp/out.csv")
rm -f "$tmp/fifo.pipe"

# --- malformed CSVs ----------------------------------------------------------------
good='"[[0.0, 1.0, 10.0, 0.6, 1.7, 0.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]"'
printf ',bounding_box\n' > "$tmp/header.csv"
check "csv: header only" 1 "header\.csv: no data rows" -- $(predict "$tmp/w.safetensors" "$tmp/header.csv" "$tmp/out.csv")
: > "$tmp/empty.csv"
check "csv: empty" 1 "empty\.csv: empty file" -- $(predict "$tmp/w.safetensors" "$tmp/empty.csv" "$tmp/out.csv")
check "csv: a directory" 1 "is a directory" -- $(predict "$tmp/w.safetensors" "$tmp" "$tmp/out.csv")
check "csv: missing" 1 "missing\.csv: cannot open" -- $(predict "$tmp/w.safetensors" "$tmp/missing.csv" "$tmp/out.csv")
printf ',bounding_box\n0,"[[1e300, 1.0, 10.0, 0.6, 1.7, 0.7], [0.1, 1.0, 10.1, 0.6, 1.7, 0.7]]"\n' > "$tmp/big.csv"
check "csv: 1e300 in float mode" 1 "big\.csv:2: row 0, column 'bounding_box': value out of range of float" -- \
  $(predict "$tmp/w.safetensors" "$tmp/big.csv" "$tmp/out.csv")
"$bin" $(predict "$tmp/w.safetensors" "$tmp/big.csv" "$tmp/big_out.csv") --double 2>"$tmp/stderr.err"
st=$?
if { [ $st -eq 0 ] && ! grep -qiE 'nan|inf' "$tmp/big_out.csv"; } || { [ $st -eq 1 ] && grep -q "row 0: the prediction overflows" "$tmp/stderr.err"; }; then
  ok "csv: 1e300 in double mode: finite boxes or the row named"
else
  bad "csv: 1e300 in double mode: exit $st $(cat "$tmp/stderr.err")"
fi
rm -f "$tmp/big_out.csv"
# Finite weights whose velocities (3e38 m per step) overflow float positions: the row is
# named, no "inf" written.
craft overflow 'import array; s, e = h["fc_speed.bias"]["data_offsets"]; d = d[:s] + array.array("f", [3e38] * 6).tobytes() + d[e:]; del m["selftest"]; st = ""'
check "weights that overflow float: the row named" 1 "tracks\.csv: row 0: the prediction overflows" -- \
  $(predict "$tmp/overflow.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
printf ',bounding_box\n0,"[[0.0, 1.0, 10.0' > "$tmp/cut.csv"
check "csv: truncated inside a quoted cell" 1 "cut\.csv:2: unterminated quoted field" -- \
  $(predict "$tmp/w.safetensors" "$tmp/cut.csv" "$tmp/out.csv")
printf ',bounding_box\n0,%s\n1,"[[0.0, 1.0, 10.0, 0.6, 1.7, 0.7]]"\n' "$good" > "$tmp/short.csv"
check "csv: a track of one box" 1 "short\.csv:3: row 1" -- $(predict "$tmp/w.safetensors" "$tmp/short.csv" "$tmp/out.csv")
"$py" -c "import sys; open(sys.argv[1], 'w').write(',bounding_box\n0,\"' + '[' * (17 << 20) + '\"\n')" "$tmp/longline.csv"
check "csv: a 17 MB record" 1 "longline\.csv:2: record longer than" -- $(predict "$tmp/w.safetensors" "$tmp/longline.csv" "$tmp/out.csv")
rm -f "$tmp/longline.csv"
printf ',bounding_box,future_bounding_box\n0,"[[1e300, 0, 10, 1, 1, 1], [1e300, 0, 10, 1, 1, 1]]","[[-1e300, 0, 10, 1, 1, 1]]"\n' > "$tmp/far.csv"
check "evaluate: 1e300 gives finite metrics, no NaN" 0 "" -- evaluate --input "$tmp/far.csv" --baseline constant-velocity --json
if grep -qE 'nan|null|inf' "$tmp/stdout.err"; then bad "evaluate 1e300: $(cat "$tmp/stdout.err" | tr -d '\n' | head -c 200)"; else ok "evaluate 1e300: no nan, null or inf"; fi
printf ',bounding_box,future_bounding_box\n0,"[[0, 0, 10, 1, 1, 1], [0, 0, 10, 1, 1, 1]]","[[0, 0, 10, 1, 1, 1], [0, 0, 10, 1, 1, 1]]"\n1,"[[-1.5e308, 0, 10, 1, 1, 1], [1.5e308, 0, 10, 1, 1, 1]]","[[0, 0, 10, 1, 1, 1], [0, 0, 10, 1, 1, 1]]"\n' > "$tmp/fast.csv"
check "evaluate: a constant-velocity extrapolation beyond double: the row named" 1 "fast\.csv: row 1: constant-velocity: the extrapolation overflows" -- evaluate --input "$tmp/fast.csv" --baseline constant-velocity
check "evaluate: header only" 1 "header\.csv.*no data rows|no column" -- evaluate --input "$tmp/header.csv" --baseline zero-velocity
check "evaluate: a directory" 1 "is a directory" -- evaluate --input "$tmp" --baseline zero-velocity
# A column a command reads, named twice, is refused: the first would be read, the other ignored.
printf ',bounding_box,future_bounding_box,bounding_box\n0,%s,%s,%s\n' "$good" "$good" "$good" > "$tmp/twobox.csv"
check "predict: a header naming bounding_box twice" 1 "twobox\.csv: the header names column 'bounding_box' more than once" -- \
  $(predict "$tmp/w.safetensors" "$tmp/twobox.csv" "$tmp/out.csv")
check "evaluate: a header naming bounding_box twice" 1 "twobox\.csv: the header names column 'bounding_box' more than once" -- \
  evaluate --input "$tmp/twobox.csv" --baseline zero-velocity
printf ',bounding_box,future_bounding_box,future_bounding_box\n0,%s,%s,%s\n' "$good" "$good" "$good" > "$tmp/twofut.csv"
check "evaluate: a header naming future_bounding_box twice" 1 "twofut\.csv: the header names column 'future_bounding_box' more than once" -- \
  evaluate --input "$tmp/twofut.csv" --baseline zero-velocity
printf 'row,predicted_bounding_box,predicted_bounding_box\n0,%s,%s\n' "$good" "$good" > "$tmp/twopred.csv"
printf ',bounding_box,future_bounding_box\n0,%s,%s\n' "$good" "$good" > "$tmp/onetrack.csv"
check "evaluate: predictions naming predicted_bounding_box twice" 1 "twopred\.csv: the header names column 'predicted_bounding_box' more than once" -- \
  evaluate --input "$tmp/onetrack.csv" --predictions "$tmp/twopred.csv"
rm -f "$tmp/twobox.csv" "$tmp/twofut.csv" "$tmp/twopred.csv" "$tmp/onetrack.csv"

printf '\xef\xbb\xbf' > "$tmp/bom.csv"; cat "$tmp/tracks.csv" >> "$tmp/bom.csv"
if "$bin" $(predict "$tmp/w.safetensors" "$tmp/bom.csv" "$tmp/bom_out.csv") 2>/dev/null; then ok "csv: a UTF-8 byte-order mark is ignored"; else bad "csv: BOM"; fi
rm -f "$tmp/bom_out.csv" "$tmp/bom.csv"
mkfifo "$tmp/in.pipe"
check "csv: a FIFO without a writer does not block" 1 "in\.pipe: empty file" -- $(predict "$tmp/w.safetensors" "$tmp/in.pipe" "$tmp/out.csv")
rm -f "$tmp/in.pipe"
"$py" -c "
import sys
rows = open(sys.argv[1]).read().splitlines()
big = '[' + ', '.join(['[0.0, 1.0, 10.0, 0.6, 1.7, 0.7]'] * 1001) + ']'
open(sys.argv[2], 'w').write(rows[0] + '\n0,\"' + big + '\",\"' + big + '\"\n')" "$tmp/tracks.csv" "$tmp/long.csv"
check "evaluate: a track over Limits::maxSteps" 1 "long\.csv:2: row 0, column 'bounding_box': 1001 entries exceed the limit of 1000" -- \
  evaluate --input "$tmp/long.csv" --baseline zero-velocity
rm -f "$tmp/long.csv"
cp "$tmp/tracks.csv" "$tmp/"$'bad\xff'.csv
check "evaluate --json: a file name that is not UTF-8" 0 "" -- evaluate --input "$tmp/"$'bad\xff'.csv --baseline zero-velocity --json
rm -f "$tmp/"$'bad\xff'.csv
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/p.csv") 2>/dev/null
(head -1 "$tmp/p.csv"; tail -n +2 "$tmp/p.csv" | tac) > "$tmp/p_rev.csv"
check "evaluate: predictions in another row order" 1 "p_rev\.csv:2: row 0, column 'row': '4', expected 0" -- \
  evaluate --input "$tmp/tracks.csv" --predictions "$tmp/p_rev.csv"
rm -f "$tmp/p.csv" "$tmp/p_rev.csv"
"$py" -c "import struct; f = open('$tmp/sparse.safetensors', 'wb'); f.write(struct.pack('<Q', 1 << 40)); f.truncate(8 << 30)"
/usr/bin/time -f 'rss %M' -o "$tmp/rss" "$bin" $(predict "$tmp/sparse.safetensors" "$tmp/tracks.csv" "$tmp/out.csv") 2>"$tmp/stderr.err"
if grep -q "Limits::maxHeaderBytes" "$tmp/stderr.err" && [ "$(awk '/^rss/ {print $2}' "$tmp/rss")" -lt 100000 ]; then ok "an 8 GB sparse file with a bogus header length: refused unread"
else bad "sparse weights: rss $(cat "$tmp/rss") kB $(cat "$tmp/stderr.err")"; fi
rm -f "$tmp/sparse.safetensors"
# evaluate and plot keep no more cell text than predict: 16 rows of 4 MB ID cells (64
# MB), matched against a predictions file with the same IDs, stay within predict's
# memory on the same input plus a few records.
"$py" - "$tmp/tracks.csv" "$tmp/bigid.csv" "$tmp/bigid_p.csv" <<'PY'
import csv, sys
src, dst, pred = sys.argv[1:4]
rows = list(csv.reader(open(src, newline="")))[1:]
with open(dst, "w", newline="") as f, open(pred, "w", newline="") as g:
    w, v = csv.writer(f, lineterminator="\n"), csv.writer(g, lineterminator="\n")
    w.writerow(["ID", "bounding_box", "future_bounding_box"])
    v.writerow(["ID", "row", "predicted_bounding_box"])
    for i in range(16):
        r = rows[i % len(rows)]
        ident = str(i) + "x" * (4 << 20)
        w.writerow([ident, r[1], r[2]])
        v.writerow([ident, i, r[2]])
PY
rss() { /usr/bin/time -f 'rss %M' -o "$tmp/rss" "$bin" "$@" >/dev/null 2>"$tmp/stderr.err"; echo "$? $(awk '/^rss/ {print $2}' "$tmp/rss")"; }
read -r pst prss <<<"$(rss predict --weights "$tmp/w.safetensors" --input "$tmp/bigid.csv" --output "$tmp/bigid_out.csv")"
read -r est erss <<<"$(rss evaluate --input "$tmp/bigid.csv" --predictions "$tmp/bigid_p.csv")"
read -r lst lrss <<<"$(rss plot --input "$tmp/bigid.csv" --predictions "$tmp/bigid_p.csv" --rows 0-15 --output "$tmp/bigid.svg")"
if [ "$pst" -eq 0 ] && [ "$est" -eq 0 ] && [ "$lst" -eq 0 ] && [ "$erss" -lt $((prss + 24000)) ] && [ "$lrss" -lt $((prss + 24000)) ]; then
  ok "evaluate and plot of 4 MB ID cells: ${erss} and ${lrss} kB, predict ${prss} kB"
else
  bad "4 MB ID cells: predict $pst ${prss} kB, evaluate $est ${erss} kB, plot $lst ${lrss} kB: $(head -c 300 "$tmp/stderr.err")"
fi
rm -f "$tmp/bigid.csv" "$tmp/bigid_p.csv" "$tmp/bigid_out.csv" "$tmp/bigid.svg" "$tmp/rss"
craft deepjson 'st = "[" * 1000000'
check "weights: a self-test nested a million deep" 1 "deepjson\.safetensors: metadata 'selftest': JSON nested deeper" -- \
  $(predict "$tmp/deepjson.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
craft stlong 'st["observed"][0] = st["observed"][0] * 1000'
check "weights: a self-test track longer than the others" 1 "stlong\.safetensors: metadata 'selftest': 'observed' steps = 4000 exceeds" -- \
  $(predict "$tmp/stlong.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
craft stpred0 'st["predicted"] = [[] for _ in st["predicted"]]'
check "weights: a self-test with empty predictions names the file" 1 "stpred0\.safetensors: metadata 'selftest'" -- \
  $(predict "$tmp/stpred0.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
rm -f "$tmp"/deepjson.safetensors "$tmp"/stlong.safetensors "$tmp"/stpred0.safetensors

# plot: degenerate boxes (sizes 0) warn, the first ten in full and then their count.
"$py" - "$tmp/flat.csv" <<'PY'
import sys
box = lambda t: [float(t), 0.0, 1.0, 0.0, 0.0, 0.0]
with open(sys.argv[1], "w") as f:
    f.write("bounding_box,future_bounding_box\n")
    for _ in range(3):
        f.write('"%s","%s"\n' % ([box(t) for t in range(8)], [box(t) for t in range(8, 20)]))
PY
# 3 rows of 8 observed, 12 true and 12 predicted boxes: 96 warnings.
"$bin" plot --input "$tmp/flat.csv" --baseline zero-velocity --output "$tmp/flat.svg" 2>"$tmp/stderr.err"
n=$(grep -c "box (a size <= 0), drawn without area" "$tmp/stderr.err")
if [ "$n" -eq 10 ] && grep -qx "warning: \.\.\. and 86 more degenerate boxes" "$tmp/stderr.err"; then
  ok "plot: degenerate-box warnings capped at 10, the rest counted"
else
  bad "plot: degenerate-box warnings: $n lines: $(tail -2 "$tmp/stderr.err")"
fi
rm -f "$tmp/flat.csv" "$tmp/flat.svg"

# --- options -------------------------------------------------------------------------
base=$(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
check "option: --batch 1e12" 2 "--batch: 1000000000000 exceeds the limit" -- $base --batch 1000000000000
check "option: --threads 1e12" 2 "--threads: 1000000000000 exceeds the limit" -- $base --threads 1000000000000
check "option: --batch 1e99 (overflow)" 2 "--batch: 99999999999999999999999 exceeds the limit" -- $base --batch 99999999999999999999999
check "option: --batch -1" 2 "--batch: wants a positive integer" -- $base --batch -1
check "option: --horizon 0" 2 "--horizon: wants a positive integer" -- $base --horizon 0
check "option: --horizon 1e6" 2 "--horizon: 1000000 exceeds" -- $base --horizon 1000000
check "option: --task bogus" 2 "unknown task 'bogus'" -- $base --task bogus
check "option: unknown" 2 "not expected: --frobnicate" -- $base --frobnicate
check "option: missing value" 2 "--batch: 1 required N missing" -- $base --batch
check "option: empty value" 2 "--output: needs a non-empty value" -- predict --weights "$tmp/w.safetensors" --input "$tmp/tracks.csv" --output ""
check "option: --batch=0" 2 "--batch: wants a positive integer, not '0'" -- $base --batch=0
check "option: given twice" 2 "--kernel" -- $base --kernel baseline --kernel avx2
check "bench: --hidden with --weights" 2 "--weights excludes --hidden" -- bench --weights "$tmp/w.safetensors" --hidden 8
check "option: --input-frame bogus" 2 "--input-frame: bogus not in" -- $base --input-frame bogus
check "option: --batch ' 8' (a sign or a space)" 2 "--batch: wants a positive integer, not ' 8'" -- $base --batch ' 8'
check "option: --weights= (empty, not the next argument)" 2 "--weights: needs a non-empty value" -- predict --weights= --input "$tmp/tracks.csv" --output "$tmp/out.csv"
check "evaluate: --bf16 with a baseline" 2 "--bf16 applies only to --weights" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --bf16
check "evaluate: --window without constant velocity" 2 "--window applies only to --baseline constant-velocity" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --window 2
check "an escape sequence in an option value is not echoed" 2 "1\?\[31m" -- plot --input "$tmp/tracks.csv" --baseline zero-velocity --rows $'1\e[31m' --output "$tmp/x.svg"
if grep -q $'\e' "$tmp/stderr.err"; then bad "an ESC byte reached stderr"; else ok "no ESC byte on stderr"; fi
check "an escape sequence in a file name is not echoed" 1 "no\?\[31msuch" -- predict --weights "$tmp/w.safetensors" --input $'/nonexistent/no\e[31msuch' --output "$tmp/x.csv"
if grep -q $'\e' "$tmp/stderr.err"; then bad "an ESC byte reached stderr"; else ok "no ESC byte on stderr"; fi
check "a flag given twice" 2 "usage error: --json: given 2 times \(once at most\)$" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --json --json
check "bench: --strict without --weights" 2 "--strict applies only to --weights" -- bench --hidden 8 --strict
check "bench: --strict with another --observe than the file's" 1 "--observe: 7 observed boxes, but the model was trained on 4 \(metadata 'observe'\); refused under --strict" -- bench --weights "$tmp/w.safetensors" --observe 7 --strict --batch 1 --seconds 1
check "bench: --observe 1" 2 "--observe: 1 is below the least value, 2" -- bench --hidden 8 --observe 1
check "option: --bf16 with --double" 2 "--bf16 and --double" -- $base --bf16 --double
check "option: --int8 with --double" 2 "--int8 and --double" -- $base --int8 --double
check "option: --int8 with --bf16" 2 "--bf16 and --int8" -- $base --int8 --bf16
check "option: a value given three times" 2 "usage error: --batch: given 3 times \(once at most\)$" -- $base --batch 2 --batch 3 --batch 4
check "evaluate: --int8 with a baseline" 2 "--int8 applies only to --weights" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --int8
check "option: workspaces over the memory budget" 2 "--batch 65536 with --threads 16 needs .* over the limit" -- $base --batch 65536 --threads 16
check "evaluate: --bf16 with --double" 2 "--bf16 and --double" -- evaluate --input "$tmp/tracks.csv" --weights "$tmp/w.safetensors" --bf16 --double
check "evaluate: --task bogus" 2 "unknown task 'bogus'" -- evaluate --input "$tmp/tracks.csv" --weights "$tmp/w.safetensors" --task bogus
check "predict --help" 0 "" -- predict --help
grep -q "Usage: bboxpred predict" "$tmp/stdout.err" && ok "predict --help prints the usage" || bad "predict --help output"
check "--version" 0 "" -- --version
grep -qE "^bboxpred [0-9]+\.[0-9]+\.[0-9]+$" "$tmp/stdout.err" && ok "--version prints the version" || bad "--version output: $(cat "$tmp/stdout.err")"
check "predict --version: a usage error saying where --version goes" 2 "usage error: --version is an option of bboxpred itself" -- predict --version
# --output /dev/stdout with standard output appended to a file resolves to that file:
# replacing it would lose what it held, so it is refused, as for stderr and stdin.
echo kept >"$tmp/log.txt"
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" /dev/stdout) >>"$tmp/log.txt" 2>"$tmp/stderr.err"
st=$?
if [ $st -eq 1 ] && [ "$(cat "$tmp/log.txt")" = kept ] && grep -q "/dev/stdout: is the file open as this process's standard output" "$tmp/stderr.err"; then
  ok "--output /dev/stdout appended to a file: refused, the file kept"
else
  bad "--output /dev/stdout appended to a file: exit $st, file '$(head -c 100 "$tmp/log.txt")', $(head -c 300 "$tmp/stderr.err")"
fi
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/log.txt") 2>>"$tmp/log.txt"
st=$?
if [ $st -eq 1 ] && head -1 "$tmp/log.txt" | grep -qx kept; then
  ok "--output the file standard error appends to: refused, the file kept"
else
  bad "--output the stderr file: exit $st, file '$(head -c 200 "$tmp/log.txt")'"
fi
# `> out.csv` (truncated, not appended to) holds nothing to lose: written as a file.
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" /dev/stdout) >"$tmp/std.csv" 2>"$tmp/stderr.err"
st=$?
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/direct.csv") 2>/dev/null
if [ $st -eq 0 ] && [ -s "$tmp/std.csv" ] && cmp -s "$tmp/std.csv" "$tmp/direct.csv"; then
  ok "--output /dev/stdout > file: the file written, as by name"
else
  bad "--output /dev/stdout > file: exit $st, $(head -c 300 "$tmp/stderr.err")"
fi
rm -f "$tmp/std.csv" "$tmp/direct.csv" "$tmp/log.txt"
# --output naming the file standard input is redirected from (/dev/stdin,
# /proc/self/fd/0, or its own name) would replace an input: refused, the file kept.
cp "$tmp/tracks.csv" "$tmp/stdin.csv"
for o in /dev/stdin /proc/self/fd/0 "$tmp/stdin.csv"; do
  "$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$o") <"$tmp/stdin.csv" 2>"$tmp/stderr.err"
  st=$?
  if [ $st -eq 1 ] && cmp -s "$tmp/stdin.csv" "$tmp/tracks.csv" && grep -q "is the file open as this process's standard input" "$tmp/stderr.err"; then
    ok "--output $o with standard input from that file: refused, the file kept"
  else
    bad "--output $o < file: exit $st, $(head -c 300 "$tmp/stderr.err")"
  fi
done
# Standard output read-write on a file that holds data (1<>): refused as well.
cp "$tmp/tracks.csv" "$tmp/rw.csv"
"$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" /dev/stdout) 1<>"$tmp/rw.csv" 2>"$tmp/stderr.err"
st=$?
if [ $st -eq 1 ] && cmp -s "$tmp/rw.csv" "$tmp/tracks.csv"; then ok "--output /dev/stdout 1<> a file with data: refused, the file kept"
else bad "--output /dev/stdout 1<> file: exit $st, $(head -c 300 "$tmp/stderr.err")"; fi
rm -f "$tmp/stdin.csv" "$tmp/rw.csv"
# Escape sequences in file names reach no terminal: warnings and the success summary
# show them as '?', as error lines do (ESC, and U+009B, the 8-bit CSI, in UTF-8).
esc=$'\e]0;owned\a\e[31m\xc2\x9b2J'
"$py" -c "
import sys
rows = open(sys.argv[1]).read().splitlines()
open(sys.argv[2], 'w').write(rows[0] + '\n' + '\n'.join(r.replace('], [', '], [0.0, 1.0, 10.0, 0.6, 1.7, 0.7], [', 1) for r in rows[1:]) + '\n')" \
  "$tmp/tracks.csv" "$tmp/obs5$esc.csv"
"$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/obs5$esc.csv" --output "$tmp/o$esc.csv" 2>"$tmp/stderr.err"
st=$?
if [ $st -eq 0 ] && grep -q "^warning: .*obs5?]0;owned?" "$tmp/stderr.err" && grep -q "^bboxpred predict: .* -> .*o?]0;owned?" "$tmp/stderr.err" &&
   ! grep -q $'\e' "$tmp/stderr.err" && ! grep -q $'\a' "$tmp/stderr.err" && ! grep -q $'\xc2\x9b' "$tmp/stderr.err"; then
  ok "escape sequences in file names: warning and summary lines show '?'"
else
  bad "escape sequences on stderr: exit $st, $(od -c "$tmp/stderr.err" | head -5)"
fi
"$bin" plot --input "$tmp/obs5$esc.csv" --baseline zero-velocity --output "$tmp/p$esc.svg" 2>"$tmp/stderr.err"
if grep -q "^bboxpred plot: .*p?]0;owned?" "$tmp/stderr.err" && ! grep -q $'\e' "$tmp/stderr.err"; then ok "plot: the summary shows escapes as '?'"
else bad "plot summary: $(od -c "$tmp/stderr.err" | head -3)"; fi
"$bin" evaluate --input "$tmp/obs5$esc.csv" --baseline zero-velocity >"$tmp/stdout.err" 2>&1
if ! grep -q $'\e' "$tmp/stdout.err"; then ok "evaluate: the table shows escapes as '?'"; else bad "evaluate table: an ESC byte"; fi
rm -f "$tmp/obs5$esc.csv" "$tmp/o$esc.csv" "$tmp/p$esc.svg"
# A replaced setuid or setgid file is the output of another program: those bits go.
for mode in 4755 2775; do
  echo sentinel > "$tmp/suid.csv"; chmod $mode "$tmp/suid.csv"
  "$bin" $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/suid.csv") 2>/dev/null
  m=$(stat -c %a "$tmp/suid.csv")
  [ "$m" = "${mode#?}" ] && ok "a replaced file of mode $mode gets $m" || bad "a replaced file of mode $mode got $m"
done
rm -f "$tmp/suid.csv"
# As an unprivileged user in a world-writable directory, another user's 0644 file is
# not replaced: renaming over it needs only the directory's permission.
if [ "$(id -u)" -eq 0 ] && command -v setpriv >/dev/null && id nobody >/dev/null 2>&1; then
  ww=$(mktemp -d)
  chmod 0777 "$ww"
  cp "$bin" "$tmp/w.safetensors" "$tmp/tracks.csv" "$ww/"
  chmod 0755 "$ww/bboxpred"; chmod 0644 "$ww/w.safetensors" "$ww/tracks.csv"
  echo theirs > "$ww/theirs.csv"; chmod 0644 "$ww/theirs.csv"
  for sticky in "" t; do
    [ -n "$sticky" ] && chmod +t "$ww"
    setpriv --reuid="$(id -u nobody)" --regid="$(id -g nobody)" --clear-groups \
      "$ww/bboxpred" predict --weights "$ww/w.safetensors" --input "$ww/tracks.csv" --output "$ww/theirs.csv" 2>"$tmp/stderr.err"
    st=$?
    if [ $st -eq 1 ] && [ "$(cat "$ww/theirs.csv")" = theirs ] && [ "$(stat -c %U "$ww/theirs.csv")" = root ] &&
       grep -q "theirs\.csv: exists and is not writable by this user" "$tmp/stderr.err" && [ -z "$(ls -A "$ww" | grep '\.tmp$')" ]; then
      ok "another user's 0644 file in a world-writable${sticky:+ sticky} directory: refused, kept"
    else
      bad "another user's file${sticky:+ (sticky)}: exit $st, '$(head -c 40 "$ww/theirs.csv")', $(head -c 300 "$tmp/stderr.err")"
    fi
  done
  # Their own new file is written as usual.
  setpriv --reuid="$(id -u nobody)" --regid="$(id -g nobody)" --clear-groups \
    "$ww/bboxpred" predict --weights "$ww/w.safetensors" --input "$ww/tracks.csv" --output "$ww/mine.csv" 2>"$tmp/stderr.err" &&
    ok "an unprivileged user's own output is written" || bad "unprivileged output: $(cat "$tmp/stderr.err")"
  rm -rf "$ww"
else
  echo "skip an unprivileged user replacing another's file: needs root, setpriv and the user nobody"
fi
check "bench: --hidden 1e9" 2 "--hidden: 1000000000 exceeds" -- bench --hidden 1000000000
# bench keeps its budget: a call longer than --seconds is refused before it runs, and
# its inputs and outputs count against the workspace limit with the workspaces.
start=$SECONDS
check "bench: one call longer than --seconds" 2 "usage error: --batch 4096, --observe 1000 and horizon 1000: one call takes about .* s on this machine, over --seconds 1" -- \
  bench --seconds 1 --batch 4096 --observe 1000 --horizon 1000
[ $((SECONDS - start)) -le 10 ] && ok "bench: refused within 10 s" || bad "bench: the refusal took $((SECONDS - start)) s"
check "bench: buffers over the workspace limit" 2 "usage error: --batch 65536 with --threads 1, --observe 1000 and horizon 1000 needs .* MiB of workspaces and buffers" -- \
  bench --seconds 1 --batch 65536 --observe 1000 --horizon 1000
start=$SECONDS
check "bench: --seconds 1 on a long track of a small model" 0 "" -- bench --hidden 16 --seconds 1 --batch 16 --observe 100 --horizon 100
[ $((SECONDS - start)) -le 6 ] && ok "bench --seconds 1: done within 6 s" || bad "bench --seconds 1 took $((SECONDS - start)) s"
# --no-self-test: loads a file whose self-test fails, with a warning; only with --weights.
craft stbad 'st["predicted"][0][0][0] += 1.0'
check "weights: a failing self-test" 1 "stbad\.safetensors: self-test FAILED" -- $(predict "$tmp/stbad.safetensors" "$tmp/tracks.csv" "$tmp/out.csv")
"$bin" $(predict "$tmp/stbad.safetensors" "$tmp/tracks.csv" "$tmp/nst.csv") --no-self-test 2>"$tmp/stderr.err"
st=$?
if [ $st -eq 0 ] && [ -s "$tmp/nst.csv" ] && grep -q "^warning: .*stbad\.safetensors: --no-self-test: its self-test was not run" "$tmp/stderr.err"; then
  ok "--no-self-test: loads, with a warning"
else
  bad "--no-self-test: exit $st, $(cat "$tmp/stderr.err")"
fi
for cmd in "evaluate --input $tmp/tracks.csv --weights $tmp/stbad.safetensors" "bench --weights $tmp/stbad.safetensors --batch 1 --seconds 1" \
           "plot --input $tmp/tracks.csv --weights $tmp/stbad.safetensors --output $tmp/nst.svg"; do
  "$bin" $cmd --no-self-test >/dev/null 2>"$tmp/stderr.err" && grep -q "^warning: .*--no-self-test" "$tmp/stderr.err" &&
    ok "${cmd%% *} --no-self-test: runs, with a warning" || bad "${cmd%% *} --no-self-test: $(cat "$tmp/stderr.err")"
done
rm -f "$tmp/stbad.safetensors" "$tmp/nst.csv" "$tmp/nst.svg"
check "bench: --no-self-test without --weights" 2 "--no-self-test applies only to --weights" -- bench --hidden 8 --no-self-test
check "evaluate: --no-self-test with a baseline" 2 "--no-self-test applies only to --weights" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --no-self-test
# A file without a self-test, in BF16 or int8: nothing checks the reduced form: a
# warning, refused under --strict.
craft noself 'del m["selftest"]; st = ""'
for form in bf16 int8; do
  "$bin" $(predict "$tmp/noself.safetensors" "$tmp/tracks.csv" "$tmp/ns.csv") --$form 2>"$tmp/stderr.err"
  st=$?
  if [ $st -eq 0 ] && grep -q "^warning: .*noself\.safetensors: no self-test, so nothing checks its $([ $form = bf16 ] && echo BF16 || echo int8) weights (--strict refuses)" "$tmp/stderr.err"; then
    ok "--$form on a file without a self-test: a warning"
  else
    bad "--$form without a self-test: exit $st, $(cat "$tmp/stderr.err")"
  fi
  rm -f "$tmp/ns.csv"
  check "--$form --strict on a file without a self-test: refused" 1 "noself\.safetensors: no self-test, so nothing checks its .* weights; refused under --strict" -- \
    $(predict "$tmp/noself.safetensors" "$tmp/tracks.csv" "$tmp/out.csv") --$form --strict
done
"$bin" $(predict "$tmp/noself.safetensors" "$tmp/tracks.csv" "$tmp/ns.csv") 2>"$tmp/stderr.err"
grep -q warning "$tmp/stderr.err" && bad "float without a self-test warned: $(cat "$tmp/stderr.err")" || ok "float weights without a self-test: no warning"
rm -f "$tmp/noself.safetensors" "$tmp/ns.csv"
check "bench: --seconds 1e9" 2 "--seconds: 1000000000 exceeds" -- bench --seconds 1000000000
check "evaluate: --horizon 1e6" 2 "--horizon: 1000000 exceeds" -- evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --horizon 1000000
check "option: --kernel bogus" 2 "--kernel = 'bogus': unknown kernel" -- $base --kernel bogus
check "evaluate: --kernel bogus" 2 "--kernel = 'AVX2': unknown kernel" -- evaluate --input "$tmp/tracks.csv" --weights "$tmp/w.safetensors" --kernel=AVX2
BBOXPRED_KERNEL=bogus check "BBOXPRED_KERNEL=bogus" 1 "BBOXPRED_KERNEL = 'bogus': unknown kernel" -- $base
BBOXPRED_KERNEL=bogus check "bench: BBOXPRED_KERNEL=bogus" 1 "BBOXPRED_KERNEL = 'bogus'" -- bench --hidden 8 --batch 1 --seconds 1
for k in avx2 avx512; do  # runs and says so, or is refused by name on a CPU without it
  out=$("$bin" bench --hidden 8 --batch 1 --seconds 1 --kernel $k --json 2>"$tmp/stderr.err")
  st=$?
  if [ $st -eq 0 ] && grep -q "\"kernel\": \"$k\"" <<<"$out"; then ok "bench --kernel $k reports it"
  elif [ $st -eq 1 ] && grep -q -- "--kernel = $k: this CPU cannot run it" "$tmp/stderr.err"; then ok "bench --kernel $k: refused here"
  else bad "bench --kernel $k: exit $st: $out $(cat "$tmp/stderr.err")"; fi
done

# --- outputs ------------------------------------------------------------------------
check "output = input" 1 "same file as the input" -- $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/tracks.csv")
check "output = weights" 1 "same file as the input" -- $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/w.safetensors")
ln -s tracks.csv "$tmp/alias.csv"
check "output = a symlink to the input" 1 "same file as the input" -- $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/alias.csv")
rm "$tmp/alias.csv"
chmod 444 "$tmp/out.csv"
check "output read-only" 1 "out\.csv: exists and is read-only" -- $base
chmod 644 "$tmp/out.csv"
check "output a directory" 1 "not a regular file" -- $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp")
check "output in a missing directory" 1 "cannot create a temporary file" -- $(predict "$tmp/w.safetensors" "$tmp/tracks.csv" "$tmp/no/dir/o.csv")
mkdir "$tmp/links" && ln -s ../out.csv "$tmp/links/o.csv"
if "$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/tracks.csv" --output "$tmp/links/o.csv" 2>/dev/null &&
   [ -L "$tmp/links/o.csv" ] && head -1 "$tmp/out.csv" | grep -q '^row,' && [ -z "$(ls -A "$tmp/links" | grep -v o.csv)" ]; then
  ok "a symlinked output: its target replaced, the link kept"
else
  bad "symlinked output"
fi
rm -rf "$tmp/links"; echo sentinel > "$tmp/out.csv"; chmod 640 "$tmp/out.csv"
"$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/tracks.csv" --output "$tmp/out.csv" 2>/dev/null
if [ "$(stat -c %a "$tmp/out.csv")" = 640 ]; then ok "a replaced output keeps its mode"; else bad "mode $(stat -c %a "$tmp/out.csv")"; fi
echo sentinel > "$tmp/out.csv"

# --- the 2D task (JAAD): crafted files, hostile cells, options ------------------------
fixture2d=$here/tests/fixtures/h21_o16p16_2d_feedback.safetensors
cp "$fixture2d" "$tmp/w2d.safetensors"
# The 2D self-test tracks in the JAAD layout (t2d.csv: the truth its own predictions,
# crossing states and labels of 0 and 1), then one edited copy of it per line below,
# in one Python run: "<name> <python editing rows (lists of str: ID, bounding_box,
# future_bounding_box, crossing_obs, crossing_true, label; rows[0] the header), L = literal_eval>".
mkdir "$tmp/2d"
"$py" - "$fixture2d" "$tmp/2d" <<'PY'
import ast, csv, json, struct, sys
path, out = sys.argv[1], sys.argv[2]
b = open(path, "rb").read()
n = struct.unpack("<Q", b[:8])[0]
st = json.loads(json.loads(b[8:8 + n])["__metadata__"]["selftest"])
base = [["ID", "bounding_box", "future_bounding_box", "crossing_obs", "crossing_true", "label"]]
for i, (o, p) in enumerate(zip(st["observed"], st["predicted"])):
    base.append([f"{i + 1}.0", str(o), str(p), str([0.0] * len(o)), str([float(i % 2)] * len(p)), f"{i % 2}.0"])
L = ast.literal_eval
edits = r'''
t2d pass
mixed_row b = L(rows[1][1]); b[1] = b[1] + [1.0, 1.0]; rows[1][1] = str(b)
mixed_rows rows[3][1] = str([b + [1.0, 1.0] for b in L(rows[3][1])])
five rows[2][1] = str([b + [1.0] for b in L(rows[2][1])])
fut6 rows[2][2] = str([b + [1.0, 1.0] for b in L(rows[2][2])])
vnan b = L(rows[2][1]); rows[2][1] = str(b).replace(str(b[0][0]), "nan", 1)
vinf b = L(rows[2][1]); rows[2][1] = str(b).replace(str(b[0][0]), "inf", 1)
v-inf b = L(rows[2][1]); rows[2][1] = str(b).replace(str(b[0][0]), "-inf", 1)
big2d b = L(rows[1][1]); b[3][0] = 1e300; rows[1][1] = str(b)
huge_fut b = L(rows[2][2]); b[0][0] = 1.7e308; rows[2][2] = str(b); o = L(rows[2][1]); o[-1][0] = -1.7e308; rows[2][1] = str(o)
cross_2.0 c = L(rows[3][4]); c[5] = 2.0; rows[3][4] = str(c)
cross_-1.0 c = L(rows[3][4]); c[5] = -1.0; rows[3][4] = str(c)
cross_0.5 c = L(rows[3][4]); c[5] = 0.5; rows[3][4] = str(c)
cross_1e300 c = L(rows[3][4]); c[5] = 1e300; rows[3][4] = str(c)
cross_nan rows[3][4] = rows[3][4].replace("[", "[nan, ", 1)
cross_short rows[2][4] = str(L(rows[2][4])[:3])
cross_long rows[2][4] = str(L(rows[2][4]) + [0.0])
cross_scalar rows[2][4] = "0.0"
cross_nested rows[2][4] = str([[c] for c in L(rows[2][4])])
label_yes rows[4][5] = "yes"
label_list rows[4][5] = "[1.0]"
label_empty rows[4][5] = ""
label_dots rows[4][5] = "1.0.0"
label_2 rows[4][5] = "2.0"
no_box rows = [r[:1] + r[2:] for r in rows]
no_future rows = [r[:2] + r[3:] for r in rows]
future_label rows = [r[:4] + r[5:] + (["future_label"] if i == 0 else ["[[0, 1, 0]]"]) for i, r in enumerate(rows)]
no_cross rows = [r[:4] + r[5:] for r in rows]
'''
for line in edits.strip().splitlines():
    name, code = line.split(" ", 1)
    rows = [list(r) for r in base]
    exec(code)
    with open(f"{out}/{name}.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
PY
p2d() { echo predict --weights "$tmp/w2d.safetensors" --input "$tmp/2d/$1.csv" --output "$tmp/out.csv"; }
e2d() { echo evaluate --weights "$tmp/w2d.safetensors" --input "$tmp/2d/$1.csv"; }

check "2D csv: a 6-wide box after a 4-wide one in a cell" 1 "mixed_row\.csv:2: row 0, column 'bounding_box': box 1 has more than 4 values" -- $(p2d mixed_row)
check "2D evaluate: the same" 1 "mixed_row\.csv:2: row 0, column 'bounding_box': box 1 has more than 4 values" -- $(e2d mixed_row)
check "2D csv: a row of 6-wide boxes after 4-wide rows" 1 "mixed_rows\.csv:4: row 2, column 'bounding_box': boxes of 6 numbers \(3D\), but the model's task 2D_bounding_box-intention takes 4" -- $(p2d mixed_rows)
check "2D evaluate: a row of 6-wide boxes" 1 "mixed_rows\.csv:4: row 2, column 'bounding_box'" -- $(e2d mixed_rows)
check "2D csv: boxes of 5" 1 "five\.csv:3: row 1, column 'bounding_box'" -- $(p2d five)
check "2D evaluate: 6-wide future boxes" 1 "fut6\.csv:3: row 1, column 'future_bounding_box'" -- $(e2d fut6)
for v in nan inf -inf; do
  check "2D csv: $v in a box" 1 "v$v\.csv:3: row 1, column 'bounding_box': non-finite value in box 0" -- $(p2d "v$v")
  check "2D evaluate: $v in a box" 1 "v$v\.csv:3: row 1, column 'bounding_box': non-finite value in box 0" -- $(e2d "v$v")
done
check "2D csv: 1e300 in float mode" 1 "big2d\.csv:2: row 0, column 'bounding_box': value out of range of float in box 3" -- $(p2d big2d)
check "2D evaluate: 1e300 in float mode" 1 "big2d\.csv:2: row 0, column 'bounding_box': value out of range of float in box 3" -- $(e2d big2d)
"$bin" $(p2d big2d) --double 2>"$tmp/stderr.err"
st=$?
if { [ $st -eq 0 ] && ! grep -qiE 'nan|inf' "$tmp/out.csv"; } || { [ $st -eq 1 ] && grep -q "big2d\.csv: row 0: the prediction overflows" "$tmp/stderr.err"; }; then
  ok "2D csv: 1e300 in double mode: finite boxes or the row named"
else
  bad "2D csv: 1e300 in double mode: exit $st $(cat "$tmp/stderr.err")"
fi
echo sentinel > "$tmp/out.csv"
check "2D evaluate: distances beyond double: the track named" 1 "huge_fut\.csv.*track 1, step 0 \(0-based\) overflows" -- evaluate --baseline zero-velocity --input "$tmp/2d/huge_fut.csv"
for v in 2.0 -1.0 0.5 1e300; do
  check "2D evaluate: crossing_true $v" 1 "cross_$v\.csv against .*: crossing target .* at track 2, step 5" -- $(e2d "cross_$v")
done
check "2D evaluate: NaN in crossing_true" 1 "cross_nan\.csv:4: row 2, column 'crossing_true': non-finite value in entry 0" -- $(e2d cross_nan)
check "2D evaluate: 3 crossing_true entries for 16 future boxes" 1 "cross_short\.csv:3: row 1, column 'crossing_true': 3 entries, expected 16 \(one per future box\)" -- $(e2d cross_short)
check "2D evaluate: 17 crossing_true entries for 16 future boxes" 1 "cross_long\.csv:3: row 1, column 'crossing_true': 17 entries, expected 16 \(one per future box\)" -- $(e2d cross_long)
check "2D evaluate: crossing_true not a list" 1 "cross_scalar\.csv:3: row 1, column 'crossing_true': expected '\['" -- $(e2d cross_scalar)
check "2D evaluate: crossing_true a list of lists" 1 "cross_nested\.csv:3: row 1, column 'crossing_true': expected a number" -- $(e2d cross_nested)
for v in yes list empty dots; do
  check "2D evaluate: label_$v" 1 "label_$v\.csv:5: row 3, column 'label': (expected a number|unexpected text)" -- $(e2d "label_$v")
done
check "2D evaluate: label 2.0" 1 "label_2\.csv against .*: intention label 2 of track 3" -- $(e2d label_2)
check "2D csv: no bounding_box column" 1 "no_box\.csv: no column 'bounding_box'" -- $(p2d no_box)
check "2D evaluate: no bounding_box column" 1 "no_box\.csv: no column 'bounding_box'" -- $(e2d no_box)
check "2D evaluate: no future_bounding_box column" 1 "no_future\.csv: no column 'future_bounding_box'" -- $(e2d no_future)
check "2D evaluate: 3D attribute targets (future_label) instead of crossing_true" 1 "future_label\.csv: 2D boxes: the attribute targets do not apply" -- $(e2d future_label)
check "2D evaluate: --attribute-target future" 1 "t2d\.csv: 2D boxes: --attribute-target future does not apply" -- $(e2d t2d) --attribute-target future
# A predictions file's crossing probabilities must be finite and in [0, 1]; the message
# names that column (not the boxes'), the step and the entry, in evaluate and plot.
"$bin" $(p2d t2d) 2>/dev/null
"$py" - "$tmp/out.csv" "$tmp/2d" <<'PY'
import ast, csv, sys
src, out = sys.argv[1:3]
rows = list(csv.reader(open(src, newline="")))
col = rows[0].index("predicted_crossing")
for name, v in (("p_above", 1.5), ("p_below", -0.25), ("p_nan", float("nan"))):
    edited = [list(r) for r in rows]
    cell = ast.literal_eval(edited[2][col])  # row 1
    cell[3][1] = v  # step 3, P(crossing)
    edited[2][col] = str(cell)
    with open(f"{out}/{name}.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(edited)
PY
for c in "p_above 1.5 outside" "p_below -0.25 outside" "p_nan nan non-finite"; do
  set -- $c
  if [ "$3" = outside ]; then want="predicted crossing probability $2 \(entry 1\) outside \[0, 1\]"; else want="non-finite value in step 3 at character"; fi
  [ "$3" = outside ] && at=", step 3: " || at=": "
  check "2D evaluate --predictions: crossing probability $2" 1 "$1\.csv:3: row 1, column 'predicted_crossing'$at$want" -- evaluate --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/$1.csv"
  check "2D plot --predictions: crossing probability $2" 1 "$1\.csv:3: row 1, column 'predicted_crossing'$at$want" -- plot --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/$1.csv" --rows 1 --output "$tmp/p.svg"
done
# A predicted box far outside the image (x of 1.7e308 px) would shrink the drawing until
# every box is a point: refused, naming the box, as 3D refuses boxes a double cannot resolve.
# Predictions whose ID cells differ from the input's: the message echoes at most 40 bytes
# of each (not a 200 KB cell), with a NUL or an escape shown as '?', and keeps its end.
"$py" - "$tmp/out.csv" "$tmp/2d" <<'PY'
import ast, csv, sys
src, out = sys.argv[1:3]
rows = list(csv.reader(open(src, newline="")))
col = rows[0].index("predicted_bounding_box")
far = [list(r) for r in rows]
cell = ast.literal_eval(far[1][col])  # row 0
cell[2][0] = 1.7e308
far[1][col] = str(cell)
with open(f"{out}/p_far.csv", "w", newline="") as f:
    csv.writer(f, lineterminator="\n").writerows(far)
inp = list(csv.reader(open(f"{out}/t2d.csv", newline="")))
for name, bad in (("p_longid", "7" * 200000), ("p_nulid", "1.0\0\x1b[31mx")):
    edited = [["ID"] + rows[0]] + [[inp[i][0]] + r for i, r in enumerate(rows) if i > 0]
    edited[1][0] = bad
    with open(f"{out}/{name}.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(edited)
PY
check "2D plot: a predicted box at x = 1.7e308 px is refused" 1 "plot: row 0, predicted box 2 reaches 1\.7e\+308 px .* too far out to draw" -- \
  plot --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/p_far.csv" --rows 0-2 --output "$tmp/p.svg"
if "$bin" plot --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/p_far.csv" --rows 1 --output "$tmp/2d/p.svg" 2>"$tmp/stderr.err"; then
  ok "2D plot: far-out predictions of another row than the drawn ones: drawn"
else
  bad "2D plot of row 1 beside a far-out row 0: $(cat "$tmp/stderr.err")"
fi
rm -f "$tmp/2d/p.svg"
check "evaluate: a 200 KB ID cell that does not match: echoed bounded" 1 \
  "p_longid\.csv:2: row 0, column 'ID': '7{40}\.\.\.' \(200000 bytes\) does not match .*t2d\.csv:2: row 0, column 'ID' '1\.0'$" -- \
  evaluate --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/p_longid.csv"
[ "$(wc -c < "$tmp/stderr.err")" -lt 400 ] && ok "the ID mismatch message is short" || bad "ID mismatch message of $(wc -c < "$tmp/stderr.err") bytes"
check "evaluate: an ID with a NUL and an escape: shown as '?', the message whole" 1 \
  "p_nulid\.csv:2: row 0, column 'ID': '1\.0\?\?\[31mx' does not match .*t2d\.csv:2: row 0, column 'ID' '1\.0'$" -- \
  evaluate --input "$tmp/2d/t2d.csv" --predictions "$tmp/2d/p_nulid.csv"
rm -f "$tmp/2d/p_far.csv" "$tmp/2d/p_longid.csv" "$tmp/2d/p_nulid.csv"
# Without crossing_true the box figures stand alone, with a note.
check "2D evaluate: no crossing_true: the box figures only" 0 "" -- $(e2d no_cross)
grep -q "crossing: no 'crossing_true' and 'label' columns in the input, no crossing figures" "$tmp/stdout.err" &&
  ok "2D evaluate: no crossing_true: says so" || bad "no crossing_true note: $(cat "$tmp/stdout.err")"
check "2D evaluate --json: no crossing_true" 0 "" -- $(e2d no_cross) --json
if grep -q state_accuracy "$tmp/stdout.err"; then bad "2D no crossing_true: state_accuracy reported"; else ok "2D no crossing_true: no state_accuracy key"; fi

# Crafted weights, in one Python run: "<name> <2d|3d: the source> <python editing h, d,
# m, st as craft does; drop(name) removes a tensor and its bytes>"; then each predicted
# on t2d.csv: exit 1, a one-line message naming the file and the key or tensor, nothing written.
"$py" - "$fixture2d" "$fixture" "$tmp" <<'PY'
import json, struct, sys
src2d, src3d, out = sys.argv[1:4]
edits = r'''
t_task3d 2d m["task"] = "3D_bounding_box"
t_boxdim6 2d m["box_dim"] = "6"
t_ht0 2d m["hardtanh_limit"] = "0"
t_htnan 2d m["hardtanh_limit"] = "nan"
t_ht1e999 2d m["hardtanh_limit"] = "1e999"
t_htneg 2d m["hardtanh_limit"] = "-2"
t_img00 2d m["image_size"] = "0x0"
t_imgx 2d m["image_size"] = "x"
t_imghuge 2d m["image_size"] = "1e999x1080"
t_imglong 2d m["image_size"] = "9" * 5000 + "x1080"
t_imgnl 2d m["image_size"] = "1920\n1080"
t_frame 2d m["input_frame"] = "last_observed"
t_nocrossdec 2d drop("crossing_decoder.weight_ih")
t_nofccross 2d drop("fc_crossing.0.weight")
t_nofccrossb 2d drop("fc_crossing.0.bias")
t_noposemb 2d drop("pos_embedding.0.weight")
t_fccross3 2d h["fc_crossing.0.weight"]["shape"] = [3, 14]
t_posemb6 2d h["pos_embedding.0.weight"]["shape"] = [6, 14]
t_hugeh 2d h["speed_encoder.weight_hh_l0"]["shape"] = [4 << 40, 1 << 40]
t_hidden 2d m["hidden_size"] = "4096"
t_attrst 2d del m["task"]; st["attributes"] = [[[0.2, 0.3, 0.5] for _ in t] for t in st["predicted"]]; del st["crossing"]
t_cross3 2d st["crossing"][0][0] = [0.2, 0.3, 0.5]
t_crosstamper 2d st["crossing"][2][7][1] += 0.01
t_3dcross 3d st["crossing"] = [[[0.5, 0.5] for _ in t] for t in st["predicted"]]; del st["attributes"]; del st["f32_attr_error"]; m["task"] = "3D_bounding_box"
t_3dht 3d m["hardtanh_limit"] = "100"
t_3dimg 3d m["image_size"] = "1920x1080"
'''
for line in edits.strip().splitlines():
    name, which, code = line.split(" ", 2)
    b = open(src2d if which == "2d" else src3d, "rb").read()
    n = struct.unpack("<Q", b[:8])[0]
    h, d = json.loads(b[8:8 + n]), b[8 + n:]
    m = h["__metadata__"]
    st = json.loads(m["selftest"])
    def drop(name):
        global d
        s, e = h.pop(name)["data_offsets"]
        d = d[:s] + d[e:]
        for k, v in h.items():
            if k != "__metadata__" and v["data_offsets"][0] >= e:
                v["data_offsets"] = [v["data_offsets"][0] - (e - s), v["data_offsets"][1] - (e - s)]
    exec(code)
    m["selftest"] = json.dumps(st)
    hb = json.dumps(h).encode()
    hb += b" " * (-len(hb) % 8)
    open(f"{out}/{name}.safetensors", "wb").write(struct.pack("<Q", len(hb)) + hb + d)
PY
while read -r w pattern; do
  check "2D weights: $w" 1 "$w\.safetensors: .*$pattern" -- predict --weights "$tmp/$w.safetensors" --input "$tmp/2d/t2d.csv" --output "$tmp/out.csv"
  if [ "$(wc -l < "$tmp/stderr.err")" -ne 1 ]; then bad "2D weights: $w: a message of $(wc -l < "$tmp/stderr.err") lines"; fi
  rm -f "$tmp/$w.safetensors"
done <<'EOF2'
t_task3d metadata task '3D_bounding_box' has 6-wide boxes, but the tensors take 4
t_boxdim6 metadata 'box_dim' = 6 but the tensors say 4
t_ht0 metadata 'hardtanh_limit' = '0' is not a finite positive number
t_htnan metadata 'hardtanh_limit' = 'nan' is not a finite positive number
t_ht1e999 metadata 'hardtanh_limit' = '1e999' is not a finite positive number
t_htneg metadata 'hardtanh_limit' = '-2' is not a finite positive number
t_img00 metadata 'image_size' \(width\) = '0' is not a finite positive number
t_imgx metadata 'image_size' = 'x' is not <width>x<height>
t_imghuge metadata 'image_size' \(width\) = '1e999'
t_imglong metadata 'image_size' \(width\) = '9999
t_imgnl metadata 'image_size' = '1920\?1080' is not <width>x<height>
t_frame the 2D task takes absolute image coordinates only
t_nocrossdec missing tensor 'crossing_decoder.weight_ih'
t_nofccross missing tensor 'fc_crossing.0.weight'
t_nofccrossb missing tensor 'fc_crossing.0.bias'
t_noposemb missing tensor 'pos_embedding.0.weight'
t_fccross3 tensor 'fc_crossing.0.weight' has shape \[3, 14\], expected \[2, 21\]
t_posemb6 tensor 'pos_embedding.0.weight' has shape \[6, 14\], expected \[4, 21\]
t_hugeh speed_encoder.weight_hh_l0
t_hidden hidden_size
t_attrst metadata 'selftest' holds attribute probabilities, but the tensors are of the 2D task
t_cross3 metadata 'selftest'
t_crosstamper self-test FAILED: .*crossing by
t_3dcross metadata 'selftest' holds crossing probabilities, but the tensors are of a 3D task
t_3dht metadata 'hardtanh_limit' belongs to the 2D task, but the tensors are of a 3D task
t_3dimg metadata 'image_size' belongs to the 2D task, but the tensors are of a 3D task
EOF2
# Options: bad values exit 2 naming the option, in predict and evaluate.
# (cli_evaluate.sh tries more values.)
for v in 0 nan 1e999 5px ''; do
  check "2D option: --hardtanh-limit '$v'" 2 "--hardtanh-limit" -- $(p2d t2d) --hardtanh-limit "$v"
done
for v in 0x0 x 1e999x5 1920x1080x2 ''; do
  check "2D option: --image-size '$v'" 2 "--image-size" -- $(p2d t2d) --image-size "$v"
done
check "2D option: --image-size with a newline: one line" 2 "^bboxpred predict: usage error: --image-size = '1920\?1080' is not <width>x<height>" -- $(p2d t2d) --image-size "$(printf '1920\n1080')"
check "2D evaluate option: --image-size 0x0" 2 "--image-size" -- $(e2d t2d) --image-size 0x0
check "2D evaluate option: --hardtanh-limit 0" 2 "--hardtanh-limit" -- $(e2d t2d) --hardtanh-limit 0
# The 2D options on a 3D file contradict the command line: a usage error, as in every command.
check "2D option: --hardtanh-limit on a 3D file" 2 "usage error: --hardtanh-limit: applies to the 2D task, and .* is a 3D model" -- $base --hardtanh-limit 5
check "2D option: --image-size on a 3D file" 2 "usage error: --image-size: applies to the 2D task" -- $base --image-size 640x480
check "2D option: --hardtanh-limit on a 3D file, evaluate" 2 "usage error: --hardtanh-limit: applies to the 2D task" -- evaluate --weights "$tmp/w.safetensors" --input "$tmp/tracks.csv" --hardtanh-limit 5
check "2D option: --hardtanh-limit on a 3D file, bench" 2 "usage error: --hardtanh-limit: applies to the 2D task" -- bench --weights "$tmp/w.safetensors" --hardtanh-limit 5 --batch 1 --seconds 1
check "2D option: --hardtanh-limit on a 3D file, plot" 2 "usage error: --hardtanh-limit: applies to the 2D task" -- plot --weights "$tmp/w.safetensors" --input "$tmp/tracks.csv" --hardtanh-limit 5 --output "$tmp/p.svg"
check "2D option: --image-size on a 3D file, double" 2 "usage error: --image-size: applies to the 2D task" -- $base --image-size 640x480 --double
check "2D option: --hardtanh-limit on a 3D file, replay" 2 "usage error: --hardtanh-limit: applies to the 2D task" -- replay --weights "$tmp/w.safetensors" --detections "$tmp/tracks.csv" --output "$tmp/r.csv" --hardtanh-limit 5
check "bench: --hardtanh-limit and --image-size on the 3D random model" 2 "usage error: --hardtanh-limit: applies to the 2D task, and the random model is of the task 3D_bounding_box-attribute" -- bench --hardtanh-limit 5 --image-size 1x1 --batch 1 --seconds 1
check "bench: --image-size on the 3D random model" 2 "usage error: --image-size: applies to the 2D task" -- bench --image-size 640x480 --batch 1 --seconds 1
rm -rf "$tmp/2d"

# --- system failures ------------------------------------------------------------------
if "$cc" -shared -fPIC -O1 -o "$tmp/refuse_threads.so" "$here/tests/refuse_threads.c" -ldl 2>"$tmp/cc.err"; then
  before=$(snapshot)
  # ASan wants its runtime first among the preloaded libraries; the shim comes first here.
  export ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}verify_asan_link_order=0
  BBOXPRED_THREADS_ALLOWED=1 LD_PRELOAD="$tmp/refuse_threads.so" "$bin" $base --threads 4 2>"$tmp/stderr.err"
  st=$?
  if [ "$st" -eq 1 ] && grep -q -- "--threads 4: the system refused thread 3" "$tmp/stderr.err" && [ "$before" = "$(snapshot)" ]; then
    ok "threads refused by the system: an error, no abort"
  else
    bad "threads refused: exit $st: $(cat "$tmp/stderr.err")"
  fi
  BBOXPRED_THREADS_ALLOWED=0 LD_PRELOAD="$tmp/refuse_threads.so" "$bin" bench --hidden 32 --batch 8 --threads 2 --seconds 1 >/dev/null 2>"$tmp/stderr.err"
  st=$?
  if [ "$st" -eq 1 ] && grep -q "the system refused thread" "$tmp/stderr.err"; then ok "bench: threads refused"; else bad "bench threads refused: exit $st $(cat "$tmp/stderr.err")"; fi
else
  bad "cannot build the pthread shim: $(cat "$tmp/cc.err")"
fi
if [ -z "${BBOXPRED_SANITIZED:-}" ]; then  # ASan reserves more address space than this limit
  before=$(snapshot)
  (ulimit -v 400000; exec "$bin" $base --batch 65536 --threads 2) 2>"$tmp/stderr.err"
  st=$?
  if [ "$st" -eq 1 ] && grep -q "out of memory" "$tmp/stderr.err" && [ "$before" = "$(snapshot)" ]; then
    ok "memory refused by the system: an error"
  else
    bad "memory refused: exit $st: $(cat "$tmp/stderr.err")"
  fi
fi

# A pipe whose reader is gone before the first write (SIGPIPE restored in the child).
"$py" -c "
import os, subprocess, sys
r, w = os.pipe(); os.close(r)
sys.exit(subprocess.run(sys.argv[1:], stdout=w).returncode % 256)" \
  "$bin" evaluate --input "$tmp/tracks.csv" --baseline zero-velocity --per-step 2>"$tmp/stderr.err"
st=$?
if [ "$st" -eq 1 ] && grep -q "cannot write to standard output" "$tmp/stderr.err"; then ok "a closed standard output: an error, not SIGPIPE"
else bad "closed standard output: exit $st $(cat "$tmp/stderr.err")"; fi

# --- signals mid-run ----------------------------------------------------------------------
"$py" - "$tmp/tracks.csv" "$tmp/many.csv" 60000 <<'PY'
import sys
src, dst, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
rows = open(src).read().splitlines()[1:]
with open(dst, "w") as f:
    f.write(",bounding_box,future_bounding_box\n")
    for i in range(n):
        f.write(str(i) + rows[i % len(rows)][rows[i % len(rows)].index(","):] + "\n")
PY
# A background job of a script starts with SIGINT ignored: restore it for the child.
default_signals="import os, signal, sys
for s in (signal.SIGINT, signal.SIGHUP): signal.signal(s, signal.SIG_DFL)
os.execv(sys.argv[1], sys.argv[1:])"
for sig in TERM INT HUP XCPU KILL; do
  echo sentinel > "$tmp/out.csv"
  "$py" -c "$default_signals" "$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/many.csv" --output "$tmp/out.csv" --double 2>/dev/null &
  pid=$!
  for _ in $(seq 50); do ls -a "$tmp" | grep -q '^\.out\.csv\..*\.tmp$' && break; sleep 0.05; done
  kill -s $sig $pid
  wait $pid 2>/dev/null
  leftover=$(ls -a "$tmp" | grep -c '^\.out\.csv\..*\.tmp$')
  if [ "$(cat "$tmp/out.csv")" = sentinel ] && { [ $sig = KILL ] || [ "$leftover" -eq 0 ]; }; then
    ok "SIG$sig mid-run: the output untouched$([ $sig = KILL ] || echo ', the temporary removed')"
  else
    bad "SIG$sig mid-run: output '$(head -c 40 "$tmp/out.csv")', $leftover temporaries"
  fi
  rm -f "$tmp"/.out.csv.*.tmp
done
# An ignored signal (nohup) stays ignored: the run completes.
echo sentinel > "$tmp/out.csv"
(trap '' HUP; exec "$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/many.csv" --output "$tmp/out.csv" --double 2>/dev/null) &
pid=$!
for _ in $(seq 50); do ls -a "$tmp" | grep -q '^\.out\.csv\..*\.tmp$' && break; sleep 0.05; done
kill -s HUP $pid
wait $pid
st=$?
if [ $st -eq 0 ] && [ "$(wc -l < "$tmp/out.csv")" -eq 60001 ]; then ok "SIGHUP ignored by the parent (nohup): the run completes"
else bad "ignored SIGHUP: exit $st, $(wc -l < "$tmp/out.csv") lines"; fi
# A file-size limit: a named write error, no SIGXFSZ, no temporary left.
echo sentinel > "$tmp/out.csv"
(ulimit -f 100; exec "$bin" predict --weights "$tmp/w.safetensors" --input "$tmp/many.csv" --output "$tmp/out.csv") 2>"$tmp/stderr.err"
st=$?
if [ $st -eq 1 ] && grep -q "out\.csv: write error: File too large" "$tmp/stderr.err" && [ "$(cat "$tmp/out.csv")" = sentinel ] &&
   [ "$(ls -a "$tmp" | grep -c '^\.out\.csv\..*\.tmp$')" -eq 0 ]; then ok "ulimit -f: a named write error, the output untouched"
else bad "ulimit -f: exit $st $(cat "$tmp/stderr.err")"; fi

# --- hostile streams for replay (docs/streaming.md) ---------------------------------
eth=$here/weights/pvlstm_ethucy_8x12.safetensors
det() { printf 'timestamp,id,x,y,z,w,h,d\n%b' "$2" > "$tmp/$1.csv"; }
det good '0,a,0,0,1,1,1,1\n0.4,a,0.1,0,1,1,1,1\n'
replay() { echo replay --weights "$eth" --detections "$tmp/$1.csv" --output "$tmp/out.csv"; }
det back '0,a,0,0,1,1,1,1\n0.8,a,0,0,1,1,1,1\n0.4,b,0,0,1,1,1,1\n'
check "replay: a decreasing timestamp names the row" 1 'back\.csv:4: row 2, column .timestamp.: timestamp 0\.4 is before the previous row.s, 0\.8' -- $(replay back)
det twice '0,a,0,0,1,1,1,1\n0,b,0,0,1,1,1,1\n0,a,1,0,1,1,1,1\n'
check "replay: an id twice in a frame names both rows" 1 "twice\.csv:4: row 2, column .id.: id 'a' is twice in the frame at timestamp 0 \(first at row 0\)" -- $(replay twice)
det nanbox '0,a,0,nan,1,1,1,1\n'
check "replay: a non-finite box names the cell" 1 'nanbox\.csv:2: row 0, column .y.: non-finite' -- $(replay nanbox)
det nantime 'nan,a,0,0,1,1,1,1\n'
check "replay: a non-finite timestamp names the cell" 1 'nantime\.csv:2: row 0, column .timestamp.: non-finite' -- $(replay nantime)
printf 'timestamp,id,x,y,w,h\n0,a,0,0,1,1\n' > "$tmp/twod.csv"
check "replay: 2D columns for a 3D model name the missing column" 1 "twod\.csv.*'z'" -- $(replay twod)
check "replay: 2D columns for a 3D model name the task" 1 "twod\.csv: the header has the 2D box columns x,y,w,h and no column 'z', but the model's task 3D_bounding_box-attribute takes 3D boxes, x,y,z,w,h,d" -- $(replay twod)
check "replay: 3D columns for a 2D model are refused, not read as x,y,w,h" 1 "good\.csv: the header has the 3D box columns x,y,z,w,h,d, but the model's task 2D_bounding_box-intention takes 2D boxes" -- \
  replay --weights "$here/weights/pvlstm_jaad_16x16.safetensors" --detections "$tmp/good.csv" --output "$tmp/out.csv"
det ovf '0,a,0,1,10,0.6,1.7,0.7\n0.4,a,0.1,1,10,0.6,1.7,0.7\n0.8,a,0.2,1,10,0.6,1.7,0.7\n1.2,a,0.3,1,10,0.6,1.7,0.7\n'
check "replay: an overflowing prediction names the row and id" 1 "ovf\.csv: row 3 \(id 'a', timestamp 1\.2\): the prediction overflows" -- \
  replay --weights "$tmp/overflow.safetensors" --detections "$tmp/ovf.csv" --output "$tmp/out.csv" --fps 2.5
"$py" -c "print('timestamp,id,x,y,z,w,h,d'); print('0,' + 'i' * 300 + ',0,0,1,1,1,1')" > "$tmp/longid.csv"
check "replay: an id over 256 bytes is refused" 1 'longid\.csv:2: row 0, column .id.: an id of 300 bytes, over the limit of 256' -- $(replay longid)
det three '0,a,0,0,1,1,1,1\n0,b,0,0,1,1,1,1\n0,c,0,0,1,1,1,1\n'
check "replay: a frame beyond --max-tracks" 1 'three\.csv:4: row 2, column .id.: a frame of more than 2 detections' -- $(replay three) --max-tracks 2
det newtrack '0,a,0,0,1,1,1,1\n0,b,0,0,1,1,1,1\n0.4,c,0,0,1,1,1,1\n'
check "replay: a new track beyond --max-tracks names its row" 1 "newtrack\.csv: row 2 \(id 'c', timestamp 0\.4\): a new track beyond the capacity of 2 live tracks \\(--max-tracks\\)" -- $(replay newtrack) --max-tracks 2
det nanos '1.7e18,a,0,0,1,1,1,1\n1.7000000000333e18,a,0,0,1,1,1,1\n'
check "replay: nanoseconds given as seconds cannot resolve the step" 1 "nanos\.csv: rows 0-0 \(the frame at timestamp 1\.7e\+18\): a timestamp this large cannot resolve" -- $(replay nanos)
printf 'timestamp,id,x,y,z,w,h,d,id\n0,a,0,0,1,1,1,1,b\n' > "$tmp/twoid.csv"
check "replay: a header naming id twice" 1 "twoid\.csv: the header names column 'id' more than once" -- $(replay twoid)
check "replay: --max-tracks beyond the workspace limit names the options" 2 "--max-tracks 65536 with --history 256 \(the default\): .*Limits::maxWorkspaceBytes" -- $(replay good) --max-tracks 65536
check "replay: both options beyond the workspace limit, both named as given" 2 "replay: usage error: --max-tracks 65536 with --history 300: .*Limits::maxWorkspaceBytes" -- $(replay good) --max-tracks 65536 --history 300
det header ''
check "replay: a header alone" 1 'header\.csv: no data rows' -- $(replay header)
check "replay: --fps 0 is a usage error" 2 '--fps = .0. is not a finite positive number' -- $(replay good) --fps 0
check "replay: --max-gap nan is a usage error" 2 '--max-gap' -- $(replay good) --max-gap nan
check "replay: --evict-after -1 is a usage error" 2 '--evict-after' -- $(replay good) --evict-after -1
check "replay: --history below observe" 2 'replay: usage error: --history 4: Tracker: history = 4 observations cannot hold a history of observe = 8' -- $(replay good) --history 4
check "replay: --history 1 names --history, not --max-tracks" 2 'replay: usage error: --history 1: Tracker: history = 1 ' -- $(replay good) --history 1
if grep -q -- --max-tracks "$tmp/stderr.err"; then bad "replay: --history 1 blames --max-tracks: $(cat "$tmp/stderr.err")"; else ok "replay: --history 1 does not name --max-tracks"; fi
check "replay: a model without fps and no --fps" 1 "no 'fps' metadata" -- replay --weights "$tmp/w.safetensors" --detections "$tmp/good.csv" --output "$tmp/out.csv"
check "replay: the output is an input" 1 'good\.csv' -- replay --weights "$eth" --detections "$tmp/good.csv" --output "$tmp/good.csv"
check "replay: a missing detections file" 1 'nope\.csv: cannot open' -- replay --weights "$eth" --detections "$tmp/nope.csv" --output "$tmp/out.csv"

# --- K-mode predictions for evaluate (predicted_modes, mode_probabilities) ------------
# Two 3D tracks of 2 future boxes (one 2D track), and predictions files each with one
# thing wrong: every message names the file, line, row and column (docs/metrics.md).
"$py" - "$tmp" <<'PY'
import csv, sys
out = sys.argv[1]
box = [0.0, 0.0, 10.0, 0.5, 1.7, 0.4]
with open(f"{out}/mm_in.csv", "w", newline="") as f:
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["ID", "bounding_box", "future_bounding_box"])
    for i in range(2):
        w.writerow([i, repr([box, box]), repr([box, box])])
with open(f"{out}/mm_in2d.csv", "w", newline="") as f:
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["ID", "bounding_box", "future_bounding_box"])
    w.writerow([0, repr([[1.0, 2.0, 30.0, 60.0]] * 2), repr([[1.0, 2.0, 30.0, 60.0]] * 2)])
mode = [box, box]
good = repr([mode] * 3)
def write(name, rows, columns=("ID", "predicted_modes", "mode_probabilities")):
    with open(f"{out}/mm_{name}.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for i, r in enumerate(rows):
            w.writerow([i, *r])
p = "[0.5, 0.25, 0.25]"
write("good", [(good, p), (good, p)])
write("noprob", [(good,), (good,)], ("ID", "predicted_modes"))
write("ragged", [(good, p), (repr([mode] * 2), p)])
write("ragged_more", [(good, p), (repr([mode] * 4), p)])
write("short_box", [(good, p), (repr([mode, [box[:4], box], mode]), p)])
write("long_box", [(good, p), (repr([mode, [box + [1.0, 2.0], box], mode]), p)])
write("nan", [(good, p), (repr([mode, mode, [box, box[:2] + [float("nan")] + box[3:]]]), p)])
write("steps", [(good, p), (repr([mode, [box], mode]), p)])
write("steps_differ", [(repr([mode, [box] * 3, mode]), p), (good, p)])
write("empty", [("[]", "[]"), (good, p)])
write("empty_mode", [(repr([[], mode, mode]), p), (good, p)])
write("trailing", [(good, p), (good + " x", p)])
write("p_range", [(good, p), (good, "[0.2, 1.5, 0.1]")])
write("p_negative", [(good, "[-0.25, 0.5, 0.5]"), (good, p)])
write("p_count", [(good, p), (good, "[0.5, 0.5]")])
write("p_nan", [(good, p), (good, "[0.1, nan, 0.2]")])
write("huge_k", [("[" + ", ".join(["[[0, 0, 1, 1, 1, 1], [0, 0, 1, 1, 1, 1]]"] * 65537) + "]", "[]"), (good, p)])
write("long_mode", [(repr([[box] * 1001]), "[1.0]"), (repr([[box] * 1001]), "[1.0]")])
write("boxes_only", [(repr([box, box]),), (repr([box, box]),)], ("ID", "predicted_bounding_box"))
write("p_alone", [(repr([box, box]), p), (repr([box, box]), p)], ("ID", "predicted_bounding_box", "mode_probabilities"))
write("attr_alone", [(good, "[[0.2, 0.3, 0.5], [0.2, 0.3, 0.5]]")] * 2, ("ID", "predicted_modes", "predicted_attribute"))
write("neither", [("1",), ("2",)], ("ID", "other"))
write("modes2d", [(repr([[[1.0, 2.0, 30.0, 60.0, 1.0, 1.0]] * 2]),)], ("ID", "predicted_modes"))
PY
mm() { echo evaluate --input "$tmp/mm_in.csv" --predictions "$tmp/mm_$1.csv"; }
check "modes: the good file" 0 "" -- $(mm good) --k 2 --miss-threshold 0.5
check "modes: a row of fewer modes than row 0" 1 "mm_ragged\.csv:3: row 1, column 'predicted_modes': 2 modes, expected 3 \(like row 0\)" -- $(mm ragged)
check "modes: a row of more modes than row 0" 1 "mm_ragged_more\.csv:3: row 1, column 'predicted_modes': more than 3 modes \(like row 0\) at character" -- $(mm ragged_more)
check "modes: a box of 4 numbers in 3D" 1 "mm_short_box\.csv:3: row 1, column 'predicted_modes': mode 1, box 0 has 4 values, not 6 at character" -- $(mm short_box)
check "modes: a box of 8 numbers in 3D" 1 "mm_long_box\.csv:3: row 1, column 'predicted_modes': mode 1, box 0 has more than 6 values" -- $(mm long_box)
check "modes: NaN names the mode and box" 1 "mm_nan\.csv:3: row 1, column 'predicted_modes': non-finite value in mode 2, box 1" -- $(mm nan)
check "modes: a mode shorter than the future" 1 "mm_steps\.csv:3: row 1, column 'predicted_modes': mode 1: 1 box, expected 2 \(the input's future_bounding_box length\)" -- $(mm steps)
check "modes: --horizon 1: modes of different lengths" 1 "mm_steps_differ\.csv:2: row 0, column 'predicted_modes': mode 1: 3 boxes, but mode 0 has 2" -- $(mm steps_differ) --horizon 1
check "modes: an empty list" 1 "mm_empty\.csv:2: row 0, column 'predicted_modes': no modes" -- $(mm empty)
check "modes: an empty mode" 1 "mm_empty_mode\.csv:2: row 0, column 'predicted_modes': mode 0: 0 boxes, expected 2" -- $(mm empty_mode)
check "modes: text after the list" 1 "mm_trailing\.csv:3: row 1, column 'predicted_modes': unexpected text after the list" -- $(mm trailing)
check "modes: a probability above 1" 1 "mm_p_range\.csv:3: row 1, column 'mode_probabilities': probability 1\.5 of mode 1 outside \[0, 1\]" -- $(mm p_range)
check "modes: a negative probability" 1 "mm_p_negative\.csv:2: row 0, column 'mode_probabilities': probability -0\.25 of mode 0 outside \[0, 1\]" -- $(mm p_negative)
check "modes: K - 1 probabilities" 1 "mm_p_count\.csv:3: row 1, column 'mode_probabilities': 2 entries, expected 3 \(one per mode of predicted_modes\)" -- $(mm p_count)
check "modes: a NaN probability" 1 "mm_p_nan\.csv:3: row 1, column 'mode_probabilities': non-finite value in entry 1" -- $(mm p_nan)
check "modes: 65537 modes (Limits::maxBatch)" 1 "mm_huge_k\.csv:2: row 0, column 'predicted_modes': more than 65536 modes, the limit \(Limits::maxBatch\)" -- $(mm huge_k)
check "modes: 1001 boxes a mode (Limits::maxSteps)" 1 "mm_long_mode\.csv:2: row 0, column 'predicted_modes': mode 0: more than 1000 boxes, the limit \(Limits::maxSteps\)" -- $(mm long_mode) --horizon 1
check "modes: --k without mode_probabilities" 1 "mm_noprob\.csv: --k 2 ranks the modes by probability, and the file has no mode_probabilities column" -- $(mm noprob) --k 2
check "modes: --k 0" 2 "--k: wants a positive integer, not '0'" -- $(mm good) --k 0
check "modes: --k beyond K" 1 "mm_good\.csv:2: row 0, column 'predicted_modes': --k 4 exceeds the 3 modes of row 0" -- $(mm good) --k 4
check "modes: --k beyond Limits::maxBatch" 2 "--k: 65537 exceeds the limit of 65536" -- $(mm good) --k 65537
check "modes: --k with a baseline" 2 "--k applies only to --predictions" -- evaluate --input "$tmp/mm_in.csv" --baseline zero-velocity --k 1
check "modes: --miss-threshold with weights" 2 "--miss-threshold applies only to --predictions" -- evaluate --input "$tmp/tracks.csv" --weights "$tmp/w.safetensors" --miss-threshold 1
for v in -1 nan inf 0x1p1 2m ''; do
  check "modes: --miss-threshold '$v'" 2 "--miss-threshold" -- $(mm good) --miss-threshold "$v"
done
check "modes: --miss-threshold 0 is a threshold" 0 "" -- $(mm good) --miss-threshold 0
check "modes: --k of a file without predicted_modes" 1 "mm_boxes_only\.csv: --k scores K-mode predictions, and the file has no predicted_modes column" -- $(mm boxes_only) --k 1
check "modes: --miss-threshold of a file without predicted_modes" 1 "mm_boxes_only\.csv: --miss-threshold scores K-mode predictions" -- $(mm boxes_only) --miss-threshold 1
check "modes: mode_probabilities without predicted_modes" 1 "mm_p_alone\.csv: a mode_probabilities column, but no predicted_modes" -- $(mm p_alone)
check "modes: predicted_attribute without predicted_bounding_box" 1 "mm_attr_alone\.csv: a predicted_attribute column is scored beside predicted_bounding_box" -- $(mm attr_alone)
check "modes: neither predicted column" 1 "mm_neither\.csv: no column 'predicted_bounding_box' \(nor 'predicted_modes'\)" -- $(mm neither)
check "modes: 6-wide modes for 2D boxes" 1 "mm_modes2d\.csv:2: row 0, column 'predicted_modes': mode 0, box 0 has more than 4 values" -- \
  evaluate --input "$tmp/mm_in2d.csv" --predictions "$tmp/mm_modes2d.csv"
check "modes: --batch-mean beyond the rows" 1 "mm_in\.csv with --batch-mean 5: batch-mean aggregation: 2 tracks make no complete batch of 5" -- $(mm noprob) --batch-mean 5
check "modes: plot needs predicted_bounding_box" 1 "mm_noprob\.csv: no column 'predicted_bounding_box' in the header" -- \
  plot --input "$tmp/mm_in.csv" --predictions "$tmp/mm_noprob.csv" --rows 0 --output "$tmp/mm.svg"
# 24 rows of 40 000 modes (2.7 MB cells, 3.8 MB of numbers each): a block would hold
# 92 MB of them; scored a row at a time, evaluate stays near one row's worth.
"$py" - "$tmp" <<'PY'
import csv, sys
out = sys.argv[1]
box = [0.0, 0.0, 10.0, 0.5, 1.7, 0.4]
mode = [box, box]
big = "[" + ", ".join(["[[0.0, 0.0, 10.0, 0.5, 1.7, 0.4], [0.0, 0.0, 10.0, 0.5, 1.7, 0.4]]"] * 40000) + "]"
with open(f"{out}/mm_big_in.csv", "w", newline="") as f, open(f"{out}/mm_big.csv", "w", newline="") as g, \
        open(f"{out}/mm_small.csv", "w", newline="") as h:
    w, v, u = (csv.writer(x, lineterminator="\n") for x in (f, g, h))
    w.writerow(["ID", "bounding_box", "future_bounding_box"])
    v.writerow(["ID", "predicted_modes"])
    u.writerow(["ID", "predicted_modes"])
    for i in range(24):
        w.writerow([i, repr([box, box]), repr([box, box])])
        v.writerow([i, big])
        u.writerow([i, repr([mode])])
PY
read -r sst srss <<<"$(rss evaluate --input "$tmp/mm_big_in.csv" --predictions "$tmp/mm_small.csv" --json)"
read -r bst brss <<<"$(rss evaluate --input "$tmp/mm_big_in.csv" --predictions "$tmp/mm_big.csv" --json)"
# Under ASan freed memory waits in its quarantine: there only the exit statuses count.
if [ "$sst" -eq 0 ] && [ "$bst" -eq 0 ] && { [ -n "${BBOXPRED_SANITIZED:-}" ] || [ "$brss" -lt $((srss + 40000)) ]; }; then
  ok "modes: 24 rows of 40 000 modes scored a row at a time: ${brss} kB, one mode ${srss} kB"
else
  bad "modes: 24 rows of 40 000 modes: exit $bst, ${brss} kB, one mode: exit $sst ${srss} kB: $(head -c 300 "$tmp/stderr.err")"
fi
rm -f "$tmp"/mm_*.csv "$tmp/rss"

finish
