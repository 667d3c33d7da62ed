"""pytest suite of bboxpred.distributed: a dask.distributed LocalCluster of 2 worker
processes evaluates tracks CSVs by row ranges, and the result equals the single-process
one (the same engine, one range) and `bboxpred evaluate --json` (BBOXPRED_CLI) to
1e-12 relative; a worker that dies mid-task is replaced and the result is unchanged;
bad options fail before any task runs.

    PYTHONPATH=<build>/python BBOXPRED_CLI=build/cli/bboxpred \
        /usr/bin/python3 -m pytest -q tests/test_distributed.py
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

distributed = pytest.importorskip("dask.distributed")

import bboxpred  # noqa: E402
import bboxpred.distributed as bd  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIXTURES = os.path.join(ROOT, "tests", "fixtures")
DATA = os.path.join(os.environ.get("BBOXPRED_DATA") or os.path.join(ROOT, "..", "shared", "data"), "ethucy")
CLI = os.environ.get("BBOXPRED_CLI")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def same(a, b, path="") -> None:
    """a equals b, numbers to 1e-12 relative, recursively."""
    if isinstance(b, dict):
        assert isinstance(a, dict) and a.keys() == b.keys(), (path, sorted(set(a) ^ set(b)))
        for k in b:
            same(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(b, float):
        assert abs(a - b) <= 1e-12 * max(abs(b), 1e-300), (path, a, b)
    else:
        assert a == b, (path, a, b)


def tracks_csv(path: str, n: int, observe: int, future: int, dim: int, seed: int) -> None:
    """Walking boxes; 2D ones with crossing_true and label columns (the JAAD layout)."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["ID", "bounding_box", "future_bounding_box"] + (["crossing_true", "label"] if dim == 4 else []))
        for i in range(n):
            start = rng.uniform(200, 900, dim) if dim == 4 else rng.uniform(-5, 5, dim)
            v = rng.normal(0, 3 if dim == 4 else 0.2, dim) * rng.uniform(0.5, 1.5, (observe + future, 1))
            boxes = start + np.cumsum(v, axis=0)
            boxes[:, dim // 2:] = np.abs(boxes[:, dim // 2:]) % 80 + 20 if dim == 4 else np.abs(start[dim // 2:]) + 0.5
            row = [f"p{i}", str(np.round(boxes[:observe], 3).tolist()), str(np.round(boxes[observe:], 3).tolist())]
            if dim == 4:
                cross = int(rng.random() < 0.3)
                row += [str([cross] * future), cross]
            w.writerow(row)


def single(path: str, **options) -> dict:
    return json.loads(bd.report(path, [bd.evaluate_rows(path, 0, -1, **options)], **options))


def cli_json(path: str, *args: str) -> dict:
    r = subprocess.run([CLI, "evaluate", "--input", path, *args, "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


CASES = [
    ("3d", dict(baseline="constant-velocity", window=2), ["--baseline", "constant-velocity", "--window", "2"]),
    ("3d", dict(baseline="zero-velocity", batch_mean=7), ["--baseline", "zero-velocity", "--batch-mean", "7"]),
    ("3d", dict(weights=os.path.join(FIXTURES, "h100_o4p4_feedback_used.safetensors"), double=True, batch_mean=10),
     ["--weights", os.path.join(FIXTURES, "h100_o4p4_feedback_used.safetensors"), "--double", "--batch-mean", "10"]),
    ("2d", dict(weights=os.path.join(FIXTURES, "h21_o16p16_2d_feedback.safetensors"), double=True,
                crossing_threshold=0.4),
     ["--weights", os.path.join(FIXTURES, "h21_o16p16_2d_feedback.safetensors"), "--double",
      "--crossing-threshold", "0.4"]),
]


@pytest.mark.parametrize("kind,options,flags", CASES)
def test_cluster_equals_one_process_and_the_cli(client, tmp_path, kind, options, flags):
    path = str(tmp_path / "tracks.csv")
    tracks_csv(path, 317, 4 if kind == "3d" else 16, 4 if kind == "3d" else 16, 6 if kind == "3d" else 4, seed=3)
    got = bd.evaluate_csv(path, scheduler=client, rows_per_task=29, per_step=True, **options)
    one = json.loads(bd.report(path, [bd.evaluate_rows(path, 0, -1, **options)], per_step=True, **options))
    same(got, one)
    assert got["count"] == (317 if "batch_mean" not in options else 317 // options["batch_mean"] * options["batch_mean"])
    if CLI:
        want = cli_json(path, *flags, "--per-step")
        # The module and the command line may be built for other instruction sets.
        for j in (got, want):
            j.pop("weights_form", None)
        same(got, want)


def test_predictions_file_with_modes_and_std(client, tmp_path):
    path, pred = str(tmp_path / "tracks.csv"), str(tmp_path / "pred.csv")
    tracks_csv(path, 120, 4, 4, 6, seed=5)
    rng = np.random.default_rng(6)
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(pred, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["ID", "predicted_bounding_box", "predicted_std", "predicted_modes", "mode_probabilities"])
        for r in rows:
            true = np.array(json.loads(r["future_bounding_box"]))
            modes = true[None] + rng.normal(0, 0.5, (3, *true.shape))
            modes[..., 3:] = np.abs(modes[..., 3:]) + 0.1
            p = rng.dirichlet(np.ones(3))
            w.writerow([r["ID"], str(modes[0].round(4).tolist()), str((0.2 + rng.random(true.shape)).round(3).tolist()),
                        str(modes.round(4).tolist()), str(p.round(4).tolist())])
    options = dict(predictions=pred, k=2, miss_threshold=1.0, batch_mean=20)
    got = bd.evaluate_csv(path, scheduler=client, rows_per_task=30, **options)
    same(got, single(path, **options))
    assert {"min_ade", "brier_min_fde", "uncertainty"} <= got.keys()
    if CLI:
        same(got, cli_json(path, "--predictions", pred, "--k", "2", "--miss-threshold", "1", "--batch-mean", "20"))


def test_a_worker_that_dies_is_replaced_and_the_result_is_unchanged(client, tmp_path):
    path = str(tmp_path / "tracks.csv")
    tracks_csv(path, 200, 4, 4, 6, seed=9)
    marker = str(tmp_path / "died")
    options = dict(baseline="constant-velocity", batch_mean=25)
    got = json.loads(bd._evaluate(path, None, "constant-velocity", None, client, 2, 50, False, 2, True,
                                  _fault_marker=marker, batch_mean=25))
    assert os.path.exists(marker)  # a worker did die on its first task
    same(got, single(path, **options))


@pytest.mark.skipif(not os.path.isdir(DATA), reason="the ETH/UCY data is not beside the checkout")
def test_a_real_scene(client, tmp_path):
    sys.path.insert(0, os.path.join(ROOT, "tools"))
    out = tmp_path / "samples"
    subprocess.run([sys.executable, os.path.join(ROOT, "tools", "ethucy_to_csv.py"), "--data-dir", DATA,
                    "--out-dir", str(out), "--files", "crowds_zara01.txt"], check=True, capture_output=True)
    path = str(max(out.glob("*.csv"), key=lambda p: p.stat().st_size))  # the largest split
    weights = os.path.join(ROOT, "weights", "pvlstm_ethucy_8x12.safetensors")
    options = dict(weights=weights, double=True, attribute_target="future", batch_mean=100)
    got = bd.evaluate_csv(path, scheduler=client, rows_per_task=500, **options)
    same(got, single(path, **options))
    assert got["count"] > 500 and "uncertainty" in got
    if CLI:
        want = cli_json(path, "--weights", weights, "--double", "--attribute-target", "future", "--batch-mean", "100")
        for j in (got, want):
            j.pop("weights_form", None)
        same(got, want)


def test_bad_options_fail_before_any_task(tmp_path):
    path = str(tmp_path / "tracks.csv")
    tracks_csv(path, 10, 4, 4, 6, seed=1)
    # No cluster is started for these (scheduler=None would start one after the checks).
    with pytest.raises(bboxpred.Error, match="exactly one of"):
        bd.evaluate_csv(path)
    with pytest.raises(bboxpred.Error, match="window applies only"):
        bd.evaluate_csv(path, baseline="zero-velocity", window=3)
    with pytest.raises(bboxpred.Error, match="applies only to weights"):
        bd.evaluate_csv(path, baseline="zero-velocity", double=True)
    with pytest.raises(bboxpred.Error, match="--k applies only to --predictions"):
        bd.evaluate_csv(path, baseline="zero-velocity", k=2)
    with pytest.raises(bboxpred.Error, match="rows_per_task"):
        bd.evaluate_csv(path, baseline="zero-velocity", rows_per_task=0)
    with pytest.raises(TypeError, match="unknown option"):
        bd.evaluate_csv(path, baseline="zero-velocity", colour="red")
    with pytest.raises(bboxpred.Error, match="no data rows|No such file|cannot open"):
        bd.evaluate_csv(str(tmp_path / "missing.csv"), baseline="zero-velocity")
    short = str(tmp_path / "short.csv")
    with open(path, newline="") as f, open(short, "w", newline="") as g:
        w = csv.writer(g, lineterminator="\n")
        w.writerow(["ID", "predicted_bounding_box"])
        for row in list(csv.DictReader(f))[:4]:
            w.writerow([row["ID"], row["future_bounding_box"]])
    with pytest.raises(bboxpred.Error, match="4 data rows, but .* has 10"):
        bd.evaluate_csv(path, predictions=short)
    with pytest.raises(bboxpred.Error, match="not a bboxpred evaluation part"):
        bd.report(path, [b"junk"], baseline="zero-velocity")


def test_module_command_line_prints_evaluate_output(tmp_path):
    path = str(tmp_path / "tracks.csv")
    tracks_csv(path, 90, 4, 4, 6, seed=2)
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "bboxpred.distributed", "--input", path, "--baseline",
                        "constant-velocity", "--workers", "2", "--rows-per-task", "40", "--json", "--batch-mean", "30"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    same(got, single(path, baseline="constant-velocity", batch_mean=30))
    table = subprocess.run([sys.executable, "-m", "bboxpred.distributed", "--input", path, "--baseline",
                            "zero-velocity", "--workers", "1"], capture_output=True, text=True, env=env)
    assert table.returncode == 0 and "zero-velocity" in table.stdout and "ADE" in table.stdout
    if CLI:
        want = subprocess.run([CLI, "evaluate", "--input", path, "--baseline", "zero-velocity"], capture_output=True,
                              text=True).stdout
        assert table.stdout == want
    bad = subprocess.run([sys.executable, "-m", "bboxpred.distributed", "--input", path, "--baseline",
                          "zero-velocity", "--window", "2"], capture_output=True, text=True, env=env)
    assert bad.returncode == 1 and "window applies only" in bad.stderr


def test_data_errors_are_raised_once_and_bad_schedulers_fail(client, tmp_path, monkeypatch):
    path, pred = str(tmp_path / "tracks.csv"), str(tmp_path / "pred.csv")
    tracks_csv(path, 120, 4, 4, 6, seed=4)
    with open(path, newline="") as f, open(pred, "w", newline="") as g:
        w = csv.writer(g, lineterminator="\n")
        w.writerow(["ID", "predicted_bounding_box"])
        for i, row in enumerate(csv.DictReader(f)):
            w.writerow([row["ID"], row["future_bounding_box"].replace("[", "[nan, ", 1) if i == 97 else
                        row["future_bounding_box"]])
    with pytest.raises(bboxpred.Error, match="row 97"):
        bd.evaluate_csv(path, predictions=pred, scheduler=client, rows_per_task=20)
    # Relative paths: the tasks open them wherever they run; the report names them as given.
    monkeypatch.chdir(tmp_path)
    got = bd.evaluate_csv("tracks.csv", baseline="zero-velocity", scheduler=client, rows_per_task=50)
    assert got["input"] == "tracks.csv" and got["count"] == 120
    import time
    start = time.monotonic()
    with pytest.raises(bboxpred.Error, match="scheduler 'tcp://127.0.0.1:1'"):
        bd.evaluate_csv("tracks.csv", baseline="zero-velocity", scheduler="tcp://127.0.0.1:1", timeout=2)
    assert time.monotonic() - start < 30
    with pytest.raises(bboxpred.Error, match="scheduler 'junk://x'"):
        bd.evaluate_csv("tracks.csv", baseline="zero-velocity", scheduler="junk://x", timeout=2)
    with pytest.raises(bboxpred.Error, match="retries"):
        bd.evaluate_csv("tracks.csv", baseline="zero-velocity", scheduler=client, retries="x")
