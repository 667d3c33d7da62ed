#!/usr/bin/python3
"""ETH/UCY scene files -> detections CSVs for `bboxpred replay`: every row of a file as
one detection, as a tracker would emit them (docs/streaming.md).

Each output row is `timestamp,id,frame,x,y,z,w,h,d`: timestamp = frame / --video-fps
(the files keep every 10th frame of 25 fps video, so 0.4 s apart: the 2.5 Hz of the
shipped ETH/UCY model), id the pedestrian's, and the box lifted as tools/ethucy_to_csv.py
lifts it: centre (x, 0, y), size --box-size (0.67 x 1.77 x 0.73 m). Rows are sorted by frame, then
id. Writes <out-dir>/ethucy_<file stem>_detections.csv per input file.
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csv  # noqa: E402
from ethucy_to_csv import SCENE_OF_FILE, read_tracks  # noqa: E402


def detections(path: str, video_fps: float, size: list[float]) -> list[list[str]]:
    tracks, _, _ = read_tracks(path)
    rows = []
    for t in tracks:
        for frame, (x, y) in zip(t.frames, t.points):
            rows.append((frame, t.ped_id, x, y))
    rows.sort(key=lambda r: (r[0], int(r[1]) if r[1].isdigit() else r[1]))
    w, h, d = size
    return [[repr(frame / video_fps), ped, str(frame), repr(x), "0.0", repr(y), repr(w), repr(h), repr(d)]
            for frame, ped, x, y in rows]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    data = os.environ.get("BBOXPRED_DATA")
    p.add_argument("--data-dir", default=os.path.join(data, "ethucy") if data else None,
                   help="directory of the ETH/UCY text files (default $BBOXPRED_DATA/ethucy)")
    p.add_argument("--out-dir", required=True, help="where the detections CSVs go")
    p.add_argument("--files", nargs="*", default=sorted(SCENE_OF_FILE),
                   help="file stems to convert (default: every provided one)")
    p.add_argument("--box-size", type=float, nargs=3, default=[0.67, 1.77, 0.73], metavar=("W", "H", "D"),
                   help="the fixed box size, m (default 0.67 1.77 0.73, as tools/ethucy_to_csv.py)")
    p.add_argument("--video-fps", type=float, default=25.0, help="the video's frame rate (default 25)")
    args = p.parse_args(argv)
    if not args.data_dir:
        p.error("--data-dir is required when BBOXPRED_DATA is unset")
    if not args.video_fps > 0:
        p.error("--video-fps must be positive")
    if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
        p.error(f"--out-dir {args.out_dir} exists and is not a directory")
    os.makedirs(args.out_dir, exist_ok=True)
    for stem in args.files:
        src = os.path.join(args.data_dir, stem + ".txt")
        try:
            rows = detections(src, args.video_fps, args.box_size)
        except (OSError, ValueError) as e:
            print(f"ethucy_to_detections.py: error: {e}", file=sys.stderr)
            return 1
        out = os.path.join(args.out_dir, f"ethucy_{stem}_detections.csv")
        write_csv(out, ["timestamp", "id", "frame", "x", "y", "z", "w", "h", "d"], rows)
        print(f"{out}: {len(rows)} detections")
    return 0


if __name__ == "__main__":
    sys.exit(main())
