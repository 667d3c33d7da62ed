"""pytest suite of tools/weights_metadata.py's edits, checked by the module's loader: a
result the loader refuses leaves the file as it was, one it takes replaces it.

Run from the repository root with the module importable (PYTHONPATH=<build>/python):
/usr/bin/python3 -m pytest -q tests/test_weights_metadata.py
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import safetensors_io  # noqa: E402
import weights_metadata  # noqa: E402

bboxpred = pytest.importorskip("bboxpred")
FIXTURE_3D = os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_last_minimal.safetensors")
FIXTURE_2D = os.path.join(ROOT, "tests", "fixtures", "h21_o16p16_2d_feedback.safetensors")
BAD_KEYS = [("fps", "nan"), ("fps", "-1"), ("fps", "inf"), ("observe", "5000"), ("predict", "0"),
            ("crossing_threshold", "2"), ("crossing_threshold", "0.5"),  # 2D only: the fixture is 3D
            ("hardtanh_limit", "5"), ("box_dim", "4"), ("task", "2D_bounding_box-intention"),
            ("clamp", "yes"), ("decoder", "x"), ("input_frame", "last_observed")]


def run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, os.path.join(ROOT, "tools", "weights_metadata.py"), *args],
                          capture_output=True, text=True)


def copy(fixture: str, directory) -> str:
    path = os.path.join(str(directory), os.path.basename(fixture))
    with open(fixture, "rb") as f, open(path, "wb") as g:
        g.write(f.read())
    return path


@pytest.mark.parametrize("key, value", BAD_KEYS)
def test_a_result_the_loader_refuses_leaves_the_file(tmp_path, key, value):
    # These gave rc 0 and a rewritten file that the loader then refused.
    path = copy(FIXTURE_3D, tmp_path)
    before = open(path, "rb").read()
    r = run_tool("--set", f"{key}={value}", path)
    assert r.returncode == 1 and len(r.stderr.splitlines()) == 1, r.stderr
    assert f"{path}: the edited file would not load, left unchanged: " in r.stderr, r.stderr
    assert open(path, "rb").read() == before
    assert os.listdir(tmp_path) == [os.path.basename(path)]  # no temporary left
    weights_metadata.set_keys(path, {key: value})  # unchecked: the loader does refuse it
    with pytest.raises(bboxpred.Error):
        bboxpred.PVLSTM.load(path)


def test_a_result_the_loader_takes_replaces_the_file(tmp_path):
    for fixture, pairs in ((FIXTURE_3D, {"fps": "2.5", "producer": "x"}),
                           (FIXTURE_2D, {"fps": "30", "crossing_threshold": "0.35"})):
        path = copy(fixture, tmp_path)
        r = run_tool(*(a for k, v in pairs.items() for a in ("--set", f"{k}={v}")), path)
        assert r.returncode == 0 and "sha256" in r.stdout, r.stderr
        meta = safetensors_io.read_header(path)[1]
        assert all(meta[k] == v for k, v in pairs.items()), meta
        bboxpred.PVLSTM.load(path)
    # A value set and set back gives the very bytes.
    path = copy(FIXTURE_3D, tmp_path)
    assert run_tool("--set", "fps=3", path).returncode == 0
    meta = dict(safetensors_io.read_header(path)[1])
    del meta["fps"]
    assert weights_metadata.edit(path, lambda m: meta)
    assert open(path, "rb").read() == open(FIXTURE_3D, "rb").read()
