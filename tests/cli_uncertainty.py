"""pytest suite of the calibrated uncertainty on the command line: predict and replay
write predicted_std, a + b * observed speed from the file's 'uncertainty' metadata
(checked against that rule in NumPy); a file without it writes no such column.

    BBOXPRED_CLI=build/cli/bboxpred /usr/bin/python3 -m pytest -q tests/cli_uncertainty.py
"""
from __future__ import annotations

import ast
import csv
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import weights_metadata  # noqa: E402

FIXTURE_3D = os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_last_minimal.safetensors")
FIXTURE_2D = os.path.join(ROOT, "tests", "fixtures", "h21_o16p16_2d_feedback.safetensors")


@pytest.fixture(scope="module")
def cli() -> str:
    path = os.environ.get("BBOXPRED_CLI")
    if not path:
        pytest.skip("BBOXPRED_CLI (the bboxpred binary) is not set")
    return path


def run(cli: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([cli, *args], capture_output=True, text=True)


def calibrated(tmp_path, fixture: str, steps: int, dim: int, seed: int = 0):
    """A copy of `fixture` with 'uncertainty' of `steps` steps; returns (path, a, b)."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0.05, 0.5, (steps, dim)), rng.uniform(0.0, 2.0, (steps, dim))
    path = str(tmp_path / ("calibrated_" + os.path.basename(fixture)))
    shutil.copy(fixture, path)
    weights_metadata.set_keys(path, {"uncertainty": json.dumps(
        {"version": 1, "model": "affine_speed", "distribution": "laplace", "a": a.tolist(), "b": b.tolist()})})
    return path, a, b


def tracks_csv(path, n: int, observe: int, future: int, dim: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    start = rng.uniform(200, 800, (n, 1, dim)) if dim == 4 else rng.uniform(-5, 5, (n, 1, dim))
    step = rng.uniform(-3, 3, (n, 1, dim)) if dim == 4 else rng.uniform(-0.3, 0.3, (n, 1, dim))
    boxes = start + step * np.arange(observe + future)[None, :, None]
    boxes[..., dim // 2:] = 50.0 if dim == 4 else 1.0
    boxes = np.round(boxes, 3)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["", "bounding_box", "future_bounding_box"])
        for i in range(n):
            w.writerow([i, str(boxes[i, :observe].tolist()), str(boxes[i, observe:].tolist())])
    return boxes[:, :observe]


def column(path: str, name: str) -> list[np.ndarray] | None:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if name not in rows[0]:
        return None
    return [np.array(ast.literal_eval(r[name]), dtype=np.float64) for r in rows]


def expected_std(obs: np.ndarray, a: np.ndarray, b: np.ndarray, horizon: int) -> np.ndarray:
    d = obs.shape[-1]
    seen = obs.astype(np.float32).astype(np.float64)  # as the float model sees them
    speed = np.linalg.norm(seen[:, -1, :d // 2] - seen[:, -2, :d // 2], axis=1)
    return a[None, :horizon] + b[None, :horizon] * speed[:, None, None]


@pytest.mark.parametrize("fixture,dim", [(FIXTURE_3D, 6), (FIXTURE_2D, 4)])
def test_predict_writes_predicted_std(cli, tmp_path, fixture, dim):
    observe, future = (4, 4) if dim == 6 else (16, 16)
    weights, a, b = calibrated(tmp_path, fixture, future, dim)
    obs = tracks_csv(tmp_path / "tracks.csv", 7, observe, future, dim)
    out = tmp_path / "pred.csv"
    r = run(cli, "predict", "--weights", weights, "--input", str(tmp_path / "tracks.csv"), "--output", str(out))
    assert r.returncode == 0, r.stderr
    assert "with predicted_std (laplace)" in r.stderr
    std = np.stack(column(str(out), "predicted_std"))
    assert std.shape == (7, future, dim)
    # The CLI prints shortest float32 decimals: within float32 rounding of the rule.
    np.testing.assert_allclose(std, expected_std(obs, a, b, future), rtol=2e-6)
    with open(out) as f:
        assert f.readline().rstrip("\n").endswith(",predicted_std")
    # The same file without the key: no column, the same boxes.
    plain = tmp_path / "plain.csv"
    assert run(cli, "predict", "--weights", fixture, "--input", str(tmp_path / "tracks.csv"),
               "--output", str(plain)).returncode == 0
    assert column(str(plain), "predicted_std") is None
    assert column(str(plain), "predicted_bounding_box")[3].tolist() == column(str(out), "predicted_bounding_box")[3].tolist()


def test_predict_beyond_the_fitted_steps_has_no_std(cli, tmp_path):
    weights, _, _ = calibrated(tmp_path, FIXTURE_3D, 3, 6)  # fitted for 3 steps, horizon 4
    tracks_csv(tmp_path / "tracks.csv", 3, 4, 4, 6)
    out = tmp_path / "pred.csv"
    r = run(cli, "predict", "--weights", weights, "--input", str(tmp_path / "tracks.csv"), "--output", str(out))
    assert r.returncode == 0, r.stderr
    assert "no predicted_std: the uncertainty of" in r.stderr and "fitted for 3 steps, the horizon is 4" in r.stderr
    assert column(str(out), "predicted_std") is None


def test_replay_writes_predicted_std(cli, tmp_path):
    weights, a, b = calibrated(tmp_path, FIXTURE_2D, 16, 4)
    weights_metadata.set_keys(weights, {"fps": "30"})
    rng = np.random.default_rng(4)
    rows, tracks = [], {}
    for pid in ("a", "b"):
        start, v = rng.uniform(300, 900, 2), rng.uniform(-4, 4, 2)
        tracks[pid] = [[*(start + v * t), 40.0, 100.0] for t in range(20)]
    for t in range(20):
        for pid in ("a", "b"):
            rows.append([t / 30, pid, *tracks[pid][t]])
    det = tmp_path / "det.csv"
    with open(det, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["timestamp", "id", "x", "y", "w", "h"])
        w.writerows(rows)
    out = tmp_path / "replay.csv"
    r = run(cli, "replay", "--weights", weights, "--detections", str(det), "--output", str(out))
    assert r.returncode == 0, r.stderr
    with open(out, newline="") as f:
        got = list(csv.DictReader(f))
    assert len(got) == 2 * (20 - 16 + 1)
    for row in got:
        k = round(float(row["timestamp"]) * 30)
        obs = np.array(tracks[row["id"]][k - 15:k + 1])[None]
        std = np.array(ast.literal_eval(row["predicted_std"]))
        np.testing.assert_allclose(std[None], expected_std(obs, a, b, 16), rtol=2e-6)


def uncertainty_reference(pred: np.ndarray, std: np.ndarray, true: np.ndarray) -> dict:
    r = np.abs(true - pred)
    beta = std / np.sqrt(2)
    return {"within_1sigma": np.mean(r <= std), "within_2sigma": np.mean(r <= 2 * std), "mean_std": np.mean(std),
            "gaussian_nll": np.mean(np.log(std) + r ** 2 / (2 * std ** 2)) + 0.5 * np.log(2 * np.pi),
            "laplace_nll": np.mean(np.log(2 * beta) + r / beta), "count": r.size}


@pytest.mark.parametrize("fixture,dim", [(FIXTURE_3D, 6), (FIXTURE_2D, 4)])
def test_evaluate_reports_coverage_and_nll(cli, tmp_path, fixture, dim):
    observe, future = (4, 4) if dim == 6 else (16, 16)
    weights, a, b = calibrated(tmp_path, fixture, future, dim, seed=3)
    tracks = str(tmp_path / "tracks.csv")
    tracks_csv(tracks, 40, observe, future, dim, seed=8)
    pred = str(tmp_path / "pred.csv")
    assert run(cli, "predict", "--weights", weights, "--input", tracks, "--output", pred).returncode == 0
    boxes, std = np.stack(column(pred, "predicted_bounding_box")), np.stack(column(pred, "predicted_std"))
    true = np.stack(column(tracks, "future_bounding_box"))
    want = uncertainty_reference(boxes, std, true)
    for source in (["--weights", weights], ["--predictions", pred]):
        r = run(cli, "evaluate", "--input", tracks, *source, "--json", "--per-step")
        assert r.returncode == 0, r.stderr
        got = json.loads(r.stdout)["uncertainty"]
        assert got["count"] == want["count"]
        for k in ("within_1sigma", "within_2sigma"):
            assert got[k] == pytest.approx(want[k], abs=1.5 / want["count"]), k  # a coordinate at the edge may flip
        for k in ("mean_std", "gaussian_nll", "laplace_nll"):
            assert got[k] == pytest.approx(want[k], rel=1e-5), k  # the file's digits against the model's floats
        assert ("distribution" in got) == (source[0] == "--weights")
        steps = json.loads(r.stdout)["per_step"]
        np.testing.assert_allclose(steps["mean_std"], std.mean(axis=(0, 2)), rtol=1e-5)
    # Under --batch-mean, the tracks of the complete batches only, as the other figures.
    r = run(cli, "evaluate", "--input", tracks, "--weights", weights, "--json", "--batch-mean", "15")
    kept = json.loads(r.stdout)
    assert kept["count"] == 30 and kept["uncertainty"]["count"] == 30 * future * dim
    assert kept["uncertainty"]["mean_std"] == pytest.approx(std[:30].mean(), rel=1e-5)
    table = run(cli, "evaluate", "--input", tracks, "--weights", weights).stdout
    assert "uncertainty (laplace): within 1 std" in table and "Laplace NLL" in table
    # Without std, no uncertainty figures.
    plain = run(cli, "evaluate", "--input", tracks, "--weights", fixture, "--json")
    assert "uncertainty" not in json.loads(plain.stdout)


def edited_predictions(cli, tmp_path, name, value):
    """(tracks, predictions) of a calibrated 3D model, its predictions' column `name` set to
    `value` at data row 2, step 2, coordinate 1."""
    weights, _, _ = calibrated(tmp_path, FIXTURE_3D, 4, 6)
    tracks = str(tmp_path / "tracks.csv")
    tracks_csv(tracks, 5, 4, 4, 6)
    pred = str(tmp_path / "pred.csv")
    assert run(cli, "predict", "--weights", weights, "--input", tracks, "--output", pred).returncode == 0
    with open(pred, newline="") as f:
        rows = list(csv.reader(f))
    col = rows[0].index(name)
    cell = ast.literal_eval(rows[3][col])
    cell[2][1] = value
    rows[3][col] = str(cell)  # nan: the literal's 'nan', which the reader takes as NaN
    with open(pred, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    return tracks, pred


@pytest.mark.parametrize("value,message", [("0", "is not a finite number > 0"), ("-1", "is not a finite number > 0"),
                                           ("nan", "is not a finite number > 0")])
def test_evaluate_refuses_bad_predicted_std(cli, tmp_path, value, message):
    tracks, pred = edited_predictions(cli, tmp_path, "predicted_std", float(value))
    r = run(cli, "evaluate", "--input", tracks, "--predictions", pred)
    assert r.returncode == 1
    assert "row 2" in r.stderr and "predicted_std" in r.stderr, r.stderr
    if value != "nan":
        assert message in r.stderr and "step 2" in r.stderr and "coordinate 1" in r.stderr, r.stderr


@pytest.mark.parametrize("name,value", [("predicted_bounding_box", 1e308), ("predicted_std", 1e-308)])
def test_evaluate_names_the_overflowing_standardized_residual(cli, tmp_path, name, value):
    # A finite residual and σ whose (residual / σ)² overflows: that is what the message says,
    # not that the residual is not finite.
    tracks, pred = edited_predictions(cli, tmp_path, name, value)
    r = run(cli, "evaluate", "--input", tracks, "--predictions", pred)
    assert r.returncode == 1, r.stderr
    assert "track 2, step 2, coordinate 1" in r.stderr, r.stderr
    assert "the squared standardized residual, (residual / σ)², overflows" in r.stderr, r.stderr
    assert "residual is not finite" not in r.stderr, r.stderr


@pytest.mark.parametrize("fixture,dim", [(FIXTURE_3D, 6), (FIXTURE_2D, 4)])
def test_plot_draws_the_last_steps_1_std_region(cli, tmp_path, fixture, dim):
    import xml.etree.ElementTree as ET

    observe, future = (4, 4) if dim == 6 else (16, 16)
    weights, a, b = calibrated(tmp_path, fixture, future, dim, seed=4)
    tracks = str(tmp_path / "tracks.csv")
    obs = tracks_csv(tracks, 4, observe, future, dim, seed=2)
    svg = str(tmp_path / "plot.svg")
    r = run(cli, "plot", "--input", tracks, "--weights", weights, "--output", svg, "--rows", "0-2")
    assert r.returncode == 0, r.stderr
    root = ET.parse(svg).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    scale = float(root.get("data-scale"))
    ellipses = root.findall(".//s:g[@class='track']/s:ellipse[@class='std']", ns)
    assert len(ellipses) == 3
    want = expected_std(obs[:3], a, b, future)[:, -1]  # [3, D]: the last step's
    u, v = (0, 2) if dim == 6 else (0, 1)  # bird's-eye x, z; image x, y
    for e, s in zip(ellipses, want):
        assert float(e.get("data-std-u")) == pytest.approx(s[u], rel=1e-6)
        assert float(e.get("data-std-v")) == pytest.approx(s[v], rel=1e-6)
        assert float(e.get("rx")) == pytest.approx(s[u] * scale, abs=2e-3)
    assert "1 std of the last predicted centre" in open(svg).read()
    plain = str(tmp_path / "plain.svg")
    assert run(cli, "plot", "--input", tracks, "--weights", fixture, "--output", plain).returncode == 0
    assert "<ellipse" not in open(plain).read()
