#!/usr/bin/python3
"""JAAD annotations -> 2D box samples with crossing labels, in the public PV-LSTM CSV form.

Reproduces the sample selection of the public code's 2D task (vita-epfl/
bounding-box-prediction, '2D_bounding_box-intention'): JAAD's generate_database,
preprocess/jaad_preprocessor.py and datasets/jaad.py, which writes
jaad_<split>_<input>_<output>_<stride>.csv. --data-dir holds jaad_annotations.tar.xz
(read in place) or is a JAAD clone (annotations/<video>.xml). Every rule (videos and
split, tracks, rows, windows, drops and labels, columns, box checks) is listed in
tools/README.md, "JAAD (the 2D task)". Prints, per split, the samples (crossing / not),
the pedestrians, the windows spanning a frame gap and the mean centre speed in pixels per
frame; then the splits written.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tarfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csvs  # noqa: E402

ARCHIVE = "jaad_annotations.tar.xz"
# The JAAD interface's mapping of the per-frame `cross` behaviour.
CROSS_VALUES: dict[str, int] = {"not-crossing": 0, "crossing": 1, "irrelevant": -1}
COLUMNS: tuple[str, ...] = ("ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename",
                            "crossing_obs", "crossing_true", "label")
# The public code's test videos of the full dataset: not in this project's data, on purpose
# (data README). read_archive and split_videos refuse them unless asked (jaad_to_detections.py
# keeps refusing them); this tool writes them as the test split.
WITHHELD = range(312, 347)
ANNOTATIONS = "annotations"
PROG = "jaad_to_csv.py"


class InputError(ValueError):
    """Bad input: reported as one line, without a traceback."""


@dataclass
class Track:
    """One behaviour pedestrian of a video, as generate_database keeps it."""

    old_id: str
    frames: list[int]
    boxes: list[tuple[float, float, float, float]]  # xtl, ytl, xbr, ybr
    cross: list[int]


@dataclass
class Window:
    """One sample row of the dataset class."""

    ped: int
    video: str
    frames: list[int]
    boxes: list[list[float]]      # input + output centre boxes [x, y, w, h]
    cross: list[float]            # input + output per-frame cross values


def _box_attr(box: ET.Element, name: str, where: str) -> str:
    node = box.find(f"./attribute[@name='{name}']")
    if node is None or node.text is None:
        raise InputError(f"{where}: box without attribute {name!r}")
    return node.text


def _number(text: str | None, where: str, what: str) -> float:
    try:
        v = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: {what} is not a number: {text!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: {what} is not finite: {text!r}")
    return v


def _integer(text: str | None, where: str, what: str) -> int:
    try:
        return int(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: {what} is not an integer: {text!r}") from None


def parse_video(where: str, data: bytes, margin: float) -> list[Track]:
    """The behaviour pedestrians of one annotations XML file, in generate_database's order."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise InputError(f"{where}: not valid XML ({e})") from None
    width = _integer(root.findtext("./meta/task/original_size/width"), where, "original_size/width")
    height = _integer(root.findtext("./meta/task/original_size/height"), where, "original_size/height")
    num_frames = _integer(root.findtext("./meta/task/size"), where, "task/size")
    by_id: dict[str, Track | None] = {}
    for t in root.findall("./track"):
        boxes = t.findall("./box")
        if not boxes:
            raise InputError(f"{where}: a track without boxes")
        new_id = _box_attr(boxes[0], "id", where)
        old_id = _box_attr(boxes[0], "old_id", where)
        if "pedestrian" not in old_id:
            by_id[new_id] = None  # a later same-id track replaces it, as in the dict there
            continue
        tr = Track(old_id, [], [], [])
        for b in boxes:
            frame = _integer(b.get("frame"), where, f"{new_id}: frame")
            at = f"{where}: {new_id} frame {frame}"
            if not 0 <= frame < num_frames:
                raise InputError(f"{at}: frame outside [0, {num_frames})")
            xtl, ytl, xbr, ybr = (_number(b.get(k), at, k) for k in ("xtl", "ytl", "xbr", "ybr"))
            if xbr < xtl or ybr < ytl:
                raise InputError(f"{at}: inverted box xtl={xtl} ytl={ytl} xbr={xbr} ybr={ybr}")
            if min(xtl, ytl) < -margin or xbr > width + margin or ybr > height + margin:
                raise InputError(f"{at}: box ({xtl}, {ytl}, {xbr}, {ybr}) lies outside the {width} x {height} "
                                 f"frame by more than {margin:g} px (--box-margin)")
            cross = _box_attr(b, "cross", at)
            if cross not in CROSS_VALUES:
                raise InputError(f"{at}: unknown cross value {cross!r}, expected one of {sorted(CROSS_VALUES)}")
            tr.frames.append(frame)
            tr.boxes.append((xtl, ytl, xbr, ybr))
            tr.cross.append(CROSS_VALUES[cross])
        by_id[new_id] = tr
    return [tr for tr in by_id.values() if tr is not None]


def _video_of(where: str, name: str, allow_test: bool) -> str:
    """The video id of annotations/<name> (its name up to the first '.', as the JAAD interface takes it)."""
    if not name.endswith(".xml"):
        raise InputError(f"{where}: not an .xml file in annotations/")
    video = name.split(".")[0]
    num = re.fullmatch(r"video_(\d+)", video)
    if not allow_test and num and int(num.group(1)) in WITHHELD:
        raise InputError(f"{where}: holds {video}, one of the withheld test videos "
                         f"video_{WITHHELD[0]:04d}-video_{WITHHELD[-1]:04d}: refusing to use it")
    return video


def read_archive(path: str, margin: float, allow_test: bool = False) -> dict[str, list[Track]]:
    """Video id -> behaviour pedestrians, in sorted video order, from annotations/ of the archive.

    Without allow_test, an archive holding one of the WITHHELD videos is refused."""
    if not os.path.isfile(path):
        raise InputError(f"no annotations archive {path} (--data-dir names the directory holding {ARCHIVE})")
    out: dict[str, list[Track]] = {}
    try:
        with tarfile.open(path, "r:*") as tar:
            for m in tar:
                parts = m.name.strip("/").split("/")
                # annotations/<video>.xml, at the top or under one directory (a repository snapshot)
                if len(parts) < 2 or parts[-2] != ANNOTATIONS or len(parts) > 3 or not m.isfile():
                    continue
                if not parts[-1].endswith(".xml"):
                    raise InputError(f"{path}: {m.name}: not an .xml file in annotations/")
                video = _video_of(path, parts[-1], allow_test)
                if video in out:
                    raise InputError(f"{path}: {video} appears twice")
                f = tar.extractfile(m)
                assert f is not None
                out[video] = parse_video(f"{path}: {m.name}", f.read(), margin)
    except (tarfile.TarError, EOFError, OSError) as e:
        if isinstance(e, InputError):
            raise
        raise InputError(f"{path}: cannot read the archive ({e})") from None
    if not out:
        raise InputError(f"{path}: no annotations/*.xml files")
    return dict(sorted(out.items()))


def read_directory(path: str, margin: float, allow_test: bool = False) -> dict[str, list[Track]]:
    """The same from a JAAD clone's annotations/ directory (path): every entry must be a <video>.xml file."""
    out: dict[str, list[Track]] = {}
    try:
        names = sorted(os.listdir(path))
        for name in names:
            where = os.path.join(path, name)
            if not os.path.isfile(where):
                raise InputError(f"{where}: not an .xml file in annotations/")
            video = _video_of(where, name, allow_test)
            if video in out:
                raise InputError(f"{path}: {video} appears twice")
            with open(where, "rb") as f:
                out[video] = parse_video(where, f.read(), margin)
    except OSError as e:
        raise InputError(f"{e.filename or path}: cannot read ({e.strerror or e})") from None
    if not out:
        raise InputError(f"{path}: no annotations/*.xml files")
    return dict(sorted(out.items()))


def read_annotations(data_dir: str, margin: float, allow_test: bool = False) -> tuple[dict[str, list[Track]], str]:
    """From --data-dir: its jaad_annotations.tar.xz, else its annotations/ directory (a JAAD clone).
    Returns the videos and the path read."""
    archive = os.path.join(data_dir, ARCHIVE)
    directory = os.path.join(data_dir, ANNOTATIONS)
    if os.path.isfile(archive):
        if os.path.isdir(directory):
            print(f"{PROG}: note: {data_dir} holds both {ARCHIVE} and {ANNOTATIONS}/: reading the archive",
                  file=sys.stderr)
        return read_archive(archive, margin, allow_test), archive
    if os.path.isdir(directory):
        return read_directory(directory, margin, allow_test), directory
    raise InputError(f"no annotations archive {archive} and no {ANNOTATIONS}/ directory in {data_dir} (--data-dir "
                     f"names the directory holding {ARCHIVE}, or a JAAD clone holding {ANNOTATIONS}/*.xml)")


def split_videos(videos: list[str], n_train: int, n_val: int, with_test: bool = False) -> dict[str, list[str]]:
    """The public preprocessor's split by position: train, val and (with_test) test, the videos after them.
    Without with_test, videos after train + val are refused."""
    if len(videos) > n_train + n_val and not with_test:
        extra = videos[n_train + n_val:]
        raise InputError(f"{len(videos)} videos, more than train + val = {n_train} + {n_val}: {extra[0]}... would "
                         f"be test videos, which are withheld; refusing to use them")
    out = {"train": videos[:n_train], "val": videos[n_train:n_train + n_val]}
    if with_test:
        out["test"] = videos[n_train + n_val:]
    return out


def split_windows(videos: list[str], tracks: dict[str, list[Track]], observe: int, predict: int,
                  stride: int) -> list[Window]:
    """The dataset class's windows (before the crossing drop) of one split's videos."""
    wins: list[Window] = []
    new_index = 0
    for video in videos:
        # Renumber the video's old_ids in order of first appearance; rows of one ID sorted by frame.
        rows: dict[str, list[tuple[int, list[float], int]]] = {}
        for tr in tracks[video]:
            got = rows.setdefault(tr.old_id, [])
            for frame, (xtl, ytl, xbr, ybr), c in zip(tr.frames, tr.boxes, tr.cross):
                w, h = abs(xtl - xbr), abs(ytl - ybr)
                got.append((frame, [xtl + w / 2, ytl + h / 2, w, h], c))
        for got in rows.values():
            new_index += 1
            got.sort(key=lambda r: r[0])
            n = len(got)
            k = 0
            while k + observe + predict <= n:
                part = got[k:k + observe + predict]
                wins.append(Window(new_index, video, [r[0] for r in part], [r[1] for r in part],
                                   [float(r[2]) for r in part]))
                k += stride
    return wins


def sample_row(win: Window, observe: int, scene_root: str) -> list[str] | None:
    """The CSV row of a window, or None when the pedestrian crosses during observation."""
    obs, fut = win.cross[:observe], win.cross[observe:]
    if 1.0 in obs:
        return None
    scene = os.path.join(scene_root, "scene", win.video.replace("video_", ""))
    return [repr(float(win.ped)), str(win.boxes[:observe]), str(win.boxes[observe:]),
            str([scene] * observe), str(["%04d.png" % f for f in win.frames[:observe]]),
            str(obs), str(fut), repr(1.0 if 1.0 in fut else 0.0)]


def centre_speed(wins: list[Window]) -> float:
    steps = [math.hypot(b[0] - a[0], b[1] - a[1]) for w in wins for a, b in zip(w.boxes, w.boxes[1:])]
    return sum(steps) / max(len(steps), 1)


DATA_ROOT = os.environ.get("BBOXPRED_DATA")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLES_ROOT = os.environ.get("BBOXPRED_SAMPLES")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog=PROG, description=__doc__.split("\n\n")[0],
        epilog="Example: /usr/bin/python3 tools/jaad_to_csv.py --data-dir \"$BBOXPRED_DATA/jaad\" "
               "--out-dir out/samples/jaad --input 16 --output 16 --stride 16",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--data-dir", default=os.path.join(DATA_ROOT, "jaad") if DATA_ROOT else None,
                   required=not DATA_ROOT,
                   help=f"directory holding {ARCHIVE}, or a JAAD clone (a directory holding {ANNOTATIONS}/*.xml); "
                        "required unless the environment variable BBOXPRED_DATA names the directory holding jaad/")
    p.add_argument("--out-dir", default=os.path.join(SAMPLES_ROOT, "jaad") if SAMPLES_ROOT
                   else os.path.join(ROOT, "out", "samples", "jaad"),
                   help="where to write jaad_{train,val,test}_<input>_<output>_<stride>.csv, the splits that have "
                        "videos ($BBOXPRED_SAMPLES/jaad, else out/samples/jaad in the repository, as the other "
                        "data tools)")
    p.add_argument("--input", type=int, default=16, help="observed boxes per sample")
    p.add_argument("--output", type=int, default=16, help="future boxes per sample")
    p.add_argument("--stride", type=int, default=16, help="rows between the starts of two windows of a track")
    p.add_argument("--skip", type=int, default=1,
                   help="the public reader's frame skip; it does not change the CSV (only the shapes printed)")
    p.add_argument("--num-videos", type=int, default=346,
                   help="the video count the split ratios multiply (the public preprocessor's constant)")
    p.add_argument("--train-ratio", type=float, default=0.7, help="first int(ratio * --num-videos) videos: train")
    p.add_argument("--val-ratio", type=float, default=0.2, help="next int(ratio * --num-videos) videos: val")
    p.add_argument("--box-margin", type=float, default=8.0,
                   help="pixels a box corner may lie outside its video's frame before the box is an error")
    p.add_argument("--scene-root", default="",
                   help="prefix of the scenefolderpath cells (the public code's JAAD directory); empty: relative "
                        "'scene/<video number>'")
    a = p.parse_args(argv)
    if a.input < 2 or a.output < 1 or a.stride < 1 or a.skip < 1:
        p.error("need --input >= 2 (velocities), --output >= 1, --stride >= 1 and --skip >= 1")
    check_split_options(p, a)
    return a


def check_split_options(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """The split and box options this tool and jaad_to_detections.py share."""
    if a.num_videos < 1 or not (0.0 <= a.train_ratio <= 1.0 and 0.0 <= a.val_ratio <= 1.0) \
            or a.train_ratio + a.val_ratio > 1.0:
        p.error("need --num-videos >= 1 and ratios in [0, 1] with --train-ratio + --val-ratio <= 1")
    if not (a.box_margin >= 0.0 and math.isfinite(a.box_margin)):
        p.error("--box-margin must be a finite number >= 0")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
            raise InputError(f"--out-dir {args.out_dir} exists and is not a directory")
        tracks, source = read_annotations(args.data_dir, args.box_margin, allow_test=True)
        n_train = int(args.train_ratio * args.num_videos)
        n_val = int(args.val_ratio * args.num_videos)
        splits = split_videos(list(tracks), n_train, n_val, with_test=True)
        suffix = f"{args.input}_{args.output}_{args.stride}.csv"
        out: dict[str, list[list[str]]] = {}
        report: list[str] = []
        notes: list[str] = []
        written: list[str] = []
        missing: list[str] = []
        for split, videos in splits.items():
            if not videos:
                if split == "test":
                    why = f"no video after the first {n_train} + {n_val} = {n_train + n_val}"
                elif (n_train if split == "train" else n_val) == 0:
                    why = f"--{split}-ratio gives it no video"
                else:
                    why = f"no video after the first {n_train}"
                missing.append(f"{split} ({why}; the annotations hold {len(tracks)} videos)")
                stale = os.path.join(args.out_dir, f"jaad_{split}_{suffix}")
                if os.path.exists(stale):
                    notes.append(f"{stale} is left from an earlier run: no {split} video here")
                continue
            if split != "test":
                for v in videos:
                    num = re.fullmatch(r"video_(\d+)", v)
                    if num and int(num.group(1)) in WITHHELD:
                        notes.append(f"{v}, a test video of the full dataset, falls into {split} here: the split "
                                     f"is by position and {source} lacks videos before it")
                        break
            written.append(split)
            wins = split_windows(videos, tracks, args.input, args.output, args.stride)
            kept = [(w, r) for w in wins if (r := sample_row(w, args.input, args.scene_root)) is not None]
            rows = [r for _, r in kept]
            crossing = sum(r[-1] == "1.0" for r in rows)
            peds = sum(len({t.old_id for t in tracks[v]}) for v in videos)
            gaps = sum(any(b - a != 1 for a, b in zip(w.frames, w.frames[1:])) for w, _ in kept)
            path = os.path.join(args.out_dir, f"jaad_{split}_{suffix}")
            out[path] = rows
            report.append(
                f"{split:<5} {len(videos):>3} videos ({videos[0]}..{videos[-1]}), {peds:>4} behaviour pedestrians, "
                f"{len(wins):>5} windows, {len(wins) - len(rows):>4} dropped (crossing while observed), "
                f"{len(rows):>5} samples: {crossing} crossing / {len(rows) - crossing} not, "
                f"{len({w.ped for w, _ in kept})} pedestrians, {gaps} spanning a frame gap, "
                f"mean centre speed {centre_speed([w for w, _ in kept]):.3f} px/frame -> {path}")
        if len(tracks) < n_train + n_val:
            print(f"{PROG}: note: {len(tracks)} videos, fewer than train + val = {n_train} + {n_val}",
                  file=sys.stderr)
        for note in notes:
            print(f"{PROG}: note: {note}", file=sys.stderr)
        os.makedirs(args.out_dir, exist_ok=True)
        write_csvs({path: (COLUMNS, rows) for path, rows in out.items()})
    except InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    for line in report:
        print(line)
    print(f"splits written: {', '.join(written)}" + (f"; not written: {', '.join(missing)}" if missing else ""))
    t_obs = len(range(0, args.input, args.skip))
    t_pred = len(range(0, args.output, args.skip))
    print(f"read with skip {args.skip}: {t_obs} observed boxes ({t_obs - 1} velocities), {t_pred} predicted")
    return 0


if __name__ == "__main__":
    sys.exit(main())
