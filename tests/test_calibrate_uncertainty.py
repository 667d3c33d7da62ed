"""pytest suite of tools/calibrate_uncertainty.py: the quantile fit against a brute-force
NumPy reference, recovery of a known Laplace scale, and the weights copy it writes.

Run from the repository root with the module importable (PYTHONPATH=<build>/python):
/usr/bin/python3 -m pytest -q tests/test_calibrate_uncertainty.py
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOLS = os.path.join(ROOT, "tools")
sys.path.insert(0, TOOLS)
import calibrate_uncertainty as cu  # noqa: E402

FIXTURE = os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_last_minimal.safetensors")  # 3D, 4 / 4


# --- brute-force reference of the constrained 2-parameter quantile regression ------

def pinball(y: np.ndarray, fit: np.ndarray, tau: float) -> float:
    u = y - fit
    return float(np.sum(np.where(u >= 0, tau * u, (tau - 1.0) * u)))


def brute_force_line(y: np.ndarray, s: np.ndarray, tau: float, floor: float) -> tuple[float, float, float]:
    """min over a >= floor, b >= 0 of the pinball loss of y - a - b s. The loss is convex
    and piecewise linear in (a, b), and the feasible set a pointed polyhedron, so a
    minimum lies on a vertex of the arrangement of the lines y_i = a + b s_i and the two
    bounds: two points, a point and b = 0, a point and a = floor, or the corner."""
    cands = [(floor, 0.0)]
    for i, j in itertools.combinations(range(y.size), 2):
        if s[i] != s[j]:
            b = (y[j] - y[i]) / (s[j] - s[i])
            cands.append((y[i] - b * s[i], b))
    cands += [(yi, 0.0) for yi in y]
    cands += [(floor, (yi - floor) / si) for yi, si in zip(y, s) if si != 0]
    best = (math.inf, 0.0, 0.0)
    for a, b in cands:
        if a >= floor - 1e-12 and b >= -1e-12:
            loss = pinball(y, a + b * s, tau)
            if loss < best[0]:
                best = (loss, a, b)
    return best


@pytest.mark.parametrize("case", range(12))
def test_quantile_line_matches_brute_force(case):
    rng = np.random.default_rng(100 + case)
    n = int(rng.integers(8, 30))
    tau = float(rng.choice([0.5, 0.8, 0.93, 0.97]))
    s = rng.uniform(0.0, 3.0, n)
    if case % 4 == 1:
        s = np.round(s, 0)  # ties in speed
    slope = [0.7, -0.5, 0.0, 2.0][case % 4]  # -0.5: the b >= 0 bound binds
    y = np.abs(0.2 + slope * s + rng.laplace(0.0, 0.3, n))
    if case % 3 == 2:
        y = y * 1e-4  # a small-scale coordinate (box sizes): tolerances must be relative
    floor = float(np.mean(y)) * (2e-6 if case % 5 else 0.8)  # 0.8: the a >= floor bound binds
    a, b = cu.quantile_line(y, s, tau, floor)
    assert a >= floor and b >= 0
    ref_loss, ref_a, ref_b = brute_force_line(y, s, tau, floor)
    loss = pinball(y, a + b * s, tau)
    assert abs(loss - ref_loss) <= 1e-6 * ref_loss, (loss, ref_loss, (a, b), (ref_a, ref_b))


@pytest.mark.parametrize("tau", [0.5, 0.7, 0.93, 0.99])
def test_quantile_constant_matches_brute_force(tau):
    rng = np.random.default_rng(7)
    y = np.abs(rng.laplace(0.0, 1.0, 37))
    for floor in (1e-6, float(np.quantile(y, 0.999))):
        got = cu.quantile_constant(y, tau, floor)
        ref = min(pinball(y, np.full_like(y, c), tau) for c in [floor, *y[y >= floor]])
        assert got >= floor
        assert abs(pinball(y, np.full_like(y, got), tau) - ref) <= 1e-9 * ref


def test_quantile_line_zero_speed_and_zero_residuals():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert cu.quantile_line(y, np.zeros(4), 0.5, 1e-6) == (cu.quantile_constant(y, 0.5, 1e-6), 0.0)
    assert cu.quantile_line(np.zeros(4), np.arange(4.0), 0.93, 1e-6) == (1e-6, 0.0)
    a, b = cu.fit_sigma(np.zeros((5, 2, 4)), np.arange(5.0), 0.93)
    assert (a > 0).all() and np.isfinite(a).all() and (b == 0).all()


def test_observed_speed():
    obs3 = np.zeros((2, 3, 6))
    obs3[0, 2, :3] = [3.0, 0.0, 4.0]  # last step (3, 0, 4): 5
    obs3[1, 1, :3] = [1.0, 1.0, 1.0]
    obs3[1, 2, :3] = [1.0, 3.0, 1.0]  # y counts in 3D: 2
    obs3[:, :, 3:] = [[[0.5, 1.7, 0.4]]]  # sizes do not
    obs3[1, 2, 3:] = [9.0, 9.0, 9.0]
    np.testing.assert_allclose(cu.observed_speed(obs3), [5.0, 2.0])
    obs2 = np.zeros((1, 2, 4))
    obs2[0, 1] = [6.0, 8.0, 50.0, 70.0]  # 2D: x, y only
    np.testing.assert_allclose(cu.observed_speed(obs2), [10.0])


def test_folds_keep_groups_whole_and_are_deterministic():
    groups = [("s", i // 3) for i in range(40)]  # 14 tracks of up to 3 windows
    f1 = cu.assign_folds(groups, 5)
    assert (f1 == cu.assign_folds(groups, 5)).all()
    assert set(f1.tolist()) == set(range(5))
    for g in set(groups):
        assert len({f1[i] for i, x in enumerate(groups) if x == g}) == 1
    with pytest.raises(cu.InputError):
        cu.assign_folds(groups[:6], 5)  # 2 tracks


# --- recovery of a known scale ------------------------------------------------------

def synthetic(rng, n, a_true, b_true):
    """|residuals| [n, H, D] of a Laplace of standard deviation a + b speed."""
    speed = rng.uniform(0.0, 2.0, n)
    sigma = a_true[None] + b_true[None] * speed[:, None, None]
    return np.abs(rng.laplace(0.0, sigma / math.sqrt(2.0))), speed


def test_recovers_laplace_scale_and_lands_in_the_bands():
    rng = np.random.default_rng(3)
    a_true = np.array([[0.3, 0.05]])  # one step, two coordinates: sigma grows with speed,
    b_true = np.array([[0.5, 0.0]])   # and sigma constant (the b >= 0 bound)
    absr, speed = synthetic(rng, 6000, a_true, b_true)
    # At tau = 1 - exp(-2 sqrt 2), sigma = quantile / 2 is the Laplace's standard
    # deviation itself; at another tau it is that times ln(1 / (1 - tau)) / (2 sqrt 2).
    # Tolerances: about 2.5 standard errors of a 93 % quantile line from 6000 rows.
    for tau in (1.0 - math.exp(-2.0 * math.sqrt(2.0)), cu.DEFAULT_LEVEL):
        factor = math.log(1.0 / (1.0 - tau)) / (2.0 * math.sqrt(2.0))
        a, b = cu.fit_sigma(absr, speed, tau)
        for s in (0.0, 1.0, 2.0):
            np.testing.assert_allclose(a + b * s, factor * (a_true + b_true * s), rtol=0.15)
        np.testing.assert_allclose(b[0, 0], factor * b_true[0, 0], rtol=0.2)
        assert 0.0 <= b[0, 1] <= 0.2 * factor * a_true[0, 1]
    groups = list(range(speed.size))
    cv = cu.cross_validate(absr, speed, cu.assign_folds(groups, 5), cu.DEFAULT_LEVEL)
    c1, c2 = cv["affine"]["sigma1"], cv["affine"]["sigma2"]
    assert ((c1 >= 0.63) & (c1 <= 0.78)).all() and (c2 >= 0.90).all(), (c1, c2)
    np.testing.assert_allclose(c1, 1.0 - math.sqrt(1.0 - cu.DEFAULT_LEVEL), atol=0.02)  # 0.735
    np.testing.assert_allclose(c2, cu.DEFAULT_LEVEL, atol=0.01)
    assert cu.band_misses(cv) == []
    # at equal coverage, the affine sigma is the sharper one
    np.testing.assert_allclose(cv["constant"]["sigma2"], cu.DEFAULT_LEVEL, atol=0.01)
    assert (cv["affine"]["width"] < 0.97 * cv["constant"]["width"]).all()


# --- the output file ------------------------------------------------------------

def read_header(path: str) -> tuple[dict, bytes]:
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8:8 + n]), raw[8 + n:]


def sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


@pytest.fixture(scope="module")
def tracks_csv(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("calib") / "tracks_4_4.csv")
    subprocess.run([sys.executable, os.path.join(TOOLS, "make_tracks.py"), path, "--tracks", "300",
                    "--observe", "4", "--future", "4", "--seed", "5"], check=True)
    return path


@pytest.fixture()
def weights(tmp_path):
    path = str(tmp_path / "model.safetensors")
    shutil.copyfile(FIXTURE, path)
    return path


def run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, os.path.join(TOOLS, "calibrate_uncertainty.py"), *args],
                          capture_output=True, text=True, env=os.environ.copy())


def test_writes_the_copy(tracks_csv, weights, tmp_path):
    bboxpred = pytest.importorskip("bboxpred")
    out = str(tmp_path / "out.safetensors")
    before = sha256(weights)
    mtime = os.stat(weights).st_mtime_ns
    r = run_tool(weights, tracks_csv, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "| step |" in r.stdout and "wrote" in r.stdout
    assert sha256(weights) == before and os.stat(weights).st_mtime_ns == mtime  # input untouched

    h_in, data_in = read_header(weights)
    h_out, data_out = read_header(out)
    assert data_out == data_in  # every tensor's bytes
    meta_in, meta_out = h_in.pop("__metadata__"), h_out.pop("__metadata__")
    assert h_out == h_in  # dtypes, shapes, offsets
    assert meta_out["selftest"] == meta_in["selftest"]
    assert {k: v for k, v in meta_out.items() if k != "uncertainty"} == meta_in
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]  # no temporary left

    value = json.loads(meta_out["uncertainty"])
    H, D = 4, 6
    assert set(value) == {"version", "model", "distribution", "a", "b", "fitted_on", "coverage"}
    assert value["version"] == 1 and value["model"] == "affine_speed" and value["distribution"] == "laplace"
    a, b = np.array(value["a"]), np.array(value["b"])
    assert a.shape == (H, D) and b.shape == (H, D)
    assert (a > 0).all() and (b >= 0).all() and np.isfinite(a).all() and np.isfinite(b).all()
    assert value["fitted_on"] == {"rows": 300, "csv": "tracks_4_4.csv"}
    cov = value["coverage"]
    assert set(cov) == {"folds", "sigma1", "sigma2", "width_affine", "width_constant"}
    assert cov["folds"] == 5
    for k in ("sigma1", "sigma2", "width_affine", "width_constant"):
        assert len(cov[k]) == H and all(isinstance(x, float) and math.isfinite(x) for x in cov[k])
    assert all(0 <= x <= y <= 1 for x, y in zip(cov["sigma1"], cov["sigma2"]))

    # the copy loads (self-test verified) and predicts as the input does
    m_in, m_out = bboxpred.PVLSTM.load(weights), bboxpred.PVLSTM.load(out)
    obs = np.random.default_rng(0).normal(size=(3, 4, 6)).astype(np.float32) * 0.1 + [0, 1.5, 10, 0.6, 1.7, 0.5]
    np.testing.assert_array_equal(m_in.predict(obs)[0], m_out.predict(obs)[0])

    # the stored fit is the one the module computes from the same residuals
    obs_all, fut, groups, _ = cu.read_tracks(tracks_csv, 4, 4, 6)
    absr = np.abs(cu.residuals(m_in, obs_all, fut))
    a_ref, b_ref = cu.fit_sigma(absr, cu.observed_speed(obs_all), cu.DEFAULT_LEVEL)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)

    # bboxpred's own sigma from the copy (a module built with with_std) is a + b speed
    try:
        _, _, std = m_out.predict(obs_all.astype(np.float32), with_std=True)
    except TypeError:
        pytest.skip("this bboxpred build has no predict(..., with_std=True)")
    speed32 = cu.observed_speed(obs_all.astype(np.float32))
    np.testing.assert_allclose(std, cu.sigma_of(a, b, speed32), rtol=1e-5)


def test_refuses_the_input_as_output(tracks_csv, weights):
    before = sha256(weights)
    for out in (weights, os.path.join(os.path.dirname(weights), ".", os.path.basename(weights))):
        r = run_tool(weights, tracks_csv, "-o", out, "--force")
        assert r.returncode == 2 and "input weights file" in r.stderr
    link = weights + ".link"
    os.link(weights, link)
    r = run_tool(weights, tracks_csv, "-o", link, "--force")
    assert r.returncode == 2 and "input weights file" in r.stderr
    assert sha256(weights) == before


def test_refuses_the_csv_as_output(tracks_csv, weights, tmp_path):
    # OUT naming the validation CSV, directly or through a link, would replace the data
    # with a weights file: refused like the weights file, --force or not
    csv_copy = str(tmp_path / "val.csv")
    shutil.copyfile(tracks_csv, csv_copy)
    before = sha256(csv_copy)
    os.link(csv_copy, csv_copy + ".hard")
    os.symlink(csv_copy, csv_copy + ".sym")
    for out in (csv_copy, os.path.join(str(tmp_path), ".", "val.csv"), csv_copy + ".hard", csv_copy + ".sym"):
        for force in ((), ("--force",)):
            r = run_tool(weights, csv_copy, "-o", out, *force)
            assert r.returncode == 2 and "input validation CSV" in r.stderr, (out, r.stderr)
    assert sha256(csv_copy) == before


def test_existing_output_needs_force(tracks_csv, weights, tmp_path):
    out = str(tmp_path / "exists.safetensors")
    with open(out, "wb") as f:
        f.write(b"keep me")
    r = run_tool(weights, tracks_csv, "-o", out)
    assert r.returncode == 2 and "--force" in r.stderr
    assert open(out, "rb").read() == b"keep me"
    r = run_tool(weights, tracks_csv, "-o", out, "--force")
    assert r.returncode == 0, r.stderr
    assert "uncertainty" in read_header(out)[0]["__metadata__"]


def test_check_exits_1_when_a_band_is_missed(tracks_csv, weights, tmp_path):
    # at --level 0.6, +-2 sigma holds about 60 %: the 0.90 band is missed
    r = run_tool(weights, tracks_csv, "-o", str(tmp_path / "a.safetensors"), "--level", "0.6")
    assert r.returncode == 0 and "bands MISSED" in r.stdout
    r = run_tool(weights, tracks_csv, "-o", str(tmp_path / "b.safetensors"), "--level", "0.6", "--check")
    assert r.returncode == 1 and "bands MISSED" in r.stdout


def test_wrong_csv_shape_is_refused(weights, tmp_path):
    path = str(tmp_path / "t_8_12.csv")
    subprocess.run([sys.executable, os.path.join(TOOLS, "make_tracks.py"), path, "--tracks", "20"], check=True)
    r = run_tool(weights, path, "-o", str(tmp_path / "o.safetensors"))
    assert r.returncode == 2 and "expected (4, 6)" in r.stderr
    assert not os.path.exists(tmp_path / "o.safetensors")


def hostile_csv(src: str, dst: str, column: str, change, rows: int = 1) -> None:
    """dst = src with change(cell) -> new cell applied to `column` of the first `rows`
    rows (the first on file line 2)."""
    import csv

    with open(src, newline="") as f:
        table = list(csv.reader(f))
    col = table[0].index(column)
    for row in table[1:1 + rows]:
        row[col] = change(row[col])
    with open(dst, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(table)


def first_value(value: float):
    def change(cell: str) -> str:
        boxes = json.loads(cell)
        boxes[0][0] = value
        return json.dumps(boxes)
    return change


@pytest.mark.parametrize("column, change, rows, message", [
    # beyond float32: the model (float32) refused it with a bboxpred.Error traceback
    ("bounding_box", first_value(1e39), 1, "tracks.csv:2: column bounding_box holds a value beyond float32"),
    # the list parser recursed once per '[': a RecursionError traceback
    ("bounding_box", lambda cell: "[" * 5000 + "]" * 5000, 1,
     "tracks.csv:2: column bounding_box: lists or expressions nested too deep"),
    ("future_bounding_box", lambda cell: "[" * 5000, 1, "tracks.csv:2: column future_bounding_box: lists or expressions nested"),
    # a fit beyond the loader's 1e12: rc 0 and a file `bboxpred predict` refused
    ("future_bounding_box", first_value(1e300), 1, "tracks.csv: the fit gives a file bboxpred's loader refuses"),
    # residuals whose sum overflows float64: a RuntimeWarning and a RuntimeError traceback
    ("future_bounding_box", first_value(1.7e308), 2, "tracks.csv: the |true - predicted| residuals add up"),
])
def test_hostile_csv_is_one_clean_error(tracks_csv, weights, tmp_path, column, change, rows, message):
    pytest.importorskip("bboxpred")
    path = str(tmp_path / "tracks.csv")
    hostile_csv(tracks_csv, path, column, change, rows)
    out = str(tmp_path / "out.safetensors")
    r = run_tool(weights, path, "-o", out)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("calibrate_uncertainty.py: error: ") and message in r.stderr, r.stderr
    assert len(r.stderr.splitlines()) == 1, r.stderr  # no traceback, no warning
    assert not os.path.exists(out)
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]  # no temporary left


def test_a_row_the_model_refuses_is_named_by_line():
    # residuals() let the module's bboxpred.Error escape as a traceback; the row at
    # fault is found and named by its label (the CSV's file:line)
    bboxpred = pytest.importorskip("bboxpred")

    class Refusing:
        def predict(self, obs):
            if (obs == 7.0).any():
                raise bboxpred.Error("PVLSTM.predict: non-finite box for pedestrian 0, step 0")
            return (obs[:, -1:, :].repeat(2, axis=1),)

    obs = np.zeros((5, 3, 4))
    obs[3, 1, 2] = 7.0
    labels = [f"t.csv:{i + 2}" for i in range(5)]
    with pytest.raises(cu.InputError, match="^t.csv:5: the model refuses this row: PVLSTM.predict"):
        cu.residuals(Refusing(), obs, np.zeros((5, 2, 4)), labels, batch=2)
    np.testing.assert_array_equal(cu.residuals(Refusing(), obs[:3], np.ones((3, 2, 4))), np.ones((3, 2, 4)))
