#!/usr/bin/python3
"""Turn ETH/UCY ground-plane trajectories into 3D box samples in the PV-LSTM CSV form.

A ground point (x, y) becomes the centre (x, 0, y) of a BOX_SIZE box (y is vertical, as in the
public code's camera frame). Samples are windows of one pedestrian's rows exactly FRAME_STEP
frames apart, starting at every row; a frame is 'moving' when its step (the first frame: the
step to the second) is faster than MOVING m/s. --protocol temporal holds out the end of each
file (val, then test; windows straddling a boundary are dropped); --protocol loso makes each
scene in turn the test scene and splits the others by hashed pedestrian into train and val,
the same pedestrians in every fold, plus an all-scenes train / val split (tools/README.md).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import sys
from collections import defaultdict

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import Sample, data_dir_option, samples_dir, write_samples  # noqa: E402

# The standard names of the scenes each redistributed file belongs to (ZARA2 is withheld).
SCENE_OF_FILE: dict[str, str] = {"biwi_eth": "eth", "biwi_hotel": "hotel", "students001": "univ",
                                 "students003": "univ", "crowds_zara01": "zara1"}
SPLITS: tuple[str, ...] = ("train", "val", "test")
BOX_SIZE = (0.67, 1.77, 0.73)  # w, h, d in metres
FRAME_STEP, STEP_SECONDS, MOVING = 10, 0.4, 0.2  # the files keep every 10th frame of 25 fps video


def read_tracks(path: str) -> dict[str, list[tuple[int, float, float]]]:
    """Pedestrian id -> its rows (frame, x, y), sorted by frame."""
    rows: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                frame, pid, x, y = (float(v) for v in parts)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: expected four numbers 'frame id x y', "
                                 f"got {line!r}") from None
            if not all(math.isfinite(v) for v in (frame, pid, x, y)):
                raise ValueError(f"{path}:{lineno}: non-finite value in {line.strip()!r}")
            if frame != int(frame):
                raise ValueError(f"{path}:{lineno}: non-integer frame {parts[0]}")
            # Ids are written as floats ("1.0"); the integer is the pedestrian's name.
            rows[str(int(pid)) if pid == int(pid) else parts[1]].append((int(frame), x, y))
    if not rows:
        raise ValueError(f"{path}: no rows")
    return {pid: sorted(r) for pid, r in rows.items()}


def scene_of(name: str) -> str:
    stem = os.path.splitext(os.path.basename(name))[0]
    return SCENE_OF_FILE.get(stem, stem)


def windows(frames: list[int], length: int):
    """Start indices of windows of `length` rows whose frames are exactly FRAME_STEP apart."""
    run_start = 0
    for i in range(1, len(frames) + 1):
        if i == len(frames) or frames[i] - frames[i - 1] != FRAME_STEP:
            yield from range(run_start, i - length + 1)
            run_start = i


def convert_file(path: str, args: argparse.Namespace) -> dict[str, list[Sample]]:
    """The file's windows by split: train / val / test (temporal protocol), or train / val
    by pedestrian (loso: the file's scene as a test scene takes them all)."""
    stem = os.path.splitext(os.path.basename(path))[0]
    tracks = read_tracks(path)
    first = min(r[0][0] for r in tracks.values())
    span = max(r[-1][0] for r in tracks.values()) - first
    val_start = first + (1.0 - args.holdout) * span
    test_start = first + (1.0 - args.holdout / 2.0) * span
    length = args.observe + args.predict
    out: dict[str, list[Sample]] = {s: [] for s in SPLITS}
    for pid, rows in tracks.items():
        ped = f"{stem}_{pid}"  # ids restart in every file
        frames = [r[0] for r in rows]
        if args.protocol == "loso":
            # Whole pedestrians, the same in every fold: val when the first 8 bytes of the
            # sha256 of "<file stem>_<id>", big-endian, modulo 10000 fall below --val-fraction * 10000.
            h = int.from_bytes(hashlib.sha256(ped.encode()).digest()[:8], "big")
            ped_split = "val" if h % 10000 < round(args.val_fraction * 10000) else "train"
        for s in windows(frames, length):
            lo, hi = frames[s], frames[s + length - 1]
            if args.protocol == "loso":
                split = ped_split
            elif hi < val_start:
                split = "train"
            elif val_start <= lo and hi < test_start:
                split = "val"
            elif lo >= test_start:
                split = "test"
            else:
                continue
            boxes = [[x, 0.0, y, *BOX_SIZE] for _, x, y in rows[s:s + length]]
            steps = [math.hypot(b[0] - a[0], b[2] - a[2]) / STEP_SECONDS for a, b in zip(boxes, boxes[1:])]
            attrs = ["moving" if v > MOVING else "standing" for v in [steps[0], *steps]]
            out[split].append(Sample(ped, scene_of(path), frames[s:s + length], boxes, attrs, args.observe))
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    data_dir_option(p, "ethucy", "directory of the ETH/UCY text files (frame id x y)")
    p.add_argument("--out-dir", default=samples_dir("ethucy"),
                   help="where to write the CSV files ($BBOXPRED_SAMPLES/ethucy, else out/samples/ethucy)")
    p.add_argument("--files", nargs="+", default=sorted(f + ".txt" for f in SCENE_OF_FILE),
                   help="file names inside --data-dir")
    p.add_argument("--observe", type=int, default=8, help="observed steps T_obs")
    p.add_argument("--predict", type=int, default=12, help="predicted steps T_pred")
    p.add_argument("--protocol", choices=("temporal", "loso"), default="temporal", help="the split")
    p.add_argument("--holdout", type=float, default=0.2, help="temporal: held-out end of each file")
    p.add_argument("--val-fraction", type=float, default=0.1, help="loso: share of pedestrians in val")
    a = p.parse_args(argv)
    if a.observe < 2 or a.predict < 1:
        p.error("need --observe >= 2 (velocities) and --predict >= 1")
    if not (0.0 < a.holdout < 1.0 and 0.0 < a.val_fraction < 1.0):
        p.error("--holdout and --val-fraction must lie in (0, 1)")
    return a


def write_split(path: str, samples: list[Sample], label: str) -> None:
    n = write_samples(path, samples)
    moving = sum(a == "moving" for smp in samples for a in smp.attributes)
    frames = sum(len(smp.attributes) for smp in samples)
    peds = len({smp.ped_id for smp in samples})
    print(f"{label:<12} {n:>7} samples, {peds:>5} pedestrians, "
          f"{moving / max(frames, 1):.1%} of frames moving -> {path}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
        raise SystemExit(f"ethucy_to_csv.py: error: --out-dir {args.out_dir} exists and is not a directory")
    os.makedirs(args.out_dir, exist_ok=True)
    try:
        by_file = [(name, convert_file(os.path.join(args.data_dir, name), args)) for name in args.files]
    except (OSError, ValueError) as e:
        raise SystemExit(f"ethucy_to_csv.py: error: {e}") from None
    label = {name: f"{scene_of(name)} ({name})" for name in args.files}
    if args.protocol == "temporal":
        print(f"{'scene (file)':<34}" + "".join(f"{s:>8}" for s in SPLITS))
        for name, got in sorted(by_file, key=lambda f: label[f[0]]):
            print(f"{label[name]:<34}" + "".join(f"{len(got[s]):>8}" for s in SPLITS))
        for split in SPLITS:
            write_split(os.path.join(args.out_dir, f"ethucy_{split}_{args.observe}_{args.predict}.csv"),
                        [smp for _, got in by_file for smp in got[split]], split)
        return 0
    scenes = sorted({scene_of(name) for name in args.files})
    if len(scenes) < 2:
        raise SystemExit("ethucy_to_csv.py: error: --protocol loso needs files of at least two scenes")
    print(f"{'scene (file)':<34}{'train':>8}{'val':>8}   "
          "(pedestrian split; all windows are test of its fold)")
    for name, got in sorted(by_file, key=lambda f: f[0]):
        print(f"{label[name]:<34}{len(got['train']):>8}{len(got['val']):>8}")
    for test_scene in [*scenes, "all"]:
        parts: dict[str, list[Sample]] = {s: [] for s in SPLITS}
        for name, got in by_file:  # the test scene's files: every window, train's then val's
            held_out = scene_of(name) == test_scene
            parts["test" if held_out else "train"] += got["train"]
            parts["test" if held_out else "val"] += got["val"]
        for split in SPLITS if test_scene != "all" else ("train", "val"):
            csv_name = f"ethucy_loso_{test_scene}_{split}_{args.observe}_{args.predict}.csv"
            write_split(os.path.join(args.out_dir, csv_name), parts[split], f"{test_scene} {split}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
