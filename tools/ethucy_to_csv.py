#!/usr/bin/python3
"""Turn ETH/UCY ground-plane trajectories into 3D box samples in the PV-LSTM CSV form.

A ground point (x, y) becomes the box centre (x, 0, y) of size (0.67, 1.77, 0.73) m, so
x and z span the ground and y is vertical, as in the public code's camera frame. Samples
are windows of observe + predict rows of one pedestrian exactly --frame-step frames
apart (a gap breaks the track), every --stride rows; a frame is 'moving' when its step
(t-1 -> t; the first frame: the step to the second) exceeds --moving-threshold m/s, else
'standing'.

--protocol temporal (default): the last --holdout of each file's frame range is held
out, its first half val, its second half test; windows straddling a boundary are
dropped: ethucy_{train,val,test}_<o>_<p>.csv. --protocol loso: each provided scene
(eth, hotel, univ = students001 + students003, zara1; ZARA2 is withheld) is in turn the
test scene, and the other scenes' windows split into train and val by whole pedestrians:
"<file stem>_<id>" is val when the first 8 bytes of its sha256, big-endian, modulo
10000 fall below --val-fraction * 10000 (the same pedestrians in every fold):
ethucy_loso_<scene>_{train,val,test}_<o>_<p>.csv, and ethucy_loso_all_{train,val}_<o>_<p>.csv
over every scene. Prints the sample counts per split and scene.
"""
from __future__ import annotations

import argparse
import hashlib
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


def is_val_pedestrian(ped: str, val_fraction: float) -> bool:
    """The loso protocol's deterministic pedestrian split: ped is '<file stem>_<id>'."""
    h = int.from_bytes(hashlib.sha256(ped.encode()).digest()[:8], "big")
    return h % 10000 < round(val_fraction * 10000)


def convert_file(path: str, args: argparse.Namespace) -> dict[str, list[Sample]]:
    """The file's windows by split: train / val / test (temporal protocol), or, with
    args.protocol loso, train / val by pedestrian (the file's scene as a test scene
    takes them all)."""
    stem = os.path.splitext(os.path.basename(path))[0]
    scene = SCENE_OF_FILE.get(stem, stem)
    tracks, first, last = read_tracks(path)
    span = last - first
    val_start = first + (1.0 - args.holdout) * span
    test_start = first + (1.0 - args.holdout / 2.0) * span
    length = args.observe + args.predict
    dt = args.step_seconds
    w, h, d = args.box_size
    loso = getattr(args, "protocol", "temporal") == "loso"
    out: dict[str, list[Sample]] = {s: [] for s in SPLITS}
    for tr in tracks:
        # The id is prefixed with the file, as ids restart in every file.
        ped = f"{stem}_{tr.ped_id}"
        ped_split = ("val" if is_val_pedestrian(ped, args.val_fraction) else "train") if loso else None
        for s in windows(tr, length, args.frame_step, args.stride):
            frames = tr.frames[s:s + length]
            split = ped_split or split_of(frames, val_start, test_start)
            if split is None:
                continue
            boxes = [[x, 0.0, y, w, h, d] for x, y in tr.points[s:s + length]]
            attrs = motion_attributes(step_speeds_xz(boxes, dt), args.moving_threshold)
            out[split].append(Sample(ped, scene, frames, boxes, attrs, args.observe))
    return out


# Default directories (no machine paths): the raw data from $BBOXPRED_DATA,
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
    p.add_argument("--protocol", choices=("temporal", "loso"), default="temporal",
                   help="temporal: the end of every file is val / test; loso: leave one scene out, one fold per scene "
                        "plus an all-scenes train / val split (module docstring)")
    p.add_argument("--holdout", type=float, default=0.2,
                   help="temporal protocol: held-out final fraction of each file's frame range (half val, half test)")
    p.add_argument("--val-fraction", type=float, default=0.1,
                   help="loso protocol: fraction of the pedestrians (hashed) held out for validation")
    p.add_argument("--moving-threshold", type=float, default=0.2, help="speed (m/s) above which a step is 'moving'")
    p.add_argument("--box-size", type=float, nargs=3, default=[0.67, 1.77, 0.73], metavar=("W", "H", "D"),
                   help="box size given to every lifted point, metres")
    a = p.parse_args(argv)
    if a.observe < 2 or a.predict < 1:
        p.error("need --observe >= 2 (velocities) and --predict >= 1")
    if not 0.0 < a.holdout < 1.0:
        p.error("--holdout must lie in (0, 1)")
    if not 0.0 < a.val_fraction < 1.0:
        p.error("--val-fraction must lie in (0, 1)")
    if a.stride < 1 or a.frame_step < 1 or a.step_seconds <= 0:
        p.error("--stride, --frame-step and --step-seconds must be positive")
    return a


def write_split(path: str, samples: list[Sample], label: str) -> None:
    n = write_samples(path, samples)
    moving = sum(a == "moving" for smp in samples for a in smp.attributes)
    frames = sum(len(smp.attributes) for smp in samples)
    peds = len({smp.ped_id for smp in samples})
    print(f"{label:<12} {n:>7} samples, {peds:>5} pedestrians, {moving / max(frames, 1):.1%} of frames moving "
          f"-> {path}")


def main_loso(args: argparse.Namespace) -> int:
    """One fold per provided scene (four: ZARA2 is withheld) as the test scene, and the all-scenes split."""
    by_file: dict[str, dict[str, list[Sample]]] = {}
    for name in args.files:
        try:
            by_file[name] = convert_file(os.path.join(args.data_dir, name), args)
        except (OSError, ValueError) as e:
            raise SystemExit(f"ethucy_to_csv.py: error: {e}") from None
    scene_of = {name: SCENE_OF_FILE.get(os.path.splitext(name)[0], os.path.splitext(name)[0]) for name in args.files}
    scenes = sorted(set(scene_of.values()))
    if len(scenes) < 2:
        raise SystemExit("ethucy_to_csv.py: error: --protocol loso needs files of at least two scenes")
    print(f"{'scene (file)':<34}{'train':>8}{'val':>8}   (pedestrian split; all windows are test of its fold)")
    for name in sorted(args.files):
        got = by_file[name]
        print(f"{scene_of[name] + ' (' + name + ')':<34}{len(got['train']):>8}{len(got['val']):>8}")
    suffix = f"{args.observe}_{args.predict}.csv"
    for test_scene in [*scenes, "all"]:
        parts: dict[str, list[Sample]] = {s: [] for s in SPLITS}
        for name in args.files:
            got = by_file[name]
            if scene_of[name] == test_scene:
                parts["test"].extend(got["train"] + got["val"])
            else:
                parts["train"].extend(got["train"])
                parts["val"].extend(got["val"])
        for split in SPLITS if test_scene != "all" else ("train", "val"):
            path = os.path.join(args.out_dir, f"ethucy_loso_{test_scene}_{split}_{suffix}")
            write_split(path, parts[split], f"{test_scene} {split}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
        print(f"ethucy_to_csv.py: error: --out-dir {args.out_dir} exists and is not a directory", file=sys.stderr)
        return 1
    os.makedirs(args.out_dir, exist_ok=True)
    if args.protocol == "loso":
        return main_loso(args)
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
        write_split(path, per_split[split], split)
    return 0


if __name__ == "__main__":
    sys.exit(main())
