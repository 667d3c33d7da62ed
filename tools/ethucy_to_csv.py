#!/usr/bin/python3
"""Turn ETH/UCY ground-plane trajectories into 3D box samples in the PV-LSTM CSV form.

Lifting (issue 5): a ground-plane point (x, y) becomes the box centre (x, 0, y) with a
fixed size (w, h, d) = (0.67, 1.77, 0.73) m, so the camera-frame convention of the
public code holds: x and z span the ground, y is vertical.

Samples are windows of observe + predict consecutive rows of one pedestrian
(consecutive = frame numbers exactly --frame-step apart; a gap breaks the track),
taken at --stride. Split: in every file the last --holdout fraction of the frame range
is held out, its first half for validation and its second half for test; a window
belongs to the split its frames lie in entirely, windows straddling a boundary are
dropped. Attribute labels: 'moving' when the ground speed over a step exceeds
--moving-threshold m/s, else 'standing'; frame t takes the step t-1 -> t, the first
frame of a window the step to the second.

Writes ethucy_{train,val,test}_<observe>_<predict>.csv into --out-dir and prints the
sample counts per split and scene.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from collections import defaultdict
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import Sample, motion_attributes, step_speeds_xz, write_samples  # noqa: E402

# The standard names of the scenes each redistributed file belongs to (data README).
SCENE_OF_FILE: dict[str, str] = {
    "biwi_eth": "eth",
    "biwi_hotel": "hotel",
    "students001": "univ",
    "students003": "univ",
    "crowds_zara01": "zara1",
}
SPLITS: tuple[str, ...] = ("train", "val", "test")


@dataclass
class Track:
    ped_id: str
    frames: list[int]
    points: list[tuple[float, float]]


def read_tracks(path: str) -> tuple[list[Track], int, int]:
    """Tracks of one file, plus the file's first and last frame number."""
    rows: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != 4:
                raise ValueError(f"{path}:{lineno}: expected 'frame id x y', got {line!r}")
            try:
                frame_f, pid, x, y = (float(v) for v in parts)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: expected four numbers 'frame id x y', got {line!r}") from None
            if not all(math.isfinite(v) for v in (frame_f, pid, x, y)):
                raise ValueError(f"{path}:{lineno}: non-finite value in {line.strip()!r}")
            if frame_f != int(frame_f):
                raise ValueError(f"{path}:{lineno}: non-integer frame {parts[0]}")
            # Ids are written as floats ("1.0"); the integer is the pedestrian's name.
            pid_s = str(int(pid)) if pid == int(pid) else parts[1]
            rows[pid_s].append((int(frame_f), x, y))
    if not rows:
        raise ValueError(f"{path}: no rows")
    tracks = []
    for pid, r in rows.items():
        r.sort()
        tracks.append(Track(pid, [x[0] for x in r], [(x[1], x[2]) for x in r]))
    first = min(t.frames[0] for t in tracks)
    last = max(t.frames[-1] for t in tracks)
    return tracks, first, last


def split_of(frames: list[int], val_start: float, test_start: float) -> str | None:
    lo, hi = frames[0], frames[-1]
    if hi < val_start:
        return "train"
    if lo >= val_start and hi < test_start:
        return "val"
    if lo >= test_start:
        return "test"
    return None


def windows(track: Track, length: int, frame_step: int, stride: int):
    """Start indices of windows of `length` rows whose frames are exactly frame_step apart."""
    run_start = 0
    n = len(track.frames)
    for i in range(1, n + 1):
        if i == n or track.frames[i] - track.frames[i - 1] != frame_step:
            for s in range(run_start, i - length + 1, stride):
                yield s
            run_start = i


def convert_file(path: str, args: argparse.Namespace) -> dict[str, list[Sample]]:
    stem = os.path.splitext(os.path.basename(path))[0]
    scene = SCENE_OF_FILE.get(stem, stem)
    tracks, first, last = read_tracks(path)
    span = last - first
    val_start = first + (1.0 - args.holdout) * span
    test_start = first + (1.0 - args.holdout / 2.0) * span
    length = args.observe + args.predict
    dt = args.step_seconds
    w, h, d = args.box_size
    out: dict[str, list[Sample]] = {s: [] for s in SPLITS}
    for tr in tracks:
        for s in windows(tr, length, args.frame_step, args.stride):
            frames = tr.frames[s:s + length]
            split = split_of(frames, val_start, test_start)
            if split is None:
                continue
            boxes = [[x, 0.0, y, w, h, d] for x, y in tr.points[s:s + length]]
            attrs = motion_attributes(step_speeds_xz(boxes, dt), args.moving_threshold)
            # The id is prefixed with the file, as ids restart in every file.
            out[split].append(Sample(f"{stem}_{tr.ped_id}", scene, frames, boxes, attrs, args.observe))
    return out


# Default directories (issue 16: no machine paths): the raw data from $BBOXPRED_DATA,
# the samples into $BBOXPRED_SAMPLES, else into out/samples in the repository.
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA_ROOT = os.environ.get("BBOXPRED_DATA")
SAMPLES_ROOT = os.environ.get("BBOXPRED_SAMPLES") or os.path.join(ROOT, "out", "samples")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Example: /usr/bin/python3 tools/ethucy_to_csv.py --data-dir \"$BBOXPRED_DATA/ethucy\" "
               "--out-dir \"$BBOXPRED_SAMPLES/ethucy\" --observe 8 --predict 12",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--data-dir", default=os.path.join(DATA_ROOT, "ethucy") if DATA_ROOT else None,
                   required=not DATA_ROOT,
                   help="directory of the ETH/UCY text files (frame id x y); required unless the environment "
                        "variable BBOXPRED_DATA names the directory holding ethucy/")
    p.add_argument("--out-dir", default=os.path.join(SAMPLES_ROOT, "ethucy"),
                   help="where to write the CSV files ($BBOXPRED_SAMPLES/ethucy, else out/samples/ethucy in the "
                        "repository)")
    p.add_argument("--files", nargs="+", default=sorted(f + ".txt" for f in SCENE_OF_FILE),
                   help="file names inside --data-dir to use")
    p.add_argument("--observe", type=int, default=8, help="observed steps T_obs")
    p.add_argument("--predict", type=int, default=12, help="predicted steps T_pred")
    p.add_argument("--stride", type=int, default=1, help="rows between the starts of two windows")
    p.add_argument("--frame-step", type=int, default=10, help="frame-number difference of consecutive rows")
    p.add_argument("--step-seconds", type=float, default=0.4, help="time between consecutive rows")
    p.add_argument("--holdout", type=float, default=0.2,
                   help="held-out final fraction of each file's frame range (half val, half test)")
    p.add_argument("--moving-threshold", type=float, default=0.2, help="speed (m/s) above which a step is 'moving'")
    p.add_argument("--box-size", type=float, nargs=3, default=[0.67, 1.77, 0.73], metavar=("W", "H", "D"),
                   help="box size given to every lifted point, metres")
    a = p.parse_args(argv)
    if a.observe < 2 or a.predict < 1:
        p.error("need --observe >= 2 (velocities) and --predict >= 1")
    if not 0.0 < a.holdout < 1.0:
        p.error("--holdout must lie in (0, 1)")
    if a.stride < 1 or a.frame_step < 1 or a.step_seconds <= 0:
        p.error("--stride, --frame-step and --step-seconds must be positive")
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    os.makedirs(args.out_dir, exist_ok=True)
    per_split: dict[str, list[Sample]] = {s: [] for s in SPLITS}
    counts: dict[str, dict[str, int]] = defaultdict(lambda: {s: 0 for s in SPLITS})
    for name in args.files:
        try:
            got = convert_file(os.path.join(args.data_dir, name), args)
        except (OSError, ValueError) as e:
            raise SystemExit(f"ethucy_to_csv.py: error: {e}") from None
        stem = os.path.splitext(name)[0]
        for split in SPLITS:
            per_split[split].extend(got[split])
            counts[f"{SCENE_OF_FILE.get(stem, stem)} ({name})"][split] += len(got[split])
    print(f"{'scene (file)':<34}" + "".join(f"{s:>8}" for s in SPLITS))
    for key in sorted(counts):
        print(f"{key:<34}" + "".join(f"{counts[key][s]:>8}" for s in SPLITS))
    for split in SPLITS:
        path = os.path.join(args.out_dir, f"ethucy_{split}_{args.observe}_{args.predict}.csv")
        n = write_samples(path, per_split[split])
        moving = sum(a == "moving" for smp in per_split[split] for a in smp.attributes)
        frames = sum(len(smp.attributes) for smp in per_split[split])
        print(f"{split:<6} {n:>7} samples, {moving / max(frames, 1):.1%} of frames moving -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
