#!/usr/bin/python3
"""ETH/UCY scene files -> detections CSVs for `bboxpred replay` (docs/streaming.md): every
row of a file as one detection, `timestamp,id,frame,x,y,z,w,h,d`, timestamp = frame /
--video-fps (every 10th frame of 25 fps video: 0.4 s apart), the box lifted as
tools/ethucy_to_csv.py lifts it; sorted by frame, then id. One
<out-dir>/ethucy_<file stem>_detections.csv per input file.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import data_dir_option, write_csv  # noqa: E402
from ethucy_to_csv import BOX_SIZE, SCENE_OF_FILE, read_tracks  # noqa: E402


def detections(path: str, video_fps: float, size: Sequence[float] = BOX_SIZE) -> list[list[str]]:
    rows = sorted(((frame, pid, x, y) for pid, r in read_tracks(path).items() for frame, x, y in r),
                  key=lambda r: (r[0], int(r[1]) if r[1].isdigit() else r[1]))
    return [[repr(frame / video_fps), pid, str(frame), repr(x), "0.0", repr(y), *map(repr, size)]
            for frame, pid, x, y in rows]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    data_dir_option(p, "ethucy", "directory of the ETH/UCY text files")
    p.add_argument("--out-dir", required=True, help="where the detections CSVs go")
    p.add_argument("--files", nargs="*", default=sorted(SCENE_OF_FILE),
                   help="file stems to convert (default: every provided one)")
    p.add_argument("--video-fps", type=float, default=25.0, help="the video's frame rate (default 25)")
    args = p.parse_args(argv)
    if not args.video_fps > 0:
        p.error("--video-fps must be positive")
    if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
        p.error(f"--out-dir {args.out_dir} exists and is not a directory")
    os.makedirs(args.out_dir, exist_ok=True)
    for stem in args.files:
        try:
            rows = detections(os.path.join(args.data_dir, stem + ".txt"), args.video_fps)
        except (OSError, ValueError) as e:
            print(f"ethucy_to_detections.py: error: {e}", file=sys.stderr)
            return 1
        out = os.path.join(args.out_dir, f"ethucy_{stem}_detections.csv")
        write_csv(out, ["timestamp", "id", "frame", "x", "y", "z", "w", "h", "d"], rows)
        print(f"{out}: {len(rows)} detections")
    return 0


if __name__ == "__main__":
    sys.exit(main())
