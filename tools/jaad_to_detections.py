#!/usr/bin/python3
"""JAAD annotations -> detections CSVs for `bboxpred replay` (docs/streaming.md): every
behaviour pedestrian's box of every frame as one detection, as a tracker would emit them.

Read with tools/jaad_to_csv.py's reader, rules and split; train and val videos only. Rows
`timestamp,id,frame,x,y,w,h,cross`: timestamp = frame / --video-fps, id the old_id, the
centre box, the frame's `cross`; sorted by frame, then id (pedestrian2 before pedestrian10).
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import data_dir_option, write_csvs  # noqa: E402
from jaad_to_csv import (ARCHIVE, WITHHELD_TEXT, InputError, Track, add_split_options,  # noqa: E402
                         check_split_options, read_archive, split_videos, withheld)

PROG = "jaad_to_detections.py"
COLUMNS = ("timestamp", "id", "frame", "x", "y", "w", "h", "cross")


def _id_key(old_id: str) -> tuple[str, int]:
    m = re.fullmatch(r"(.*?)(\d*)", old_id)
    assert m is not None
    return m.group(1), int(m.group(2)) if m.group(2) else -1


def detections(video: str, tracks: list[Track], video_fps: float) -> list[list[str]]:
    """The rows of one video's behaviour pedestrians."""
    rows: dict[tuple[int, str], list[str]] = {}
    for tr in tracks:
        for frame, box, c in tr.rows:
            if (frame, tr.old_id) in rows:  # replay refuses an id twice in one frame
                raise InputError(f"{video}: {tr.old_id} has two boxes at frame {frame}")
            rows[frame, tr.old_id] = [repr(frame / video_fps), tr.old_id, str(frame), *map(repr, box), str(c)]
    return [rows[k] for k in sorted(rows, key=lambda k: (k[0], _id_key(k[1])))]


def choose(splits: dict[str, list[str]], split: str | None, names: list[str] | None) -> list[str]:
    if not names:
        return splits[split or "val"]
    chosen = []
    for name in (f"video_{int(n):04d}" if n.isdigit() else n for n in names):  # 243, 0243 or video_0243
        if withheld(name):
            raise InputError(f"--videos {name}: {WITHHELD_TEXT}: refusing to use it")
        home = next((s for s, vs in splits.items() if name in vs), None)
        if home is None:
            raise InputError(f"--videos {name}: no such video in the archive")
        if split and home != split:
            raise InputError(f"--videos {name} is a {home} video, not {split} (--split {split})")
        chosen.append(name)
    return list(dict.fromkeys(chosen))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    data_dir_option(p, "jaad", f"directory holding {ARCHIVE}")
    p.add_argument("--out-dir", required=True, help="where the detections CSVs go")
    p.add_argument("--split", choices=("train", "val"),
                   help="write every video of this split (default val); with --videos, theirs")
    p.add_argument("--videos", nargs="+", metavar="NAME", help="only these videos (video_0243 or 243)")
    p.add_argument("--video-fps", type=float, default=30.0,
                   help="frames per second of the timestamps (default 30, the shipped model's time step; "
                        "29.97, the clips' rate, gives true seconds, which replay resamples)")
    add_split_options(p)
    a = p.parse_args(argv)
    if not (a.video_fps > 0 and math.isfinite(a.video_fps)):
        p.error("--video-fps must be a finite number > 0")
    check_split_options(p, a)
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
            raise InputError(f"--out-dir {args.out_dir} exists and is not a directory")
        tracks = read_archive(os.path.join(args.data_dir, ARCHIVE), args.box_margin)
        splits = split_videos(list(tracks), int(args.train_ratio * args.num_videos),
                              int(args.val_ratio * args.num_videos))
        chosen = choose(splits, args.split, args.videos)
        if not chosen:
            raise InputError(f"the {args.split or 'val'} split holds none of the archive's "
                             f"{len(tracks)} videos")
        rows = {v: detections(v, tracks[v], args.video_fps) for v in chosen}
        # A video without behaviour pedestrians would be a header alone, which replay refuses.
        for v in (v for v in chosen if not rows[v]):
            print(f"{PROG}: note: {v} has no behaviour pedestrian: no file written", file=sys.stderr)
        out = {os.path.join(args.out_dir, f"jaad_{v}_detections.csv"): r for v, r in rows.items() if r}
        os.makedirs(args.out_dir, exist_ok=True)
        write_csvs({path: (COLUMNS, rows) for path, rows in out.items()})
    except (InputError, OSError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    for path, r in out.items():
        print(f"{path}: {len(r)} detections, {len({row[1] for row in r})} pedestrians, "
              f"frames {r[0][2]}..{r[-1][2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
