#!/usr/bin/python3
"""JAAD annotations -> detections CSVs for `bboxpred replay`: every behaviour pedestrian's
box of every frame as one detection, as a tracker would emit them (docs/streaming.md).

The archive is read in place by tools/jaad_to_csv.py's reader, with its rules: behaviour
pedestrians only (old_id containing 'pedestrian'), the split by sorted video order (first
int(0.7 * 346) = 242 videos train, next 69 val), and the withheld test videos 0312-0346
refused. Only train or val videos are written: --split (default val) picks a split's
videos, --videos names some of them.

Each output row is `timestamp,id,frame,x,y,w,h,cross`: timestamp = frame / --video-fps,
id the pedestrian's old_id, the box as tools/jaad_to_csv.py makes it (centre
x = xtl + w/2, y = ytl + h/2, w = |xtl - xbr|, h = |ytl - ybr|, pixels of the video's
frame), and the frame's `cross` (0 not crossing, 1 crossing, -1 irrelevant; replay ignores
`frame` and `cross`). Rows are sorted by frame, then id (pedestrian2 before pedestrian10).
Writes <out-dir>/jaad_<video>_detections.csv per video, each atomically.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csvs  # noqa: E402
from jaad_to_csv import ARCHIVE, WITHHELD, InputError, check_split_options, read_archive, split_videos  # noqa: E402

PROG = "jaad_to_detections.py"
COLUMNS = ("timestamp", "id", "frame", "x", "y", "w", "h", "cross")


def _id_key(old_id: str) -> tuple[str, int]:
    m = re.fullmatch(r"(.*?)(\d*)", old_id)
    assert m is not None
    return m.group(1), int(m.group(2)) if m.group(2) else -1


def detections(video: str, tracks: list, video_fps: float) -> list[list[str]]:
    """The rows of one video's behaviour pedestrians (jaad_to_csv's Track list)."""
    rows: dict[tuple[int, str], tuple[float, float, float, float, int]] = {}
    for tr in tracks:
        for frame, (xtl, ytl, xbr, ybr), c in zip(tr.frames, tr.boxes, tr.cross):
            if (frame, tr.old_id) in rows:  # replay refuses an id twice in one frame
                raise InputError(f"{video}: {tr.old_id} has two boxes at frame {frame}")
            w, h = abs(xtl - xbr), abs(ytl - ybr)
            rows[frame, tr.old_id] = (xtl + w / 2, ytl + h / 2, w, h, c)
    return [[repr(frame / video_fps), ped, str(frame), *(repr(v) for v in rows[frame, ped][:4]),
             str(rows[frame, ped][4])]
            for frame, ped in sorted(rows, key=lambda k: (k[0], _id_key(k[1])))]


def video_name(name: str) -> str:
    """'video_0243', '0243' or '243' -> 'video_0243'."""
    return f"video_{int(name):04d}" if name.isdigit() else name


def choose(videos: list[str], splits: dict[str, list[str]], split: str | None, names: list[str] | None) -> list[str]:
    if not names:
        return splits[split or "val"]
    chosen = []
    for name in map(video_name, names):
        num = re.fullmatch(r"video_(\d+)", name)
        if num and int(num.group(1)) in WITHHELD:
            raise InputError(f"--videos {name}: one of the withheld test videos "
                             f"video_{WITHHELD[0]:04d}-video_{WITHHELD[-1]:04d}: refusing to use it")
        if name not in videos:
            raise InputError(f"--videos {name}: no such video in the archive")
        home = next(s for s, vs in splits.items() if name in vs)
        if split and home != split:
            raise InputError(f"--videos {name} is a {home} video, not {split} (--split {split})")
        if name not in chosen:
            chosen.append(name)
    return chosen


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: /usr/bin/python3 tools/jaad_to_detections.py --data-dir \"$BBOXPRED_DATA/jaad\" "
               "--out-dir \"$BBOXPRED_SAMPLES/detections\" --videos video_0243")
    data = os.environ.get("BBOXPRED_DATA")
    p.add_argument("--data-dir", default=os.path.join(data, "jaad") if data else None,
                   help=f"directory holding {ARCHIVE} (default $BBOXPRED_DATA/jaad)")
    p.add_argument("--out-dir", required=True, help="where the detections CSVs go")
    p.add_argument("--split", choices=("train", "val"),
                   help="write every video of this split (default val); with --videos, the videos must be of it")
    p.add_argument("--videos", nargs="+", metavar="NAME",
                   help="only these train or val videos (video_0243 or 0243)")
    p.add_argument("--video-fps", type=float, default=30.0,
                   help="frames per second of the timestamps (default 30). JAAD's clips run at 29.97 fps, but "
                        "the shipped 2D model was trained on consecutive frames as its time steps and records "
                        "fps 30: with 30, every frame lands exactly on the model's grid, as in training (no "
                        "interpolation). 29.97 gives true seconds (0.1%% longer); replay then resamples the "
                        "frames to its 1/30 s grid")
    p.add_argument("--num-videos", type=int, default=346,
                   help="the video count the split ratios multiply (default 346, as tools/jaad_to_csv.py)")
    p.add_argument("--train-ratio", type=float, default=0.7, help="first int(ratio * --num-videos) videos: train")
    p.add_argument("--val-ratio", type=float, default=0.2, help="next int(ratio * --num-videos) videos: val")
    p.add_argument("--box-margin", type=float, default=8.0,
                   help="pixels a box corner may lie outside its video's frame before the box is an error (default 8)")
    a = p.parse_args(argv)
    if not a.data_dir:
        p.error("--data-dir is required when BBOXPRED_DATA is unset")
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
        chosen = choose(list(tracks), splits, args.split, args.videos)
        if not chosen:
            raise InputError(f"the {args.split or 'val'} split holds none of the archive's {len(tracks)} videos")
        out = {v: detections(v, tracks[v], args.video_fps) for v in chosen}
        # A video without behaviour pedestrians would be a header alone, which replay refuses.
        for v in [v for v, rows in out.items() if not rows]:
            print(f"{PROG}: note: {v} has no behaviour pedestrian: no file written", file=sys.stderr)
            del out[v]
        os.makedirs(args.out_dir, exist_ok=True)
        paths = {video: os.path.join(args.out_dir, f"jaad_{video}_detections.csv") for video in out}
        write_csvs({paths[video]: (COLUMNS, rows) for video, rows in out.items()})
    except (InputError, OSError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    for video, rows in out.items():
        peds = len({r[1] for r in rows})
        print(f"{paths[video]}: {len(rows)} detections, {peds} pedestrians, "
              f"frames {rows[0][2] if rows else '-'}..{rows[-1][2] if rows else '-'}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
