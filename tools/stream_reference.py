#!/usr/bin/python3
"""NumPy reference of bboxpred's streaming rule (docs/streaming.md), to check
`bboxpred replay`, bboxpred::Tracker and bboxpred.Tracker against.

At a frame of timestamp t, an id's history is the T points t - k/fps, k = T-1 .. 0, each
the linear interpolation of the two observations that bracket it; an observation within
1e-4/fps of a point is that point. Consecutive observations of an id more than max_gap
(+ that tolerance) apart cut its track, which restarts at the later one. Eviction does
not change the windows: a track unseen for longer than max_gap restarts anyway.

--out gets timestamp,id,bounding_box: one row per (frame, id) with a complete history,
the window as a list literal, which `bboxpred predict --input` reads.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
from collections import defaultdict
from typing import Iterator

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csv  # noqa: E402
from report_md import same_file  # noqa: E402

BOX_COLUMNS = {6: ("x", "y", "z", "w", "h", "d"), 4: ("x", "y", "w", "h")}


def read_detections(path: str, dim: int) -> list[tuple[float, list[str], np.ndarray]]:
    """The frames of a detections CSV: (timestamp, ids, boxes [n, dim]) in file order."""
    frames: list[tuple[float, list[str], list[list[float]]]] = []
    with open(path, newline="", encoding="utf-8-sig") as f:  # a spreadsheet's BOM, as replay takes it
        reader = csv.DictReader(f)
        missing = [c for c in ("timestamp", "id", *BOX_COLUMNS[dim]) if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} (header {reader.fieldnames})")
        for n, row in enumerate(reader):
            t = float(row["timestamp"])
            if frames and t < frames[-1][0]:
                raise ValueError(f"{path}: row {n}: timestamp {t!r} before the previous row's")
            if not frames or frames[-1][0] != t:
                frames.append((t, [], []))
            if row["id"] in frames[-1][1]:
                raise ValueError(f"{path}: row {n}: id {row['id']!r} twice in the frame at {t!r}")
            frames[-1][1].append(row["id"])
            frames[-1][2].append([float(row[c]) for c in BOX_COLUMNS[dim]])
    return [(t, ids, np.asarray(b, dtype=np.float64)) for t, ids, b in frames]


def windows(frames, fps: float, observe: int, max_gap: float | None = None
            ) -> Iterator[tuple[float, str, np.ndarray]]:
    """(t, id, history [observe, dim]) for every (frame, id) whose history is complete."""
    if not (fps > 0 and np.isfinite(1.0 / fps)):
        raise ValueError(f"fps must be finite and > 0, got {fps!r}")
    delta = 1.0 / fps
    gap = 2 * delta if max_gap is None else max_gap
    tol = 1e-4 * delta
    times: dict[str, list[float]] = defaultdict(list)
    boxes: dict[str, list[np.ndarray]] = defaultdict(list)
    for t, ids, b in frames:
        if np.spacing(abs(t)) > tol:  # the tracker's rule: t - k delta would round to t
            raise ValueError(f"timestamp {t!r} cannot resolve a step of {delta!r} s")
        for i, pid in enumerate(ids):
            if times[pid] and t - times[pid][-1] > gap + tol:  # a cut: the track restarts here
                times[pid], boxes[pid] = [], []
            times[pid].append(t)
            boxes[pid].append(b[i])
            w = history(np.asarray(times[pid]), np.asarray(boxes[pid]), t, delta, observe, tol)
            if w is not None:
                yield t, pid, w


def history(ts: np.ndarray, bs: np.ndarray, t: float, delta: float, observe: int, tol: float) -> np.ndarray | None:
    grid = np.array([t - k * delta if k else t for k in range(observe - 1, -1, -1)])
    if grid[0] < ts[0] - tol:
        return None
    # j: the last observation at or before each point (within the tolerance)
    j = np.searchsorted(ts, grid + tol, side="right") - 1
    exact = grid - ts[j] <= tol
    nxt = np.minimum(j + 1, len(ts) - 1)
    span = np.where(exact, 1.0, ts[nxt] - ts[j])
    w = np.where(exact, 0.0, (grid - ts[j]) / span)
    return bs[j] + w[:, None] * (bs[nxt] - bs[j])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--detections", required=True)
    p.add_argument("--fps", type=float, required=True)
    p.add_argument("--observe", type=int, required=True)
    p.add_argument("--max-gap", type=float)
    p.add_argument("--dim", type=int, choices=(4, 6), default=6)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    if same_file(a.out, a.detections):
        p.error("--out is the --detections file")
    try:
        rows = [[repr(t), pid, repr([[float(x) for x in box] for box in win])]
                for t, pid, win in windows(read_detections(a.detections, a.dim), a.fps, a.observe, a.max_gap)]
    except (OSError, ValueError, KeyError) as e:
        print(f"stream_reference.py: error: {e}", file=sys.stderr)
        return 1
    try:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        write_csv(a.out, ["timestamp", "id", "bounding_box"], rows)
    except OSError as e:  # a directory, or a path under a file
        print(f"stream_reference.py: error: --out {a.out}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
