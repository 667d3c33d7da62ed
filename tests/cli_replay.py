"""pytest suite of `bboxpred replay`: for every (frame, id) with a complete history, the
boxes of `bboxpred predict` on the windows tools/stream_reference.py defines, on real
ETH/UCY scenes (when the data is beside the checkout: $BBOXPRED_DATA, else
../shared/data) and on synthetic 3D and 2D streams.

    BBOXPRED_CLI=build/cli/bboxpred /usr/bin/python3 -m pytest -q tests/cli_replay.py
"""
from __future__ import annotations

import ast
import csv
import os
import random
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import ethucy_to_detections  # noqa: E402
import stream_reference  # noqa: E402

ETHUCY = os.path.join(ROOT, "weights", "pvlstm_ethucy_8x12.safetensors")
JAAD = os.path.join(ROOT, "weights", "pvlstm_jaad_16x16.safetensors")
DATA = os.path.join(os.environ.get("BBOXPRED_DATA") or os.path.join(ROOT, "..", "shared", "data"), "ethucy")


@pytest.fixture(scope="module")
def cli() -> str:
    path = os.environ.get("BBOXPRED_CLI")
    if not path:
        pytest.skip("BBOXPRED_CLI (the bboxpred binary) is not set")
    return path


def run(cli: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([cli, *args], capture_output=True, text=True)


def write_detections(path: str, rows: list[list], dim: int) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["timestamp", "id", *stream_reference.BOX_COLUMNS[dim]])
        w.writerows(rows)


def cells(path: str, column: str) -> list[np.ndarray]:
    with open(path, newline="") as f:
        return [np.array(ast.literal_eval(r[column])) for r in csv.DictReader(f)]


def check_replay(cli: str, tmp_path, detections: str, weights: str, fps: float, observe: int, dim: int,
                 tol: float, *extra: str) -> int:
    """Replays `detections` and compares it with predict on the reference's windows."""
    out, windows, expected = (str(tmp_path / n) for n in ("replay.csv", "windows.csv", "predict.csv"))
    done = run(cli, "replay", "--weights", weights, "--detections", detections, "--output", out, *extra)
    assert done.returncode == 0, done.stderr
    stream_reference.main(["--detections", detections, "--fps", str(fps), "--observe", str(observe),
                           "--dim", str(dim), "--out", windows])
    done = run(cli, "predict", "--weights", weights, "--input", windows, "--output", expected)
    assert done.returncode == 0, done.stderr
    with open(out, newline="") as f:
        got_keys = [(float(r["timestamp"]), r["id"]) for r in csv.DictReader(f)]
    with open(windows, newline="") as f:
        want_keys = [(float(r["timestamp"]), r["id"]) for r in csv.DictReader(f)]
    assert got_keys == want_keys
    for column in ("predicted_bounding_box", "predicted_attribute", "predicted_crossing"):
        with open(out, newline="") as f:
            if column not in (csv.DictReader(f).fieldnames or []):
                continue
        worst = max(np.abs(a - b).max() for a, b in zip(cells(out, column), cells(expected, column)))
        assert worst <= tol, (column, worst)
    return len(got_keys)


def ethucy_rows(stem: str) -> list[list]:
    path = os.path.join(DATA, stem + ".txt")
    if not os.path.exists(path):
        pytest.skip(f"no ETH/UCY data at {DATA}")
    return [r[:2] + r[3:] for r in ethucy_to_detections.detections(path, 25.0, [0.67, 1.77, 0.73])]


def test_real_scene_equals_predict(cli, tmp_path):
    det = str(tmp_path / "zara01.csv")
    write_detections(det, ethucy_rows("crowds_zara01"), 6)
    assert check_replay(cli, tmp_path, det, ETHUCY, 2.5, 8, 6, 1e-5) > 2000


def test_real_scene_with_drops_and_jitter(cli, tmp_path):
    rng = random.Random(5)
    rows = ethucy_rows("crowds_zara01")
    # Each frame's timestamp moved by up to 20 % of a period, and 15 % of the rows dropped.
    shift = {t: float(t) + rng.uniform(-0.08, 0.08) for t in {r[0] for r in rows}}
    rows = [[repr(shift[r[0]])] + r[1:] for r in rows if rng.random() > 0.15]
    det = str(tmp_path / "zara01_jitter.csv")
    write_detections(det, rows, 6)
    assert check_replay(cli, tmp_path, det, ETHUCY, 2.5, 8, 6, 1e-4) > 1000


def synthetic_rows(dim: int, fps: float, frames: int, seed: int) -> list[list]:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(30):
        start, length = rng.integers(0, frames // 2), rng.integers(2, frames)
        box = np.array([rng.uniform(300, 1600), rng.uniform(300, 800), 40.0, 100.0]) if dim == 4 else rng.uniform(-5, 5, 6)
        vel = rng.normal(0, 3 if dim == 4 else 0.3, dim)
        vel[2 if dim == 4 else 3:] = 0
        for f in range(start, min(frames, start + length)):
            box = box + vel
            if rng.uniform() > 0.1:
                rows.append((f / fps, f"ped {k}", *box))
    rows.sort(key=lambda r: r[0])
    return [[repr(r[0]), r[1], *map(repr, map(float, r[2:]))] for r in rows]


def test_2d_stream_with_crossing(cli, tmp_path):
    det = str(tmp_path / "jaad_like.csv")
    write_detections(det, synthetic_rows(4, 30.0, 90, 3), 4)
    # Pixels near 1000: one float32 step is 6e-5 to 1.2e-4 px, and the 2D decoder feeds its
    # velocities back for 16 steps, so an interpolated input's last-bit difference (double
    # in the tracker, float through the CSV) grows: 1e-2 px is 1e-5 of the coordinates.
    assert check_replay(cli, tmp_path, det, JAAD, 30.0, 16, 4, 1e-2) > 100
    with open(tmp_path / "replay.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert all(r["predicted_intention"] in ("0", "1") for r in rows)


def test_ids_evicted_and_back_and_other_options(cli, tmp_path):
    # An id gone for longer than --evict-after comes back, then leaves for good.
    rows = []
    for f in range(60):
        if f < 20 or 30 <= f < 40:
            rows.append([repr(0.4 * f), "back", repr(0.1 * f), "0.0", "1.0", "0.67", "1.77", "0.73"])
        rows.append([repr(0.4 * f), "steady", repr(-0.1 * f), "0.0", "2.0", "0.67", "1.77", "0.73"])
    det = str(tmp_path / "back.csv")
    write_detections(det, rows, 6)
    n = check_replay(cli, tmp_path, det, ETHUCY, 2.5, 8, 6, 1e-5, "--evict-after", "1.5", "--max-tracks", "2")
    assert n == (60 - 7) + (20 - 7) + (10 - 7)
    # --fps rescales the time base: at 5 Hz, a 0.4 s stream has a point every other sample missing.
    check_replay(cli, tmp_path, det, ETHUCY, 5.0, 8, 6, 1e-4, "--fps", "5", "--max-gap", "0.5")


def test_latency_and_json(cli, tmp_path):
    det = str(tmp_path / "s.csv")
    rows = synthetic_rows(6, 2.5, 40, 1)
    write_detections(det, rows, 6)
    done = run(cli, "replay", "--weights", ETHUCY, "--detections", det, "--output", str(tmp_path / "o.csv"),
               "--latency", "--json")
    assert done.returncode == 0, done.stderr
    import json
    j = json.loads(done.stdout)
    assert j["frames"] == len({r[0] for r in rows}) and j["rows"] == len(rows) and j["fps"] == 2.5
    assert 0 < j["latency_us"]["p50"] <= j["latency_us"]["p99"] <= j["latency_us"]["max"]
    assert j["active_tracks_max"] >= j["active_tracks_mean"] > 0
