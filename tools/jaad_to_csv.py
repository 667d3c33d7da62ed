#!/usr/bin/python3
"""JAAD annotations -> 2D box samples with crossing labels, in the public PV-LSTM CSV form.

Reproduces the public code's 2D task (vita-epfl/bounding-box-prediction,
'2D_bounding_box-intention'): JAAD's generate_database, preprocess/jaad_preprocessor.py and
datasets/jaad.py, which writes jaad_<split>_<input>_<output>_<stride>.csv. Every rule is listed
in tools/README.md, "JAAD (the 2D task)". Prints, per split, the samples (crossing / not), the
pedestrians, the windows spanning a frame gap and the mean centre speed in pixels per frame.
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import re
import sys
import tarfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any, Callable, Iterable

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import data_dir_option, samples_dir, write_csvs  # noqa: E402

ARCHIVE = "jaad_annotations.tar.xz"
# The JAAD interface's mapping of the per-frame `cross` behaviour.
CROSS_VALUES: dict[str, int] = {"not-crossing": 0, "crossing": 1, "irrelevant": -1}
COLUMNS: tuple[str, ...] = ("ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename",
                            "crossing_obs", "crossing_true", "label")
# The public code's test videos of the full dataset: not in this project's data, on purpose
# (data README). The readers refuse them unless asked (jaad_to_detections.py always does).
WITHHELD = range(312, 347)
WITHHELD_TEXT = f"one of the withheld test videos video_{WITHHELD[0]:04d}-video_{WITHHELD[-1]:04d}"
PROG = "jaad_to_csv.py"


class InputError(ValueError):
    """Bad input: reported as one line, without a traceback."""


@dataclass
class Track:
    """One behaviour pedestrian of a video, as generate_database keeps it."""

    old_id: str
    rows: list[tuple[int, list[float], int]]  # frame, centre box [x, y, w, h], cross


def withheld(video: str) -> bool:
    num = re.fullmatch(r"video_(\d+)", video)
    return bool(num) and int(num.group(1)) in WITHHELD


def _number(text: str | None, where: str, what: str, kind: type = float) -> float:
    try:
        v = kind(text)
    except (TypeError, ValueError):
        kind_name = "an integer" if kind is int else "a number"
        raise InputError(f"{where}: {what} is not {kind_name}: {text!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: {what} is not finite: {text!r}")
    return v


def parse_video(where: str, data: bytes, margin: float) -> list[Track]:
    """The behaviour pedestrians of one annotations XML file, in generate_database's order."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise InputError(f"{where}: not valid XML ({e})") from None
    width, height, num_frames = (_number(root.findtext(f"./meta/task/{k}"), where, k, int)
                                 for k in ("original_size/width", "original_size/height", "size"))

    def attr(box: ET.Element, name: str, at: str) -> str:
        node = box.find(f"./attribute[@name='{name}']")
        if node is None or node.text is None:
            raise InputError(f"{at}: box without attribute {name!r}")
        return node.text

    by_id: dict[str, Track | None] = {}
    for t in root.findall("./track"):
        boxes = t.findall("./box")
        if not boxes:
            raise InputError(f"{where}: a track without boxes")
        new_id, old_id = attr(boxes[0], "id", where), attr(boxes[0], "old_id", where)
        if "pedestrian" not in old_id:
            by_id[new_id] = None  # a later same-id track replaces an earlier one, as in the dict there
            continue
        by_id[new_id] = tr = Track(old_id, [])
        for b in boxes:
            frame = _number(b.get("frame"), where, f"{new_id}: frame", int)
            at = f"{where}: {new_id} frame {frame}"
            if not 0 <= frame < num_frames:
                raise InputError(f"{at}: frame outside [0, {num_frames})")
            xtl, ytl, xbr, ybr = (_number(b.get(k), at, k) for k in ("xtl", "ytl", "xbr", "ybr"))
            if xbr < xtl or ybr < ytl:
                raise InputError(f"{at}: inverted box xtl={xtl} ytl={ytl} xbr={xbr} ybr={ybr}")
            if min(xtl, ytl) < -margin or xbr > width + margin or ybr > height + margin:
                raise InputError(f"{at}: box ({xtl}, {ytl}, {xbr}, {ybr}) lies outside the {width} x "
                                 f"{height} frame by more than {margin:g} px (--box-margin)")
            cross = attr(b, "cross", at)
            if cross not in CROSS_VALUES:
                raise InputError(f"{at}: unknown cross value {cross!r}, "
                                 f"expected one of {sorted(CROSS_VALUES)}")
            w, h = abs(xtl - xbr), abs(ytl - ybr)
            tr.rows.append((frame, [xtl + w / 2, ytl + h / 2, w, h], CROSS_VALUES[cross]))
    return [tr for tr in by_id.values() if tr is not None]


def _read_videos(path: str, entries: Iterable[tuple[str, str, Any]], load: Callable[[Any], bytes],
                 margin: float, allow_test: bool) -> dict[str, list[Track]]:
    """Video id -> behaviour pedestrians, in sorted video order, from the (where, file name,
    key for load) entries of annotations/. The video id is the name up to its first '.', as
    the JAAD interface takes it; without allow_test, a WITHHELD video is refused."""
    out: dict[str, list[Track]] = {}
    for where, name, key in entries:
        video = name.split(".")[0]
        if not name.endswith(".xml"):
            raise InputError(f"{where}: not an .xml file in annotations/")
        if not allow_test and withheld(video):
            raise InputError(f"{where}: holds {video}, {WITHHELD_TEXT}: refusing to use it")
        if video in out:
            raise InputError(f"{path}: {video} appears twice")
        out[video] = parse_video(where, load(key), margin)
    if not out:
        raise InputError(f"{path}: no annotations/*.xml files")
    return dict(sorted(out.items()))


def read_archive(path: str, margin: float, allow_test: bool = False) -> dict[str, list[Track]]:
    """The videos of the archive's annotations/<video>.xml, at its top or under one directory."""
    if not os.path.isfile(path):
        raise InputError(f"no annotations archive {path} (--data-dir names the directory holding {ARCHIVE})")

    def members(tar: tarfile.TarFile):
        for m in tar:
            parts = m.name.strip("/").split("/")
            if m.isfile() and len(parts) in (2, 3) and parts[-2] == "annotations":
                yield f"{path}: {m.name}", parts[-1], m
    try:
        with tarfile.open(path, "r:*") as tar:
            return _read_videos(path, members(tar), lambda m: tar.extractfile(m).read(), margin, allow_test)
    except (tarfile.TarError, EOFError, OSError) as e:
        raise InputError(f"{path}: cannot read the archive ({e})") from None


def read_directory(path: str, margin: float, allow_test: bool = False) -> dict[str, list[Track]]:
    """The same from a JAAD clone's annotations/ directory: every entry a <video>.xml file."""
    try:
        entries = [(os.path.join(path, n), n, os.path.join(path, n)) for n in sorted(os.listdir(path))]
        return _read_videos(path, entries, lambda f: pathlib.Path(f).read_bytes(), margin, allow_test)
    except OSError as e:
        raise InputError(f"{e.filename or path}: cannot read ({e.strerror or e})") from None


def read_annotations(data_dir: str, margin: float,
                     allow_test: bool = False) -> tuple[dict[str, list[Track]], str]:
    """From --data-dir: its archive, else its annotations/ directory (a JAAD clone). Returns
    the videos and the path read."""
    archive, directory = os.path.join(data_dir, ARCHIVE), os.path.join(data_dir, "annotations")
    if os.path.isfile(archive):
        if os.path.isdir(directory):
            print(f"{PROG}: note: {data_dir} holds both {ARCHIVE} and annotations/: reading the archive",
                  file=sys.stderr)
        return read_archive(archive, margin, allow_test), archive
    if os.path.isdir(directory):
        return read_directory(directory, margin, allow_test), directory
    raise InputError(f"no annotations archive {archive} and no annotations/ directory in {data_dir} "
                     f"(--data-dir names the directory holding {ARCHIVE}, or a JAAD clone holding "
                     "annotations/*.xml)")


def split_videos(videos: list[str], n_train: int, n_val: int,
                 with_test: bool = False) -> dict[str, list[str]]:
    """The public preprocessor's split by position: train, val and (with_test) test, the videos
    after them; without with_test, videos after train + val are refused."""
    if len(videos) > n_train + n_val and not with_test:
        raise InputError(f"{len(videos)} videos, more than train + val = {n_train} + {n_val}: "
                         f"{videos[n_train + n_val]}... would be test videos, which are withheld; "
                         "refusing to use them")
    out = {"train": videos[:n_train], "val": videos[n_train:n_train + n_val]}
    if with_test:
        out["test"] = videos[n_train + n_val:]
    return out


def split_samples(videos: list[str], tracks: dict[str, list[Track]], observe: int, predict: int,
                  stride: int) -> tuple[int, list[tuple[int, str, list]]]:
    """The dataset class's windows of one split's videos: their count, and the (pedestrian
    number, video, Track rows) of those not crossing while observed."""
    n_windows, kept = 0, []
    new_index = 0
    for video in videos:
        # Renumber the video's old_ids in order of first appearance; rows of one ID sorted by frame.
        rows: dict[str, list[tuple[int, list[float], int]]] = {}
        for tr in tracks[video]:
            rows.setdefault(tr.old_id, []).extend(tr.rows)
        for got in rows.values():
            new_index += 1
            got.sort(key=lambda r: r[0])
            for k in range(0, len(got) - observe - predict + 1, stride):
                n_windows += 1
                if 1 not in [r[2] for r in got[k:k + observe]]:
                    kept.append((new_index, video, got[k:k + observe + predict]))
    return n_windows, kept


def sample_row(ped: int, video: str, win: list, observe: int, scene_root: str) -> list[str]:
    boxes, cross = [r[1] for r in win], [float(r[2]) for r in win]
    scene = os.path.join(scene_root, "scene", video.replace("video_", ""))
    return [repr(float(ped)), str(boxes[:observe]), str(boxes[observe:]), str([scene] * observe),
            str(["%04d.png" % r[0] for r in win[:observe]]), str(cross[:observe]), str(cross[observe:]),
            repr(1.0 if 1.0 in cross[observe:] else 0.0)]


def add_split_options(p: argparse.ArgumentParser) -> None:
    """The split and box options this tool and jaad_to_detections.py share."""
    p.add_argument("--num-videos", type=int, default=346,
                   help="the video count the split ratios multiply (the public preprocessor's constant)")
    p.add_argument("--train-ratio", type=float, default=0.7,
                   help="first int(ratio * --num-videos) videos: train")
    p.add_argument("--val-ratio", type=float, default=0.2,
                   help="next int(ratio * --num-videos) videos: val")
    p.add_argument("--box-margin", type=float, default=8.0,
                   help="pixels a box corner may lie outside its video's frame before the box is an error")


def check_split_options(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    if a.num_videos < 1 or not (0.0 <= a.train_ratio <= 1.0 and 0.0 <= a.val_ratio <= 1.0) \
            or a.train_ratio + a.val_ratio > 1.0:
        p.error("need --num-videos >= 1 and ratios in [0, 1] with --train-ratio + --val-ratio <= 1")
    if not (a.box_margin >= 0.0 and math.isfinite(a.box_margin)):
        p.error("--box-margin must be a finite number >= 0")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    data_dir_option(p, "jaad", f"directory holding {ARCHIVE}, or a JAAD clone (holding annotations/*.xml)")
    p.add_argument("--out-dir", default=samples_dir("jaad"),
                   help="where to write jaad_{train,val,test}_<input>_<output>_<stride>.csv "
                        "($BBOXPRED_SAMPLES/jaad, else out/samples/jaad)")
    p.add_argument("--input", type=int, default=16, help="observed boxes per sample")
    p.add_argument("--output", type=int, default=16, help="future boxes per sample")
    p.add_argument("--stride", type=int, default=16, help="rows between the starts of two windows of a track")
    add_split_options(p)
    p.add_argument("--scene-root", default="", help="prefix of the scenefolderpath cells (the public "
                   "code's JAAD directory); empty: relative 'scene/<video number>'")
    a = p.parse_args(argv)
    if a.input < 2 or a.output < 1 or a.stride < 1:
        p.error("need --input >= 2 (velocities), --output >= 1 and --stride >= 1")
    check_split_options(p, a)
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    n_train, n_val = int(args.train_ratio * args.num_videos), int(args.val_ratio * args.num_videos)
    suffix = f"{args.input}_{args.output}_{args.stride}.csv"
    out: dict[str, list[list[str]]] = {}
    report, notes, written, missing = [], [], [], []
    try:
        if os.path.exists(args.out_dir) and not os.path.isdir(args.out_dir):
            raise InputError(f"--out-dir {args.out_dir} exists and is not a directory")
        tracks, source = read_annotations(args.data_dir, args.box_margin, allow_test=True)
        for split, videos in split_videos(list(tracks), n_train, n_val, with_test=True).items():
            path = os.path.join(args.out_dir, f"jaad_{split}_{suffix}")
            if not videos:
                n_split = n_train if split == "train" else n_val
                why = (f"no video after the first {n_train} + {n_val} = {n_train + n_val}" if split == "test"
                       else f"--{split}-ratio gives it no video" if n_split == 0
                       else f"no video after the first {n_train}")
                missing.append(f"{split} ({why}; the annotations hold {len(tracks)} videos)")
                if os.path.exists(path):
                    notes.append(f"{path} is left from an earlier run: no {split} video here")
                continue
            if split != "test" and (v := next(filter(withheld, videos), None)):
                notes.append(f"{v}, a test video of the full dataset, falls into {split} here: the split "
                             f"is by position and {source} lacks videos before it")
            written.append(split)
            n_windows, kept = split_samples(videos, tracks, args.input, args.output, args.stride)
            out[path] = [sample_row(*k, args.input, args.scene_root) for k in kept]
            crossing = sum(r[-1] == "1.0" for r in out[path])
            peds = sum(len({t.old_id for t in tracks[v]}) for v in videos)
            gaps = sum(any(b[0] - a[0] != 1 for a, b in zip(w, w[1:])) for _, _, w in kept)
            steps = [math.hypot(b[1][0] - a[1][0], b[1][1] - a[1][1])
                     for _, _, w in kept for a, b in zip(w, w[1:])]
            report.append(
                f"{split:<5} {len(videos):>3} videos ({videos[0]}..{videos[-1]}), "
                f"{peds:>4} behaviour pedestrians, "
                f"{n_windows:>5} windows, {n_windows - len(kept):>4} dropped (crossing while observed), "
                f"{len(kept):>5} samples: {crossing} crossing / {len(kept) - crossing} not, "
                f"{len({k[0] for k in kept})} pedestrians, {gaps} spanning a frame gap, "
                f"mean centre speed {sum(steps) / max(len(steps), 1):.3f} px/frame -> {path}")
        if len(tracks) < n_train + n_val:
            notes.insert(0, f"{len(tracks)} videos, fewer than train + val = {n_train} + {n_val}")
        for note in notes:
            print(f"{PROG}: note: {note}", file=sys.stderr)
        os.makedirs(args.out_dir, exist_ok=True)
        write_csvs({path: (COLUMNS, rows) for path, rows in out.items()})
    except (InputError, OSError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    print(*report, sep="\n")
    print(f"splits written: {', '.join(written)}"
          + (f"; not written: {', '.join(missing)}" if missing else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
