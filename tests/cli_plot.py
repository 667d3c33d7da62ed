#!/usr/bin/env python3
"""Tests of `bboxpred plot` and of every command's --help: cli_plot.py /path/to/bboxpred

The SVG must be well-formed XML, hold one rectangle per drawn box (observed, true
future, predicted), and its coordinates must map back, through the scale and origin
the root element states, to the boxes of the CSVs; each row's ADE / FDE must be those
of its boxes. Standard library only.
"""
from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

BIN = Path(sys.argv[1]).resolve()
ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests/fixtures/h96_o4p4_attr_last.safetensors"
SVG = "{http://www.w3.org/2000/svg}"
failures = 0
checks = 0


def check(ok: bool, what: str) -> None:
    global failures, checks
    checks += 1
    if not ok:
        failures += 1
        print(f"FAIL {what}")


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN), *args], capture_output=True, text=True)


def write_tracks(path: Path, rows: int, observe: int, future: int) -> list[tuple[list, list]]:
    """Pedestrians walking on straight lines, each its own way."""
    tracks = []
    for r in range(rows):
        vx, vz = 0.3 * math.cos(r), 0.3 * math.sin(r) + 0.1
        boxes = [[2.0 * r + vx * t, 1.5, 8.0 + r + vz * t, 0.5 + 0.05 * r, 1.7, 0.4 + 0.03 * r]
                 for t in range(observe + future)]
        tracks.append((boxes[:observe], boxes[observe:]))
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["ID", "bounding_box", "future_bounding_box"])
        for r, (o, fu) in enumerate(tracks):
            w.writerow([r, repr(o), repr(fu)])
    return tracks


def write_predictions(path: Path, tracks: list[tuple[list, list]]) -> list[list]:
    """The truth shifted by a known, row-dependent offset: ADE = FDE = the offset."""
    preds = []
    for r, (_, fu) in enumerate(tracks):
        preds.append([[b[0] + 0.1 * (r + 1), b[1], b[2], b[3], b[4], b[5]] for b in fu])
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "predicted_bounding_box"])
        for r, p in enumerate(preds):
            w.writerow([r, repr(p)])
    return preds


def footprints(svg_path: Path) -> tuple[ET.Element, dict[int, dict[str, list[tuple[float, ...]]]]]:
    """Each track's boxes mapped back from the SVG: (x, z, w, d) per kind, in step order."""
    root = ET.parse(svg_path).getroot()
    s = float(root.get("data-scale"))
    x0, z1 = float(root.get("data-x0")), float(root.get("data-z1"))
    left, top = float(root.get("data-left")), float(root.get("data-top"))
    out: dict[int, dict[str, list[tuple[float, ...]]]] = {}
    for g in root.iter(SVG + "g"):
        if g.get("class") != "track":
            continue
        kinds: dict[str, list[tuple[float, ...]]] = {"observed": [], "truth": [], "predicted": []}
        for r in g.iter(SVG + "rect"):
            x, y, w, h = (float(r.get(k)) for k in ("x", "y", "width", "height"))
            kinds[r.get("class")].append(((x + w / 2 - left) / s + x0, z1 - (y + h / 2 - top) / s, w / s, h / s))
        out[int(g.get("data-row"))] = kinds
    return root, out


def near_box(got: tuple[float, ...], box: list[float], tol: float) -> bool:
    want = (box[0], box[2], box[3], box[5])
    return all(abs(a - b) <= tol for a, b in zip(got, want))


with tempfile.TemporaryDirectory() as d:
    tmp = Path(d)
    tracks = write_tracks(tmp / "tracks.csv", rows=5, observe=4, future=4)
    preds = write_predictions(tmp / "preds.csv", tracks)

    # A predictions file, two rows: shapes, coordinates and metrics.
    p = run("plot", "--input", str(tmp / "tracks.csv"), "--predictions", str(tmp / "preds.csv"),
            "--rows", "1,3", "--output", str(tmp / "a.svg"))
    check(p.returncode == 0, f"plot --predictions: exit {p.returncode}: {p.stderr}")
    root, drawn = footprints(tmp / "a.svg")
    check(root.tag == SVG + "svg", "the root is an svg element")
    check(sorted(drawn) == [1, 3], f"rows drawn: {sorted(drawn)}")
    tol = 2e-3 / float(root.get("data-scale")) + 1e-6  # coordinates are written to 1e-3 px
    for r in drawn:
        o, fu = tracks[r]
        for kind, boxes in (("observed", o), ("truth", fu), ("predicted", preds[r])):
            got = drawn[r][kind]
            check(len(got) == len(boxes), f"row {r}: {len(got)} {kind} shapes for {len(boxes)} boxes")
            check(all(near_box(g, b, tol) for g, b in zip(got, boxes)), f"row {r}: {kind} shapes map back to the boxes")
    metrics = [t for t in root.iter(SVG + "text") if t.get("class") == "metrics"]
    check(len(metrics) == 2, f"{len(metrics)} metrics labels")
    for t, r in zip(metrics, sorted(drawn)):
        want = 0.1 * (r + 1)
        check(abs(float(t.get("data-ade")) - want) < 1e-9 and abs(float(t.get("data-fde")) - want) < 1e-9,
              f"row {r}: ADE/FDE {t.get('data-ade')}/{t.get('data-fde')}, expected {want}")
        check(f"row {r}: ADE" in (t.text or ""), f"row {r}: label text {t.text!r}")
    legend = [r for r in root.iter(SVG + "rect") if r.get("class") == "legend-key"]
    check(len(legend) == 3, "a legend with three keys")
    bar = [ln for ln in root.iter(SVG + "line") if ln.get("data-metres")]
    check(len(bar) == 1 and abs((float(bar[0].get("x2")) - float(bar[0].get("x1"))) / float(root.get("data-scale"))
                                - float(bar[0].get("data-metres"))) < 1e-2, "the scale bar's length is its metres")

    # The default rows, a baseline and a weights file.
    p = run("plot", "--input", str(tmp / "tracks.csv"), "--baseline", "constant-velocity", "--output", str(tmp / "b.svg"))
    _, drawn = footprints(tmp / "b.svg")
    check(p.returncode == 0 and sorted(drawn) == [0, 1, 2], f"default rows: {sorted(drawn)} ({p.stderr})")
    check(all(near_box(g, b, tol * 10) for g, b in zip(drawn[0]["predicted"], tracks[0][1])),
          "constant velocity on a straight walk draws the true future")
    p = run("plot", "--input", str(tmp / "tracks.csv"), "--weights", str(FIXTURE), "--rows", "0-4", "--output",
            str(tmp / "c.svg"))
    _, drawn = footprints(tmp / "c.svg")
    check(p.returncode == 0 and sorted(drawn) == [0, 1, 2, 3, 4] and all(len(k["predicted"]) == 4 for k in drawn.values()),
          f"--weights: {p.returncode} {p.stderr}")

    # Refusals: the exit status, a message naming the option or file, nothing written.
    before = {f.name: f.read_bytes() for f in tmp.iterdir()}
    for args, status, needle in (
        (["--rows", "7", "--baseline", "zero-velocity", "--output", str(tmp / "d.svg")], 1, "asks for row 7"),
        (["--rows", "1-x", "--baseline", "zero-velocity", "--output", str(tmp / "d.svg")], 2, "--rows"),
        (["--rows", "0-100", "--baseline", "zero-velocity", "--output", str(tmp / "d.svg")], 2, "more than 64 rows"),
        (["--baseline", "zero-velocity", "--output", str(tmp / "tracks.csv")], 1, "tracks.csv"),
        (["--baseline", "zero-velocity"], 2, "--output"),
        (["--baseline", "zero-velocity", "--weights", str(FIXTURE), "--output", str(tmp / "d.svg")], 2, "exactly one"),
        (["--baseline", "zero-velocity", "--width", "10", "--output", str(tmp / "d.svg")], 2, "--width: 10 is below"),
        (["--baseline", "zero-velocity", "--attribute-target", "future", "--output", str(tmp / "d.svg")], 2,
         "--attribute-target"),
    ):
        p = run("plot", "--input", str(tmp / "tracks.csv"), *args)
        check(p.returncode == status and needle in p.stderr, f"plot {args}: exit {p.returncode}, {p.stderr.strip()!r}")
    # Far from the origin a double cannot resolve metres: refused, not an endless grid.
    far = tmp / "far.csv"
    far.write_text('bounding_box,future_bounding_box\n"[[1e16, 0.0, 1.0, 0.6, 1.7, 0.5], [1e16, 0.0, 9.0, 0.6, 1.7, '
                   '0.5]]","[[1e16, 0.0, 17.0, 0.6, 1.7, 0.5]]"\n')
    p = subprocess.run([str(BIN), "plot", "--input", str(far), "--baseline", "constant-velocity", "--output",
                        str(tmp / "d.svg")], capture_output=True, text=True, timeout=20)
    check(p.returncode == 1 and "too far out" in p.stderr, f"far-away boxes: exit {p.returncode}, {p.stderr!r}")
    before["far.csv"] = far.read_bytes()
    after = {f.name: f.read_bytes() for f in tmp.iterdir()}
    check(before == after, f"refused plots changed files: {set(after) ^ set(before)}")

# A file name that is not UTF-8 still gives a well-formed SVG.
with tempfile.TemporaryDirectory() as d:
    odd = os.path.join(os.fsencode(d), b"bad\xff\xfe.csv")
    write_tracks(Path(os.fsdecode(odd)), rows=2, observe=3, future=2)
    out = Path(d) / "odd.svg"
    p = subprocess.run([os.fsencode(str(BIN)), b"plot", b"--input", odd, b"--baseline", b"zero-velocity",
                        b"--output", os.fsencode(str(out))], capture_output=True)
    check(p.returncode == 0, f"non-UTF-8 input name: exit {p.returncode}")
    try:
        ET.parse(out)
        check(True, "")
    except ET.ParseError as e:
        check(False, f"non-UTF-8 input name: the SVG does not parse: {e}")

# Every command answers --help, with its own options; no command is a usage error.
for cmd, option in (("predict", "--output"), ("evaluate", "--batch-mean"), ("bench", "--hidden"), ("plot", "--rows")):
    p = run(cmd, "--help")
    check(p.returncode == 0 and option in p.stdout and f"bboxpred {cmd}" in p.stdout,
          f"{cmd} --help: exit {p.returncode}, {p.stdout[:200]!r}")
p = run("--help")
check(p.returncode == 0 and all(c in p.stdout for c in ("predict", "evaluate", "bench", "plot")), "top-level --help")
p = run()
check(p.returncode == 2, f"no command: exit {p.returncode}")
p = run("frobnicate")
check(p.returncode == 2 and "frobnicate" in p.stderr, f"unknown command: exit {p.returncode}, {p.stderr!r}")

print(f"cli_plot: {checks} checks, {failures} failed")
sys.exit(1 if failures else 0)
