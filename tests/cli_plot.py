#!/usr/bin/env python3
"""Tests of `bboxpred plot` and of every command's --help: cli_plot.py /path/to/bboxpred

The SVG must be well-formed XML, hold one rectangle per drawn box (observed, true
future, predicted), and its coordinates must map back, through the scale and origin
the root element states, to the boxes of the CSVs; each row's ADE / FDE must be those
of its boxes. 3D boxes are seen from above (x right, z up the page), 2D boxes in the
image plane (x right, y down, inside the frame's outline), with the predicted
intention and the true label when there are crossing probabilities and labels.
Degenerate boxes are drawn and named in a warning. Standard library only.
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
FIXTURE_2D = ROOT / "tests/fixtures/h96_o16p16_2d_feedback_ht2_f16_used.safetensors"  # observe 16, predict 16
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
    """Each track's boxes mapped back from the SVG, per kind in step order: (x, z, w, d)
    seen from above, or (x, y, w, h) in an image-plane drawing (data-frame="image")."""
    root = ET.parse(svg_path).getroot()
    s = float(root.get("data-scale"))
    x0 = float(root.get("data-x0"))
    left, top = float(root.get("data-left")), float(root.get("data-top"))
    if root.get("data-frame") == "image":  # y down the page
        y0 = float(root.get("data-y0"))
        v = lambda page_y: (page_y - top) / s + y0  # noqa: E731
    else:  # z up the page
        z1 = float(root.get("data-z1"))
        v = lambda page_y: z1 - (page_y - top) / s  # noqa: E731
    out: dict[int, dict[str, list[tuple[float, ...]]]] = {}
    for g in root.iter(SVG + "g"):
        if g.get("class") != "track":
            continue
        kinds: dict[str, list[tuple[float, ...]]] = {"observed": [], "truth": [], "predicted": []}
        for r in g.iter(SVG + "rect"):
            x, y, w, h = (float(r.get(k)) for k in ("x", "y", "width", "height"))
            kinds[r.get("class")].append(((x + w / 2 - left) / s + x0, v(y + h / 2), w / s, h / s))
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

    # Crowded rows (pedestrians starting at one place): no label covers another, and every
    # label is inside the picture (those the plot area cannot hold are listed under it).
    crowded = tmp / "crowded.csv"
    crowded.write_text("bounding_box,future_bounding_box\n" + '"[[0.0, 1.5, 8.0, 0.5, 1.7, 0.4], [0.3, 1.5, 8.1, 0.5, '
                       '1.7, 0.4]]","[[0.6, 1.5, 8.2, 0.5, 1.7, 0.4]]"\n' * 40)
    for rows in (6, 40):
        p = run("plot", "--input", str(crowded), "--baseline", "zero-velocity", "--rows", f"0-{rows - 1}", "--output",
                str(tmp / "crowded.svg"))
        root, _ = footprints(tmp / "crowded.svg")
        at = [(float(t.get("x")), float(t.get("y"))) for t in root.iter(SVG + "text") if t.get("class") == "metrics"]
        check(p.returncode == 0 and len(at) == rows, f"crowded rows: {p.returncode} {len(at)} labels {p.stderr}")
        check(all(abs(a[1] - b[1]) >= 14 for i, a in enumerate(at) for b in at[i + 1:] if abs(a[0] - b[0]) < 100),
              f"crowded rows ({rows}): labels overlap: {at}")
        check(max(y for _, y in at) <= float(root.get("height")), f"crowded rows ({rows}): a label below the picture")
    crowded.unlink()
    (tmp / "crowded.svg").unlink()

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

# ---- 2D: boxes (x, y, w, h) in image pixels, drawn in the image plane. ----
def write_tracks_2d(path: Path, rows: int, observe: int, future: int) -> list[tuple[list, list, list, int]]:
    """Pedestrians crossing the image on straight lines, with crossing_true and label columns."""
    tracks = []
    for r in range(rows):
        vx, vy = 6.0 * math.cos(r) + 1.0, 1.5 * math.sin(r)
        boxes = [[150.0 + 380.0 * r + vx * t, 500.0 + 60.0 * r + vy * t, 40.0 + 6.0 * r, 100.0 + 12.0 * r]
                 for t in range(observe + future)]
        states = [float(r % 2 and t >= future // 2) for t in range(future)]
        tracks.append((boxes[:observe], boxes[observe:], states, r % 2))
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["ID", "bounding_box", "future_bounding_box", "crossing_true", "label"])
        for r, (o, fu, st, lab) in enumerate(tracks):
            w.writerow([float(r), repr(o), repr(fu), repr(st), repr(float(lab))])
    return tracks


def crossing_p(r: int) -> float:
    """The crossing probability of row r's predictions at every step: 0.2, 0.55, 0.9, 0.25, ..."""
    return round(0.2 + (0.35 * r) % 1.05, 6)


def write_predictions_2d(path: Path, tracks: list) -> list[list]:
    """The truth shifted by (3, 4) * (r + 1) px: ADE = FDE = 5 (r + 1); crossing probabilities known."""
    preds = []
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "predicted_bounding_box", "predicted_crossing"])
        for r, (_, fu, _, _) in enumerate(tracks):
            p = [[b[0] + 3.0 * (r + 1), b[1] + 4.0 * (r + 1), b[2], b[3]] for b in fu]
            preds.append(p)
            q = crossing_p(r)
            w.writerow([r, repr(p), repr([[1.0 - q, q] for _ in fu])])
    return preds


def frame_of(root: ET.Element) -> list[tuple[float, ...]]:
    """The frame outline(s) mapped back to image pixels: (x, y, w, h) of the top-left corner and size."""
    s = float(root.get("data-scale"))
    x0, y0 = float(root.get("data-x0")), float(root.get("data-y0"))
    left, top = float(root.get("data-left")), float(root.get("data-top"))
    return [((float(r.get("x")) - left) / s + x0, (float(r.get("y")) - top) / s + y0, float(r.get("width")) / s,
             float(r.get("height")) / s) for r in root.iter(SVG + "rect") if r.get("class") == "frame"]


def near(got: tuple[float, ...], want: list[float] | tuple[float, ...], tol: float) -> bool:
    return len(got) == len(want) and all(abs(a - b) <= tol for a, b in zip(got, want))


with tempfile.TemporaryDirectory() as d:
    tmp = Path(d)
    tracks2 = write_tracks_2d(tmp / "jaad.csv", rows=4, observe=16, future=16)
    preds2 = write_predictions_2d(tmp / "jaad_preds.csv", tracks2)

    # A predictions file with crossing probabilities, three rows.
    p = run("plot", "--input", str(tmp / "jaad.csv"), "--predictions", str(tmp / "jaad_preds.csv"), "--rows", "0-2",
            "--output", str(tmp / "a.svg"))
    check(p.returncode == 0, f"2D plot --predictions: exit {p.returncode}: {p.stderr}")
    check("warning" not in p.stderr, f"2D plot: no warning for sound boxes: {p.stderr!r}")
    root, drawn = footprints(tmp / "a.svg")
    check(root.get("data-frame") == "image" and root.get("data-view") == "image" and root.get("data-z1") is None,
          f"2D: the root states the image frame: {root.attrib}")
    check(sorted(drawn) == [0, 1, 2], f"2D rows drawn: {sorted(drawn)}")
    scale = float(root.get("data-scale"))
    tol = 2e-3 / scale + 1e-6  # coordinates are written to 1e-3 page px
    frames = frame_of(root)
    check(len(frames) == 1 and near(frames[0], (0.0, 0.0, 1920.0, 1080.0), tol),
          f"2D: one frame outline, 1920 x 1080 at the origin: {frames}")
    check((root.get("data-image-width"), root.get("data-image-height")) == ("1920", "1080"), "2D: the stated image size")
    rects = [r for r in root.iter(SVG + "rect") if r.get("class") in ("observed", "truth", "predicted", "frame")]
    check(len(rects) == 3 * (16 + 16 + 16) + 1, f"2D: {len(rects)} rects, expected one per box plus the frame")
    for r in drawn:
        o, fu, _, _ = tracks2[r]
        for kind, boxes in (("observed", o), ("truth", fu), ("predicted", preds2[r])):
            got = drawn[r][kind]
            check(len(got) == len(boxes), f"2D row {r}: {len(got)} {kind} shapes for {len(boxes)} boxes")
            check(all(near(g, b, tol) for g, b in zip(got, boxes)), f"2D row {r}: {kind} shapes map back to the boxes")
    # y grows down the page: a box lower in the image is lower on the page.
    ys = [float(next(r for r in g.iter(SVG + "rect") if r.get("class") == "observed").get("y"))
          for g in root.iter(SVG + "g") if g.get("class") == "track"]
    check(ys == sorted(ys) and ys[0] < ys[-1], f"2D: y points down the page: {ys}")
    metrics = [t for t in root.iter(SVG + "text") if t.get("class") == "metrics"]
    check(len(metrics) == 3, f"2D: {len(metrics)} metrics labels")
    for t, r in zip(metrics, sorted(drawn)):
        want = 5.0 * (r + 1)
        check(abs(float(t.get("data-ade")) - want) < 1e-6 and abs(float(t.get("data-fde")) - want) < 1e-6,
              f"2D row {r}: ADE/FDE {t.get('data-ade')}/{t.get('data-fde')}, expected {want}")
        check(f"row {r}: ADE {want:.2f} px, FDE {want:.2f} px" == (t.text or ""), f"2D row {r}: label text {t.text!r}")
    intents = [t for t in root.iter(SVG + "text") if t.get("class") == "intention"]
    check(len(intents) == 3, f"2D: {len(intents)} intention labels")
    for t, r in zip(intents, sorted(drawn)):
        q = crossing_p(r)
        want_int, want_label = int(q > 0.5), r % 2
        check(abs(float(t.get("data-p-crossing")) - q) < 1e-6 and t.get("data-intention") == str(want_int)
              and t.get("data-label") == str(want_label), f"2D row {r}: intention {t.attrib}, expected p {q}")
        name = {0: "not crossing", 1: "crossing"}
        check(t.text == f"predicted {name[want_int]} (p={q:.2f}), label {name[want_label]}",
              f"2D row {r}: intention text {t.text!r}")
    bar = [ln for ln in root.iter(SVG + "line") if ln.get("data-px")]
    check(len(bar) == 1 and abs((float(bar[0].get("x2")) - float(bar[0].get("x1"))) / scale
                                - float(bar[0].get("data-px"))) < 1e-2, "2D: the scale bar's length is its pixels")
    check(len([r for r in root.iter(SVG + "rect") if r.get("class") == "legend-key"]) == 3, "2D: a legend")

    # A baseline: a straight walk is predicted exactly, no crossing, labels still shown.
    p = run("plot", "--input", str(tmp / "jaad.csv"), "--baseline", "constant-velocity", "--rows", "1",
            "--output", str(tmp / "b.svg"))
    root, drawn = footprints(tmp / "b.svg")
    check(p.returncode == 0 and sorted(drawn) == [1], f"2D baseline: {p.returncode} {p.stderr}")
    check(all(near(g, b, tol * 10) for g, b in zip(drawn[1]["predicted"], tracks2[1][1])),
          "2D constant velocity on a straight walk draws the true future")
    intents = [t for t in root.iter(SVG + "text") if t.get("class") == "intention"]
    check(len(intents) == 1 and intents[0].get("data-intention") is None and intents[0].get("data-label") == "1"
          and intents[0].text == "label crossing", f"2D baseline: the label alone: {[t.attrib for t in intents]}")

    # A 2D model: its predictions and crossing probabilities; the frame is the model's image.
    for extra, size in (([], ("1920", "1080")), (["--image-size", "1280x720"], ("1280", "720"))):
        p = run("plot", "--input", str(tmp / "jaad.csv"), "--weights", str(FIXTURE_2D), "--rows", "0-3", *extra,
                "--output", str(tmp / "c.svg"))
        root, drawn = footprints(tmp / "c.svg")
        check(p.returncode == 0 and sorted(drawn) == [0, 1, 2, 3] and all(len(k["predicted"]) == 16 for k in drawn.values()),
              f"2D --weights {extra}: {p.returncode} {p.stderr}")
        check((root.get("data-image-width"), root.get("data-image-height")) == size
              and near(frame_of(root)[0], (0.0, 0.0, float(size[0]), float(size[1])), 2e-3 / float(root.get("data-scale"))),
              f"2D --weights {extra}: the frame {root.get('data-image-width')} x {root.get('data-image-height')}")
        intents = [t for t in root.iter(SVG + "text") if t.get("class") == "intention"]
        check(len(intents) == 4 and all(0 <= float(t.get("data-p-crossing")) <= 1 and
                                        t.get("data-intention") == str(int(float(t.get("data-p-crossing")) > 0.5))
                                        for t in intents), f"2D --weights: intentions {[t.attrib for t in intents]}")

    # Degenerate boxes are drawn (without area) and named, row and step, on standard error.
    o, fu, st, lab = tracks2[1]
    o = [list(b) for b in o]
    o[2][2] = 0.0
    o[15][3] = 0.0  # the last observed box: zero velocity repeats it, 16 degenerate predictions
    fu = [list(b) for b in fu]
    fu[5][3] = -1.0
    with (tmp / "degenerate.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["bounding_box", "future_bounding_box"])
        w.writerow([repr(tracks2[0][0]), repr(tracks2[0][1])])
        w.writerow([repr(o), repr(fu)])
    p = run("plot", "--input", str(tmp / "degenerate.csv"), "--baseline", "zero-velocity", "--output",
            str(tmp / "e.svg"))
    warned = [ln for ln in p.stderr.splitlines() if ln.startswith("warning:")]
    check(p.returncode == 0 and (tmp / "e.svg").exists(), f"2D degenerate boxes: exit {p.returncode}, {p.stderr!r}")
    # 3 + 16 of them: the first ten in full (observed, true, then predicted), then a count.
    check(len(warned) == 11 and all("row 1" in ln for ln in warned[:10])
          and any("row 1, column 'bounding_box', step 2: degenerate observed box" in ln for ln in warned)
          and any("row 1, column 'future_bounding_box', step 5: degenerate true future box" in ln for ln in warned)
          and sum("degenerate predicted box" in ln for ln in warned) == 7
          and warned[10] == "warning: ... and 9 more degenerate boxes",
          f"2D degenerate boxes: warnings {warned}")
    _, drawn = footprints(tmp / "e.svg")
    check(len(drawn[1]["observed"]) == 16 and drawn[1]["observed"][2][2] == 0.0, "a degenerate box is still drawn")

    # 3D as well: a footprint of depth 0.
    t3 = write_tracks(tmp / "t3.csv", rows=2, observe=4, future=4)
    fu3 = [list(b) for b in t3[0][1]]
    fu3[3][5] = 0.0
    with (tmp / "t3d.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["bounding_box", "future_bounding_box"])
        w.writerow([repr(t3[0][0]), repr(fu3)])
    p = run("plot", "--input", str(tmp / "t3d.csv"), "--baseline", "zero-velocity", "--output", str(tmp / "f.svg"))
    warned = [ln for ln in p.stderr.splitlines() if ln.startswith("warning:")]
    check(p.returncode == 0 and len(warned) == 1 and "row 0, column 'future_bounding_box', step 3: degenerate true "
          "future box" in warned[0], f"3D degenerate box: exit {p.returncode}, {warned}")

    # Refusals: the exit status, a message naming the option or file, nothing written.
    bad_label = tmp / "bad_label.csv"
    bad_label.write_text((tmp / "jaad.csv").read_text().replace(',1.0\n', ',2.0\n', 1))
    bad_preds = tmp / "bad_preds.csv"
    with bad_preds.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["predicted_bounding_box"])
        for _, fu, _, _ in tracks2:
            w.writerow([repr([b + [1.0, 1.0] for b in fu])])
    before = {f.name: f.read_bytes() for f in tmp.iterdir()}
    for inp, args, status, needle in (
        ("jaad.csv", ["--rows", "9", "--baseline", "zero-velocity"], 1, "asks for row 9"),
        ("jaad.csv", ["--weights", str(FIXTURE)], 1, "boxes of 4 numbers"),
        ("t3.csv", ["--weights", str(FIXTURE_2D)], 1, "boxes of 6 numbers"),
        ("jaad.csv", ["--predictions", str(bad_preds)], 1, "bad_preds.csv"),
        ("bad_label.csv", ["--rows", "1", "--baseline", "zero-velocity"], 1, "label 2, expected 0"),
        ("jaad.csv", ["--baseline", "zero-velocity", "--image-size", "1280x720"], 2, "--image-size"),
        ("jaad.csv", ["--weights", str(FIXTURE_2D), "--image-size", "1280"], 2, "--image-size"),
    ):
        p = run("plot", "--input", str(tmp / inp), *args, "--output", str(tmp / "g.svg"))
        check(p.returncode == status and needle in p.stderr, f"2D plot {inp} {args}: exit {p.returncode}, {p.stderr.strip()!r}")
    after = {f.name: f.read_bytes() for f in tmp.iterdir()}
    check(before == after, f"refused 2D plots changed files: {set(after) ^ set(before)}")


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
# docs/cli.md's synopsis names every option of every command (plot: beside evaluate's).
import re  # noqa: E402
synopsis = (ROOT / "docs/cli.md").read_text().split("```sh\n", 1)[1].split("```", 1)[0]
usage = dict(re.findall(r"^bboxpred (\w+)(.*?)(?=^bboxpred |\Z)", synopsis, re.M | re.S))
for cmd in ("predict", "evaluate", "bench", "plot", "replay"):
    listed = usage.get(cmd, "") + (usage.get("evaluate", "") if cmd == "plot" else "")
    for option in re.findall(r"^\s+(?:-\w,)?(--[a-z0-9-]+)", run(cmd, "--help").stdout, re.M):
        check(option == "--help" or re.search(re.escape(option) + r"\b", listed) is not None,
              f"docs/cli.md's synopsis of {cmd} does not name {option}")
p = run("--help")
check(p.returncode == 0 and all(c in p.stdout for c in ("predict", "evaluate", "bench", "plot")), "top-level --help")
p = run()
check(p.returncode == 2, f"no command: exit {p.returncode}")
p = run("frobnicate")
check(p.returncode == 2 and "frobnicate" in p.stderr, f"unknown command: exit {p.returncode}, {p.stderr!r}")

print(f"cli_plot: {checks} checks, {failures} failed")
sys.exit(1 if failures else 0)
