#!/usr/bin/env bash
# `bboxpred predict --threads 2` (and --batch splits) equals one thread bit for bit, in
# float and double, over a few thousand tracks of mixed lengths. scripts/test.sh also
# runs it on a ThreadSanitizer build.
# usage: tests/cli_threads.sh path/to/bboxpred
set -euo pipefail
source "$(dirname "$0")/cli_lib.sh"
"$py" "$here/tools/make_tracks.py" "$tmp/a.csv" --tracks 1500 --observe 4 --seed 1
"$py" "$here/tools/make_tracks.py" "$tmp/b.csv" --tracks 1500 --observe 6 --seed 2
# Interleave the two lengths in runs, so that batches end at length changes too.
paste -d '\n' <(tail -n +2 "$tmp/a.csv") <(tail -n +2 "$tmp/b.csv") | sed 's/^[0-9]*,/0,/' |
  (head -1 "$tmp/a.csv"; cat) > "$tmp/tracks.csv"
for w in h96_o4p4_attr_last h100_o4p4_feedback_used; do
  for mode in "" --double; do
    "$bin" predict --weights "$here/tests/fixtures/$w.safetensors" --input "$tmp/tracks.csv" --output "$tmp/one.csv" $mode 2>/dev/null
    for opts in "--threads 2" "--threads 2 --batch 7" "--threads 3 --batch 64"; do
      "$bin" predict --weights "$here/tests/fixtures/$w.safetensors" --input "$tmp/tracks.csv" --output "$tmp/many.csv" \
        $mode $opts 2>/dev/null
      if cmp -s "$tmp/one.csv" "$tmp/many.csv"; then ok "$w $mode $opts"; else bad "$w $mode $opts differs from one thread"; fi
    done
  done
done
finish
