#!/usr/bin/python3
"""Tests of tools/jaad_to_csv.py and tools/jaad_to_detections.py. Run: /usr/bin/python3 tests/test_jaad.py [name ...]

A tiny synthetic annotations archive in JAAD's XML format (behaviour and other
pedestrians, crossing while observed and after, a frame gap, an 'irrelevant' value, a
1280 x 720 video) is converted; the rows are checked against expectations written out
here, and the CSV is read back by a port of the public dataset class's from_file path
and __getitem__ (datasets/jaad.py: pandas read_csv + literal_eval, here csv + ast).
Needs numpy, not pandas (when pandas is installed, its reading is compared as well).
The split: synthetic videos after train + val give the test CSV (also under the default
ratios, on 313 crafted videos: no real test video is used); the same annotations as a
JAAD clone's annotations/ directory give the archive's bytes.
The same archive gives tools/jaad_to_detections.py's per-video streams for `bboxpred
replay`: rows, order, centres, timestamps, the split selection and the refusals; with
$BBOXPRED_DATA (and $BBOXPRED_CLI, a bboxpred binary), a real val video is replayed.
Prints "N passed, N failed" and exits non-zero on failure.
"""
from __future__ import annotations

import ast
import csv
import io
import os
import random
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import traceback

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOL = os.path.join(ROOT, "tools", "jaad_to_csv.py")
COLUMNS = ["ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename", "crossing_obs",
           "crossing_true", "label"]
# The synthetic setting: observe 3, predict 2, stride 2; 5 videos of which int(0.6 * 5) = 3 train, 2 val.
OBS, PRED, STRIDE = 3, 2, 2
SPLIT_ARGS = ["--num-videos", "5", "--train-ratio", "0.6", "--val-ratio", "0.4"]
SETTING = ["--input", str(OBS), "--output", str(PRED), "--stride", str(STRIDE)]


# --- the synthetic archive ------------------------------------------------------------

def box_xml(frame: int, box: tuple[float, float, float, float], new_id: str, old_id: str,
            cross: str | None) -> str:
    xtl, ytl, xbr, ybr = box
    attrs = [("id", new_id), ("old_id", old_id)]
    if cross is not None:  # behaviour pedestrians carry the behaviour labels
        attrs += [("look", "not-looking"), ("reaction", "__undefined__"), ("action", "walking"),
                  ("cross", cross), ("hand_gesture", "__undefined__"), ("nod", "__undefined__")]
    attrs.append(("occlusion", "none"))
    inner = "".join(f'<attribute name="{k}">{v}</attribute>' for k, v in attrs)
    return (f'<box frame="{frame}" keyframe="1" occluded="0" outside="0" xbr="{xbr}" xtl="{xtl}" '
            f'ybr="{ybr}" ytl="{ytl}">{inner}</box>')


def video_xml(name: str, tracks: list[dict], width: int = 1920, height: int = 1080, frames: int = 600) -> str:
    body = []
    for t in tracks:
        boxes = "".join(box_xml(f, b, t["id"], t["old_id"], c) for f, b, c in t["boxes"])
        body.append(f'<track label="{t["label"]}">{boxes}</track>')
    return (f"<annotations><version>1.1</version><meta><task><id>1</id><name>{name}</name><size>{frames}</size>"
            f"<mode>interpolation</mode><original_size><width>{width}</width><height>{height}</height>"
            f"</original_size></task></meta>{''.join(body)}</annotations>")


def walker(frames: list[int], x0: float, vx: float, y0: float, vy: float, w0: float, h0: float,
           crossing: set[int] = frozenset(), irrelevant: set[int] = frozenset()) -> list:
    """Boxes moving by (vx, vy) px per frame, growing 1 px in height per frame; (frame, box, cross)."""
    out = []
    for f in frames:
        x, y, h = x0 + vx * f, y0 + vy * f, h0 + f
        cross = "irrelevant" if f in irrelevant else "crossing" if f in crossing else "not-crossing"
        out.append((f, (x, y, x + w0, y + h), cross))
    return out


def ped(new_id: str, old_id: str, boxes: list) -> dict:
    return {"label": "pedestrian", "id": new_id, "old_id": old_id, "boxes": boxes}


def other(new_id: str, old_id: str, label: str, frames: range) -> dict:
    return {"label": label, "id": new_id, "old_id": old_id,
            "boxes": [(f, (100.0 + f, 500.0, 140.0 + f, 600.0), None) for f in frames]}


# Track D's boxes are listed out of frame order (the tool sorts them), and it has a gap.
D_BOXES = walker([0, 1, 2, 10, 11, 12], 300.0, 0.5, 600.0, 0.0, 20.0, 80.0, irrelevant={1})
VIDEOS: dict[str, list[dict]] = {
    "video_0001": [
        ped("0_1_1b", "pedestrian1", walker(list(range(10)), 10.0, 5.0, 700.0, -1.0, 40.0, 100.0,
                                            crossing=set(range(6, 10)))),                  # A
        other("0_1_2", "ped1", "ped", range(0, 40)),                                       # never used
        ped("0_1_3b", "pedestrian2", walker(list(range(20, 24)), 900.0, 1.0, 650.0, 0.0, 30.0, 90.0)),  # C: short
        ped("0_1_4b", "pedestrian3", D_BOXES[3:] + D_BOXES[:3]),                           # D
    ],
    "video_0002": [
        other("0_2_1p", "people1", "people", range(0, 30)),
        ped("0_2_2b", "pedestrian1", walker(list(range(5, 12)), 1500.0, -2.0, 620.0, 0.5, 50.0, 120.0,
                                            crossing={5, 6}, irrelevant={11})),            # E
    ],
    "video_0003": [other("0_3_1", "ped1", "ped", range(0, 50))],                          # no behaviour pedestrian
    "video_0004": [ped("0_4_1b", "pedestrian1", walker(list(range(5)), 600.0, 3.0, 400.0, 0.0, 24.0, 60.0,
                                                       crossing={4}))],                   # F (1280 x 720)
    "video_0005": [
        ped("0_5_1b", "pedestrian1", walker(list(range(5)), 1.0, 1.0, 1.0, 1.0, 10.0, 10.0)),   # replaced:
        ped("0_5_1b", "pedestrian1", walker(list(range(100, 105)), 800.0, -1.5, 500.0, 0.0, 30.0, 70.0)),  # G
    ],
}
SIZES = {"video_0004": (1280, 720)}


def write_archive(path: str, videos: dict[str, list[dict]] | None = None, extra: dict[str, bytes] | None = None,
                  seed: int = 0) -> None:
    """The archive's layout: annotations/<video>.xml plus files the tool ignores, in shuffled order."""
    files = {f"annotations/{v}.xml": video_xml(v, t, *SIZES.get(v, (1920, 1080))).encode()
             for v, t in (VIDEOS if videos is None else videos).items()}
    files["annotations_attributes/video_0001_attributes.xml"] = b"<ped_attributes/>"
    files["README.md"] = b"JAAD\n"
    files.update(extra or {})
    names = list(files)
    random.Random(seed).shuffle(names)
    with tarfile.open(path, "w:xz") as tar:
        for n in names:
            info = tarfile.TarInfo(n)
            info.size = len(files[n])
            tar.addfile(info, io.BytesIO(files[n]))


def run_tool(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("BBOXPRED_DATA", "BBOXPRED_SAMPLES")}
    return subprocess.run([sys.executable, TOOL, *args], capture_output=True, text=True, env=env, cwd=ROOT)


def read_rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        assert r.fieldnames == COLUMNS, r.fieldnames
        return list(r)


# --- expectations, written out from the definitions above -------------------------------

def centre(box: tuple[float, float, float, float]) -> list[float]:
    xtl, ytl, xbr, ybr = box
    return [(xtl + xbr) / 2, (ytl + ybr) / 2, xbr - xtl, ybr - ytl]


def expected_sample(ped_id: int, video: str, boxes: list, start: int, label: float) -> dict:
    part = sorted(boxes)[start:start + OBS + PRED]
    cross = [{"not-crossing": 0.0, "crossing": 1.0, "irrelevant": -1.0}[c] for _, _, c in part]
    return {"ID": float(ped_id), "bounding_box": [centre(b) for _, b, _ in part[:OBS]],
            "future_bounding_box": [centre(b) for _, b, _ in part[OBS:]],
            "scenefolderpath": [f"scene/{video[-4:]}"] * OBS, "filename": ["%04d.png" % f for f, _, _ in part[:OBS]],
            "crossing_obs": cross[:OBS], "crossing_true": cross[OBS:], "label": label}


A, D, E = VIDEOS["video_0001"][0]["boxes"], D_BOXES, VIDEOS["video_0002"][1]["boxes"]
F, G = VIDEOS["video_0004"][0]["boxes"], VIDEOS["video_0005"][1]["boxes"]
# IDs in order of first appearance over the split's videos: A 1, C 2 (no window), D 3, E 4; val F 1, G 2.
# A: windows at 0, 2, 4 (10 rows); the one at 4 observes frame 6 crossing: dropped; the one at 2 sees
# frames 5, 6 in the future: label 1. D: one window across its gap. E: the window at 0 observes 5, 6
# crossing: dropped. F: 5 rows, one window, crossing at its last frame.
EXPECTED = {
    "train": [expected_sample(1, "video_0001", A, 0, 0.0), expected_sample(1, "video_0001", A, 2, 1.0),
              expected_sample(3, "video_0001", D, 0, 0.0), expected_sample(4, "video_0002", E, 2, 0.0)],
    "val": [expected_sample(1, "video_0004", F, 0, 1.0), expected_sample(2, "video_0005", G, 0, 0.0)],
}


# --- port of the public datasets/jaad.py reading (from_file=True) and __getitem__ --------

def read_like_public(path: str) -> list[dict[str, object]]:
    """pd.read_csv then literal_eval on every column where it succeeds: numbers stay numbers."""
    out = []
    for row in read_rows(path):
        rec: dict[str, object] = {}
        for k, cell in row.items():
            try:
                rec[k] = ast.literal_eval(cell)
            except (ValueError, SyntaxError):
                rec[k] = cell
        assert isinstance(rec["ID"], float) and isinstance(rec["label"], float), rec
        out.append(rec)
    return out


def getitem(seq: dict, observe: int, predict: int, skip: int = 1) -> tuple[np.ndarray, ...]:
    """The public __getitem__ for task '2D_bounding_box-intention' (torch.tensor of Python floats: float32)."""
    obs = np.array([seq["bounding_box"][i] for i in range(0, observe, skip)], dtype=np.float32)
    obs_speed = obs[1:] - obs[:-1]
    true = np.array([seq["future_bounding_box"][i] for i in range(0, predict, skip)], dtype=np.float32)
    true_speed = np.concatenate(((true[0] - obs[-1])[None], true[1:] - true[:-1]))
    true_cross = np.array([seq["crossing_true"][i] for i in range(0, predict, skip)], dtype=np.float32)
    one_hot = np.stack((1 - true_cross, true_cross), axis=1)
    return obs_speed, true_speed, obs, true, one_hot, np.float32(seq["label"])


# --- tests -----------------------------------------------------------------------------

def convert(d: str, *extra: str) -> subprocess.CompletedProcess:
    return run_tool("--data-dir", d, "--out-dir", os.path.join(d, "out"), *SETTING, *SPLIT_ARGS, *extra)


def test_rows_windows_drops_labels_centres_and_split():
    with tempfile.TemporaryDirectory() as d:
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        r = convert(d)
        assert r.returncode == 0, r.stderr
        out = os.path.join(d, "out")
        assert sorted(os.listdir(out)) == ["jaad_train_3_2_2.csv", "jaad_val_3_2_2.csv"], os.listdir(out)
        for split, want in EXPECTED.items():
            got = read_like_public(os.path.join(out, f"jaad_{split}_3_2_2.csv"))
            assert len(got) == len(want), (split, len(got), len(want), got)
            for g, w in zip(got, want):
                assert g == w, (split, g, w)
        assert "train   3 videos (video_0001..video_0003)" in r.stdout, r.stdout
        assert "2 dropped (crossing while observed),     4 samples: 1 crossing / 3 not" in r.stdout, r.stdout
        assert "1 spanning a frame gap" in r.stdout, r.stdout
        # The exact text pandas to_csv writes: floats as repr, lists quoted, '\n' line ends.
        with open(os.path.join(out, "jaad_val_3_2_2.csv"), newline="") as f:
            text = f.read()
        assert text.splitlines(keepends=True)[1] == (
            '1.0,"[[612.0, 430.0, 24.0, 60.0], [615.0, 430.5, 24.0, 61.0], [618.0, 431.0, 24.0, 62.0]]",'
            '"[[621.0, 431.5, 24.0, 63.0], [624.0, 432.0, 24.0, 64.0]]",'
            '"[\'scene/0004\', \'scene/0004\', \'scene/0004\']","[\'0000.png\', \'0001.png\', \'0002.png\']",'
            '"[0.0, 0.0, 0.0]","[0.0, 1.0]",1.0\n'), text
        assert "\r" not in text


def test_public_getitem_port_reads_the_csv():
    with tempfile.TemporaryDirectory() as d:
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        assert convert(d).returncode == 0
        train = read_like_public(os.path.join(d, "out", "jaad_train_3_2_2.csv"))
        obs_speed, true_speed, obs, true, one_hot, label = getitem(train[0], OBS, PRED)
        assert obs_speed.shape == (OBS - 1, 4) and true_speed.shape == (PRED, 4), (obs_speed.shape, true_speed.shape)
        assert obs.shape == (OBS, 4) and true.shape == (PRED, 4) and one_hot.shape == (PRED, 2)
        # A moves (5, -1) px a frame and grows 1 px in height: the centre's y moves -1 + 0.5.
        assert np.array_equal(obs_speed, np.tile(np.float32([5.0, -0.5, 0.0, 1.0]), (OBS - 1, 1))), obs_speed
        assert np.array_equal(true_speed, np.tile(np.float32([5.0, -0.5, 0.0, 1.0]), (PRED, 1))), true_speed
        assert np.array_equal(one_hot, np.float32([[1, 0], [1, 0]])) and label == 0.0
        # A's window at 2: future frames 5 (not crossing) and 6 (crossing).
        _, true_speed, _, _, one_hot, label = getitem(train[1], OBS, PRED)
        assert np.array_equal(one_hot, np.float32([[1, 0], [0, 1]])) and label == 1.0, (one_hot, label)
        # D's window spans its gap (frames 0, 1, 2 | 10, 11): the first target velocity jumps 8 frames.
        _, true_speed, _, _, _, _ = getitem(train[2], OBS, PRED)
        assert np.array_equal(true_speed[0], np.float32([4.0, 4.0, 0.0, 8.0])), true_speed
        # E's 'irrelevant' future frame: -1 stays -1 and becomes the pair (2, -1), label 0.
        _, _, _, _, one_hot, label = getitem(train[3], OBS, PRED)
        assert np.array_equal(one_hot, np.float32([[1, 0], [2, -1]])) and label == 0.0, (one_hot, label)
        # skip 2 subsamples when reading: 2 observed boxes (1 velocity), 1 target.
        obs_speed, true_speed, *_ = getitem(train[0], OBS, PRED, skip=2)
        assert obs_speed.shape == (1, 4) and true_speed.shape == (1, 4)
        try:
            import pandas as pd  # optional: the real reader, when installed
            pd.read_csv  # noqa: B018 (a leftover directory imports as an empty namespace package)
        except (ImportError, AttributeError):
            print("     (pandas not installed: the pandas comparison is skipped)")
            return
        for split in ("train", "val"):
            path = os.path.join(d, "out", f"jaad_{split}_3_2_2.csv")
            df = pd.read_csv(path)
            for c in df.columns:
                try:
                    df[c] = df[c].apply(ast.literal_eval)
                except ValueError:
                    continue
            assert df.to_dict("records") == read_like_public(path), split


def write_clone(path: str, videos: dict[str, list[dict]] | None = None, extra: dict[str, bytes] | None = None) -> None:
    """A JAAD clone's layout (the directory the public preprocessor's --data_path names): annotations/<video>.xml
    beside the other annotation directories and files, which the tool does not read."""
    files = {f"annotations/{v}.xml": video_xml(v, t, *SIZES.get(v, (1920, 1080))).encode()
             for v, t in (VIDEOS if videos is None else videos).items()}
    files["annotations_attributes/video_0001_attributes.xml"] = b"<ped_attributes/>"
    files["jaad_data.py"] = b"# the dataset's interface\n"
    files.update(extra or {})
    for name, data in files.items():
        os.makedirs(os.path.dirname(os.path.join(path, name)), exist_ok=True)
        with open(os.path.join(path, name), "wb") as f:
            f.write(data)


# Two videos after train + val (3 + 2 of the synthetic split): the test split. video_0006 holds
# video_0002's tracks, video_0007 video_0001's; the IDs restart at 1 in the test split.
WITH_TEST = dict(VIDEOS, video_0006=VIDEOS["video_0002"], video_0007=VIDEOS["video_0001"])
EXPECTED_TEST = [expected_sample(1, "video_0006", E, 2, 0.0), expected_sample(2, "video_0007", A, 0, 0.0),
                 expected_sample(2, "video_0007", A, 2, 1.0), expected_sample(4, "video_0007", D, 0, 0.0)]


def test_split_by_sorted_video_order_and_the_test_split():
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "out")
        # Seven videos where 3 + 2 are train + val: the sixth and seventh are the test split, written
        # as jaad_test_*.csv; train and val are as without them.
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"), WITH_TEST)
        r = convert(d)
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out)) == ["jaad_test_3_2_2.csv", "jaad_train_3_2_2.csv", "jaad_val_3_2_2.csv"]
        for split, want in dict(EXPECTED, test=EXPECTED_TEST).items():
            got = read_like_public(os.path.join(out, f"jaad_{split}_3_2_2.csv"))
            assert got == want, (split, got, want)
        assert "test    2 videos (video_0006..video_0007)" in r.stdout, r.stdout
        assert "splits written: train, val, test\n" in r.stdout, r.stdout
        assert r.stderr == "", r.stderr
        # The public __getitem__ port reads the test file as the others.
        test = read_like_public(os.path.join(out, "jaad_test_3_2_2.csv"))
        assert getitem(test[2], OBS, PRED)[5] == 1.0
        # Without test videos: train and val, and the line says why no test file was written; a test
        # file of an earlier run is left alone, with a note naming it.
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        r = convert(d)
        assert r.returncode == 0, r.stderr
        assert "splits written: train, val; not written: test (no video after the first 3 + 2 = 5; the " \
               "annotations hold 5 videos)" in r.stdout, r.stdout
        assert "jaad_test_3_2_2.csv is left from an earlier run: no test video here" in r.stderr, r.stderr
        assert read_like_public(os.path.join(out, "jaad_test_3_2_2.csv")) == EXPECTED_TEST
        # The public ratios of 346: the first 242 train; with the five videos, all are train.
        shutil.rmtree(out)
        r = run_tool("--data-dir", d, "--out-dir", out, *SETTING)
        assert r.returncode == 0, r.stderr
        assert os.listdir(out) == ["jaad_train_3_2_2.csv"], os.listdir(out)
        assert "5 videos, fewer than train + val = 242 + 69" in r.stderr, r.stderr
        assert "splits written: train; not written: val (no video after the first 242; the annotations hold " \
               "5 videos), test (no video after the first 242 + 69 = 311" in r.stdout, r.stdout
        assert len(read_rows(os.path.join(out, "jaad_train_3_2_2.csv"))) == 6
        # A video numbered as one of the full dataset's test videos (0312-0346) but in train by position
        # (videos are missing before it), as the public split by position puts it: used, with a note.
        shutil.rmtree(out)
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"), {"video_0001": VIDEOS["video_0001"],
                                                                     "video_0312": VIDEOS["video_0004"]})
        r = run_tool("--data-dir", d, "--out-dir", out)
        assert r.returncode == 0, r.stderr
        assert "video_0312, a test video of the full dataset, falls into train here" in r.stderr, r.stderr
        assert "train   2 videos (video_0001..video_0312)" in r.stdout, r.stdout


def test_public_split_of_a_full_synthetic_dataset():
    """313 synthetic videos under the default ratios: 0001-0242 train, 0243-0311 val, the rest test.
    (Crafted tracks: not the real JAAD videos of those numbers.)"""
    names = [f"video_{i:04d}" for i in range(1, 314)]
    videos: dict[str, list[dict]] = {n: [] for n in names}
    for n in ("video_0242", "video_0243", "video_0311", "video_0312", "video_0313"):
        videos[n] = VIDEOS["video_0005"]  # G: one sample per video
    with tempfile.TemporaryDirectory() as d:
        write_clone(d, videos)
        out = os.path.join(d, "out")
        r = run_tool("--data-dir", d, "--out-dir", out, *SETTING)
        assert r.returncode == 0, r.stderr
        assert "train 242 videos (video_0001..video_0242)" in r.stdout, r.stdout
        assert "val    69 videos (video_0243..video_0311)" in r.stdout, r.stdout
        assert "test    2 videos (video_0312..video_0313)" in r.stdout, r.stdout
        assert "splits written: train, val, test\n" in r.stdout and r.stderr == "", (r.stdout, r.stderr)
        for split, want in (("train", ["scene/0242"]), ("val", ["scene/0243", "scene/0311"]),
                            ("test", ["scene/0312", "scene/0313"])):
            got = read_like_public(os.path.join(out, f"jaad_{split}_3_2_2.csv"))
            assert [s["scenefolderpath"][0] for s in got] == want, (split, got)
            assert [s["ID"] for s in got] == [float(i + 1) for i in range(len(want))], (split, got)


def test_clone_directory_reads_as_the_archive():
    """--data-dir naming a JAAD clone (annotations/*.xml) gives the archive's bytes; refusals as for it."""
    with tempfile.TemporaryDirectory() as d:
        arch, clone = os.path.join(d, "arch"), os.path.join(d, "JAAD")
        os.makedirs(arch)
        write_archive(os.path.join(arch, "jaad_annotations.tar.xz"), WITH_TEST)
        write_clone(clone, WITH_TEST)
        r1, r2 = convert(arch), convert(clone)
        assert r1.returncode == 0 and r2.returncode == 0, (r1.stderr, r2.stderr)
        assert contents(os.path.join(arch, "out")) == contents(os.path.join(clone, "out"))
        assert len(contents(os.path.join(clone, "out"))) == 3
        assert r2.stdout.replace(clone, arch) == r1.stdout, (r1.stdout, r2.stdout)
        # A directory holding both: the archive is read, with a note.
        write_clone(arch, {"video_0001": VIDEOS["video_0001"]})
        r = convert(arch)
        assert r.returncode == 0 and "holds both jaad_annotations.tar.xz and annotations/: reading the archive" \
            in r.stderr, r.stderr
        assert "splits written: train, val, test\n" in r.stdout, r.stdout
        # Refusals: a non-.xml entry, an empty annotations/, broken XML; one line each, nothing written.
        cases = [
            ({"annotations/notes.txt": b"x"}, "notes.txt: not an .xml file in annotations/"),
            ({"annotations/sub/video_0009.xml": b"x"}, "sub: not an .xml file in annotations/"),
            ({"annotations/video_0002.xml": b"<annotations><meta>"}, "video_0002.xml: not valid XML"),
        ]
        for extra, message in cases:
            bad = os.path.join(d, "bad")
            write_clone(bad, extra=extra)
            r = run_tool("--data-dir", bad, "--out-dir", os.path.join(bad, "out"), *SETTING, *SPLIT_ARGS)
            assert r.returncode == 1 and message in r.stderr, (message, r.stderr)
            assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
            assert not os.path.exists(os.path.join(bad, "out"))
            shutil.rmtree(bad)
        os.makedirs(os.path.join(d, "empty", "annotations"))
        r = convert(os.path.join(d, "empty"))
        assert r.returncode == 1 and "no annotations/*.xml files" in r.stderr, r.stderr
        r = convert(os.path.join(d, "nowhere"))
        assert r.returncode == 1 and "no annotations archive" in r.stderr and "or a JAAD clone" in r.stderr, r.stderr


def test_bad_input_gives_a_clean_error_and_writes_nothing():
    def corrupt(video: str, tracks: list[dict], edit) -> dict[str, bytes]:
        return {f"annotations/{video}.xml": edit(video_xml(video, tracks)).encode()}

    tr = VIDEOS["video_0001"]
    cases = [
        ({"extra": corrupt("video_0002", tr, lambda s: s[:len(s) // 2])}, "video_0002.xml: not valid XML"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace('xbr="55.0"', 'xbr="3000.0"', 1))},
         "lies outside the 1920 x 1080 frame by more than 8 px"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace('xbr="55.0"', 'xbr="5.0"', 1))}, "inverted box"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace('xbr="55.0"', 'xbr="nan"', 1))}, "is not finite"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace('ytl="700.0"', 'ytl="abc"', 1))},
         "ytl is not a number: 'abc'"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace(">crossing<", ">maybe<", 1))},
         "unknown cross value 'maybe'"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace('frame="3"', 'frame="600"', 1))},
         "frame outside [0, 600)"),
        ({"extra": corrupt("video_0002", tr, lambda s: s.replace("<width>1920</width>", "", 1))},
         "original_size/width is not an integer"),
    ]
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "out")
        os.makedirs(out)
        old = os.path.join(out, "jaad_train_3_2_2.csv")
        with open(old, "w") as f:
            f.write("previous output\n")
        r = convert(os.path.join(d, "nowhere"))
        assert r.returncode == 1 and "no annotations archive" in r.stderr and "Traceback" not in r.stderr, r.stderr
        for kw, message in cases:
            write_archive(os.path.join(d, "jaad_annotations.tar.xz"), **kw)
            r = convert(d)
            assert r.returncode == 1 and message in r.stderr, (message, r.stderr)
            assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        with open(os.path.join(d, "jaad_annotations.tar.xz"), "wb") as f:
            f.write(b"not an archive")
        r = convert(d)
        assert r.returncode == 1 and "cannot read the archive" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert os.listdir(out) == ["jaad_train_3_2_2.csv"], os.listdir(out)
        with open(old) as f:
            assert f.read() == "previous output\n"
        # An --out-dir that is a file: an error, the file untouched.
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        r = run_tool("--data-dir", d, "--out-dir", old, *SETTING, *SPLIT_ARGS)
        assert r.returncode == 1 and "exists and is not a directory" in r.stderr and "Traceback" not in r.stderr
        with open(old) as f:
            assert f.read() == "previous output\n"
        # A good run replaces the earlier output whole and leaves no temporary file.
        assert convert(d).returncode == 0
        assert sorted(os.listdir(out)) == ["jaad_train_3_2_2.csv", "jaad_val_3_2_2.csv"], os.listdir(out)
        assert len(read_rows(old)) == 4
        for bad in (["--input", "1"], ["--stride", "0"], ["--train-ratio", "0.9"]):
            r = run_tool("--data-dir", d, *SETTING, *SPLIT_ARGS, *bad)
            assert r.returncode == 2 and "error:" in r.stderr and "Traceback" not in r.stderr, (bad, r.stderr)


def test_real_archive_counts_when_available():
    """With $BBOXPRED_DATA/jaad (the provided annotations), the default setting's counts."""
    data = os.environ.get("BBOXPRED_DATA")
    if not data or not os.path.isfile(os.path.join(data, "jaad", "jaad_annotations.tar.xz")):
        print("     (BBOXPRED_DATA/jaad not available: skipped)")
        return
    with tempfile.TemporaryDirectory() as d:
        r = run_tool("--data-dir", os.path.join(data, "jaad"), "--out-dir", d)
        assert r.returncode == 0, r.stderr
        assert "2003 samples: 201 crossing / 1802 not" in r.stdout and "614 samples: 78 crossing / 536 not" in r.stdout, \
            r.stdout
        val = read_like_public(os.path.join(d, "jaad_val_16_16_16.csv"))
        assert all(getitem(s, 16, 16)[0].shape == (15, 4) for s in val)


# --- tools/jaad_to_detections.py: the detections CSVs of `bboxpred replay` ------------------

DET_TOOL = os.path.join(ROOT, "tools", "jaad_to_detections.py")
DET_COLUMNS = ["timestamp", "id", "frame", "x", "y", "w", "h", "cross"]
ARCHIVE_NAME = "jaad_annotations.tar.xz"


def contents(directory: str) -> dict[str, str]:
    out = {}
    for n in os.listdir(directory):
        with open(os.path.join(directory, n)) as f:
            out[n] = f.read()
    return out


def run_det(*args: str, data: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("BBOXPRED_DATA", "BBOXPRED_SAMPLES")}
    if data is not None:
        env["BBOXPRED_DATA"] = data
    return subprocess.run([sys.executable, DET_TOOL, *args], capture_output=True, text=True, env=env, cwd=ROOT)


def read_det(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        assert r.fieldnames == DET_COLUMNS, r.fieldnames
        return list(r)


def expected_det(video: str, fps: float = 30.0) -> list[list[str]]:
    """A video's rows written out from VIDEOS: the behaviour pedestrians' boxes (a later track of the
    same new id replacing an earlier one), sorted by frame, then old_id's number."""
    kept = {t["id"]: t for t in VIDEOS[video] if t["label"] == "pedestrian"}
    rows = []
    for t in kept.values():
        for f, box, c in t["boxes"]:
            rows.append((f, int(t["old_id"].removeprefix("pedestrian")), t["old_id"], centre(box),
                         {"not-crossing": 0, "crossing": 1, "irrelevant": -1}[c]))
    rows.sort()
    return [[repr(f / fps), pid, str(f), *map(repr, b), str(c)] for f, _, pid, b, c in rows]


def det_dir(d: str, *extra: str, out: str = "det") -> tuple[subprocess.CompletedProcess, str]:
    o = os.path.join(d, out)
    return run_det("--data-dir", d, "--out-dir", o, *SPLIT_ARGS, *extra), o


def test_detections_rows_order_centres_timestamps():
    with tempfile.TemporaryDirectory() as d:
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        r, out = det_dir(d, "--split", "train")
        assert r.returncode == 0, r.stderr
        # video_0003 has no behaviour pedestrian: a header alone, which replay refuses, is not written.
        assert sorted(os.listdir(out)) == [f"jaad_video_000{i}_detections.csv" for i in (1, 2)], os.listdir(out)
        assert "video_0003 has no behaviour pedestrian: no file written" in r.stderr, r.stderr
        for v in ("video_0001", "video_0002"):
            got = [list(row.values()) for row in read_det(os.path.join(out, f"jaad_{v}_detections.csv"))]
            assert got == expected_det(v), (v, got, expected_det(v))
        # video_0001: A (10 frames), C (4), D (6, listed out of order, with a gap): every box a row;
        # the other pedestrian ('ped1', 40 boxes) is not a behaviour pedestrian.
        assert "jaad_video_0001_detections.csv: 20 detections, 3 pedestrians, frames 0..23" in r.stdout, r.stdout
        with open(os.path.join(out, "jaad_video_0001_detections.csv"), newline="") as f:
            text = f.read()
        # Frame 0: A's (10, 700, 50, 800) and D's (300, 600, 320, 680) as centres; frame 1 at 1/30 s,
        # D 'irrelevant' (-1); rows of a frame by id, frames never decreasing; '\n' line ends.
        assert text.startswith(
            "timestamp,id,frame,x,y,w,h,cross\n"
            "0.0,pedestrian1,0,30.0,750.0,40.0,100.0,0\n"
            "0.0,pedestrian3,0,310.0,640.0,20.0,80.0,0\n"
            "0.03333333333333333,pedestrian1,1,35.0,749.5,40.0,101.0,0\n"
            "0.03333333333333333,pedestrian3,1,310.5,640.5,20.0,81.0,-1\n"), text
        assert "\r" not in text
        ts = [float(row["timestamp"]) for row in read_det(os.path.join(out, "jaad_video_0001_detections.csv"))]
        assert ts == sorted(ts) and ts[-1] == 23 / 30, ts
        # The default split is val: video_0004 (1280 x 720) and video_0005, whose replaced track is gone.
        r, out = det_dir(d, out="val")
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out)) == ["jaad_video_0004_detections.csv", "jaad_video_0005_detections.csv"]
        for v in ("video_0004", "video_0005"):
            got = [list(row.values()) for row in read_det(os.path.join(out, f"jaad_{v}_detections.csv"))]
            assert got == expected_det(v), (v, got)
        assert [row["frame"] for row in read_det(os.path.join(out, "jaad_video_0005_detections.csv"))] == \
            ["100", "101", "102", "103", "104"]
        # --video-fps: the clips' true 29.97; every timestamp is frame / fps.
        r, out = det_dir(d, "--videos", "video_0001", "--video-fps", "29.97", out="ntsc")
        assert r.returncode == 0, r.stderr
        rows = read_det(os.path.join(out, "jaad_video_0001_detections.csv"))
        assert [list(row.values()) for row in rows] == expected_det("video_0001", 29.97)
        assert all(float(row["timestamp"]) == int(row["frame"]) / 29.97 for row in rows)


def test_detections_boxes_are_the_samples_boxes():
    """The boxes of jaad_to_csv.py's samples are the detections' rows of the same frames, bit for bit."""
    with tempfile.TemporaryDirectory() as d:
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        assert convert(d).returncode == 0
        for split in ("train", "val"):
            r, out = det_dir(d, "--split", split, out=split)
            assert r.returncode == 0, r.stderr
            det: dict[tuple[str, str, int], list[float]] = {}
            for name in os.listdir(out):
                video = name.removeprefix("jaad_").removesuffix("_detections.csv")
                for row in read_det(os.path.join(out, name)):
                    det[video, row["id"], int(row["frame"])] = [float(row[c]) for c in "xywh"]
            samples = read_like_public(os.path.join(d, "out", f"jaad_{split}_3_2_2.csv"))
            assert len(samples) == len(EXPECTED[split]), samples
            for s in samples:
                video = "video_" + s["scenefolderpath"][0].split("/")[-1]
                frames = [int(f.removesuffix(".png")) for f in s["filename"]]
                peds = {p for v, p, _ in det if v == video}
                assert any([det.get((video, p, f)) for f in frames] == s["bounding_box"] for p in peds), s


def test_detections_split_selection_and_refusals():
    with tempfile.TemporaryDirectory() as d:
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        # --videos alone: any train or val video, by name or number; nothing else is written.
        r, out = det_dir(d, "--videos", "video_0002", "4")
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out)) == ["jaad_video_0002_detections.csv", "jaad_video_0004_detections.csv"]
        out = os.path.join(d, "det")
        before = contents(out)
        refused = [
            (["--split", "val", "--videos", "video_0002"], "--videos video_0002 is a train video, not val"),
            (["--videos", "video_0312"], "video_0312: one of the withheld test videos video_0312-video_0346"),
            (["--videos", "video_0009"], "--videos video_0009: no such video in the archive"),
            (["--videos", "video_0004", "video_0009"], "--videos video_0009: no such video"),
        ]
        for extra, message in refused:
            r, _ = det_dir(d, *extra)
            assert r.returncode == 1 and message in r.stderr, (extra, r.stderr)
            assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        # The public ratios of 346: the five videos are all train, so the default val split is empty.
        r = run_det("--data-dir", d, "--out-dir", out)
        assert r.returncode == 1 and "the val split holds none of the archive's 5 videos" in r.stderr, r.stderr
        assert contents(out) == before, os.listdir(out)
        # The reader's refusals: an archive holding a withheld test video, or more videos than train + val.
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"), {"video_0001": VIDEOS["video_0001"],
                                                                     "video_0312": VIDEOS["video_0004"]})
        r, out2 = det_dir(d, "--videos", "video_0001", out="w")
        assert r.returncode == 1 and "video_0312, one of the withheld test videos" in r.stderr, r.stderr
        assert not os.path.exists(out2)
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"), dict(VIDEOS, video_0006=VIDEOS["video_0004"]))
        r, out2 = det_dir(d, "--split", "train", out="w")
        assert r.returncode == 1 and "video_0006... would be test videos" in r.stderr, r.stderr
        assert not os.path.exists(out2)
        # Two tracks of one old_id with a box at the same frame: replay would refuse the id twice in a frame.
        dup = {"video_0001": VIDEOS["video_0001"] + [ped("0_1_9b", "pedestrian1", walker([3], 5, 0, 5, 0, 9, 9))]}
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"), dup)
        r, out2 = det_dir(d, "--split", "train", out="w")
        assert r.returncode == 1 and "video_0001: pedestrian1 has two boxes at frame 3" in r.stderr, r.stderr
        assert not os.path.exists(out2)
        r, _ = det_dir(os.path.join(d, "nowhere"))
        assert r.returncode == 1 and "no annotations archive" in r.stderr and "Traceback" not in r.stderr
        # An --out-dir that is a file: an error, the file untouched.
        write_archive(os.path.join(d, "jaad_annotations.tar.xz"))
        a_file = os.path.join(out, "jaad_video_0002_detections.csv")
        r = run_det("--data-dir", d, "--out-dir", a_file, *SPLIT_ARGS)
        assert r.returncode == 1 and "exists and is not a directory" in r.stderr, r.stderr
        assert contents(out) == before
        # $BBOXPRED_DATA/jaad is the default --data-dir; without it, --data-dir is required.
        os.makedirs(os.path.join(d, "env", "jaad"))
        os.replace(os.path.join(d, "jaad_annotations.tar.xz"), os.path.join(d, "env", "jaad", ARCHIVE_NAME))
        r = run_det("--out-dir", os.path.join(d, "env", "out"), *SPLIT_ARGS, data=os.path.join(d, "env"))
        assert r.returncode == 0 and len(os.listdir(os.path.join(d, "env", "out"))) == 2, r.stderr
        bad_options = [
            ["--out-dir", out],                                            # no --data-dir, BBOXPRED_DATA unset
            ["--data-dir", d],                                             # no --out-dir
            ["--data-dir", d, "--out-dir", out, "--split", "test"],
            ["--data-dir", d, "--out-dir", out, "--video-fps", "0"],
            ["--data-dir", d, "--out-dir", out, "--video-fps", "nan"],
            ["--data-dir", d, "--out-dir", out, "--video-fps", "-30"],
            ["--data-dir", d, "--out-dir", out, *SPLIT_ARGS, "--train-ratio", "0.9"],
            ["--data-dir", d, "--out-dir", out, "--box-margin", "-1"],
            ["--data-dir", d, "--out-dir", out, "--videos"],
        ]
        for bad in bad_options:
            r = run_det(*bad)
            assert r.returncode == 2 and "error:" in r.stderr and "Traceback" not in r.stderr, (bad, r.stderr)
        assert sorted(os.listdir(out)) == sorted(before) and not any(".tmp" in n for n in os.listdir(out))
        help_text = run_det("--help").stdout
        assert "29.97" in help_text and "default 30" in help_text, help_text


def test_detections_real_archive_when_available():
    """With $BBOXPRED_DATA/jaad, a val video's stream; with $BBOXPRED_CLI (a bboxpred binary), replayed."""
    data = os.environ.get("BBOXPRED_DATA")
    if not data or not os.path.isfile(os.path.join(data, "jaad", ARCHIVE_NAME)):
        print("     (BBOXPRED_DATA/jaad not available: skipped)")
        return
    with tempfile.TemporaryDirectory() as d:
        r = run_det("--out-dir", d, "--videos", "video_0244", data=data)
        assert r.returncode == 0, r.stderr
        assert "video_0244_detections.csv: 743 detections, 4 pedestrians, frames 0..239" in r.stdout, r.stdout
        r = run_det("--out-dir", d, "--split", "train", "--videos", "video_0244", data=data)
        assert r.returncode == 1 and "is a val video, not train" in r.stderr, r.stderr
        cli = os.environ.get("BBOXPRED_CLI")
        if not cli or not os.access(cli, os.X_OK):
            print("     (BBOXPRED_CLI not set: the replay is skipped)")
            return
        pred = os.path.join(d, "pred.csv")
        r = subprocess.run([cli, "replay", "--weights", os.path.join(ROOT, "weights", "pvlstm_jaad_16x16.safetensors"),
                            "--detections", os.path.join(d, "jaad_video_0244_detections.csv"), "--output", pred],
                           capture_output=True, text=True)
        # Four gapless tracks of 240, 240, 240 and 23 frames: each predicted from its 16th frame on.
        assert r.returncode == 0 and "743 detections, 240 frames, 683 predictions at 30 fps" in r.stderr, r.stderr
        with open(pred, newline="") as f:
            assert sum(1 for _ in csv.DictReader(f)) == 683


def main(argv: list[str]) -> int:
    tests = [(n, f) for n, f in globals().items() if n.startswith("test_") and callable(f)]
    if argv:
        tests = [(n, f) for n, f in tests if any(a in n for a in argv)]
    passed = failed = 0
    for name, fn in tests:
        start = time.monotonic()
        try:
            fn()
        except Exception:
            failed += 1
            print(f"FAIL {name} ({time.monotonic() - start:.1f} s)")
            traceback.print_exc()
        else:
            passed += 1
            print(f"ok   {name} ({time.monotonic() - start:.1f} s)")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
