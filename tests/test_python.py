"""pytest suite of the Python module bboxpred (python/): the metrics against the committed
NumPy reference (tools/metrics_ref.py), the IoUs against single pairs, the accumulator,
action accuracy, the baselines, the model against the fixtures' PyTorch self-tests and
PyTorch itself, threads, the GIL, and bad input.

Run from the repository root with the module importable (PYTHONPATH=<build>/python, or
installed):  /usr/bin/python3 -m pytest -q tests/test_python.py
"""
from __future__ import annotations

import glob
import json
import os
import sys
import threading
import time
import warnings

import numpy as np
import pytest

import bboxpred

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIXTURES = os.path.join(ROOT, "tests", "fixtures")
sys.path.insert(0, os.path.join(ROOT, "tools"))
import metrics_ref  # noqa: E402



def _has_self_test(path: str) -> bool:
    with open(path, "rb") as f:
        n = int.from_bytes(f.read(8), "little")
        return "selftest" in json.loads(f.read(n)).get("__metadata__", {})


# The fixtures with a self-test (a plain save_file twin has none).
WEIGHTS = sorted(p for p in glob.glob(os.path.join(FIXTURES, "*.safetensors")) if _has_self_test(p))
ATTR_FIXTURE = os.path.join(FIXTURES, "h96_o4p4_attr_last.safetensors")
LONG_FIXTURE = os.path.join(FIXTURES, "h100_o15p60_last.safetensors")


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.fixture(scope="module")
def csv_data() -> dict[str, np.ndarray]:
    cols = metrics_ref.read_csv(os.path.join(FIXTURES, "metrics_ref_data.csv"))
    return {k: np.array(v, dtype=np.float64) for k, v in cols.items()}


@pytest.fixture(scope="module")
def expected() -> dict:
    with open(os.path.join(FIXTURES, "metrics_ref_expected.json")) as f:
        return json.load(f)


@pytest.fixture(scope="module")
def big() -> dict[str, np.ndarray]:
    return metrics_ref.random_data(np.random.default_rng(5), 1037, 12, 8)


# ---- metrics ------------------------------------------------------------------------

KEYS = ("ade", "fde", "aiou", "fiou")


def test_metrics_match_committed_reference(csv_data, expected):
    h = expected["horizon"]
    pred, true = csv_data["predicted_bounding_box"][:, :h], csv_data["future_bounding_box"][:, :h]
    attrs = dict(pred_attributes=csv_data["predicted_attribute"][:, :h], true_attributes=csv_data["label"][:, :h])
    got = bboxpred.metrics(pred, true, per_step=True, **attrs)
    ref = expected["pooled"]
    for k in KEYS + ("accuracy", "accuracy_all_steps"):
        assert rel(got[k], ref[k]) <= 1e-12, k
    assert got["count"] == ref["count"]
    for k in ("displacement", "iou", "accuracy"):
        np.testing.assert_allclose(got["per_step"][k], ref["per_step"][k], rtol=1e-12)
    np.testing.assert_allclose(got["size_error"], ref["size_error"], rtol=1e-12)
    for b, ref in expected["batch_mean"].items():
        got = bboxpred.metrics(pred, true, batch_mean=int(b), **attrs)
        for k in KEYS + ("accuracy", "accuracy_all_steps"):
            assert rel(got[k], ref[k]) <= 1e-12, (b, k)
        assert (got["count"], got["dropped"], got["batch_mean"]) == (ref["count"], ref["dropped"], int(b))


def test_metrics_match_reference_functions(big):
    pred, true = big["predicted_bounding_box"], big["future_bounding_box"]
    ref = metrics_ref.pooled(pred, true)
    got = bboxpred.metrics(pred, true, per_step=True)
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 1e-12, k
    np.testing.assert_allclose(got["per_step"]["iou"], ref["per_step"]["iou"], rtol=1e-12)
    ref = metrics_ref.batch_mean(pred, true, 100)
    got = bboxpred.metrics(pred, true, batch_mean=100)
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 1e-12, k
    assert (got["count"], got["dropped"]) == (1000, 37)


def test_metrics_float32(big):
    pred, true = big["predicted_bounding_box"].astype(np.float32), big["future_bounding_box"].astype(np.float32)
    ref = metrics_ref.pooled(pred.astype(np.float64), true.astype(np.float64))
    got = bboxpred.metrics(pred, true)
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 1e-5, k
    # Mixed dtypes compute in float64: the float32 values are exact in it.
    mixed = bboxpred.metrics(pred, true.astype(np.float64))
    for k in KEYS:
        assert rel(mixed[k], ref[k]) <= 1e-12, k
    # Integers are converted to float64.
    ints = bboxpred.metrics(np.round(pred * 10).astype(np.int32), np.round(true * 10).astype(np.int64))
    assert ints["count"] == pred.shape[0]


def test_metrics_non_contiguous(big):
    pred, true = big["predicted_bounding_box"], big["future_bounding_box"]
    base = bboxpred.metrics(np.ascontiguousarray(pred[::3]), np.ascontiguousarray(true[::3]))
    assert bboxpred.metrics(pred[::3], true[::3]) == base
    fortran = bboxpred.metrics(np.asfortranarray(pred), np.asfortranarray(true))
    assert fortran == bboxpred.metrics(pred, true)
    # A [6, T, N] array seen through a transpose.
    pt, tt = np.ascontiguousarray(pred.transpose(2, 1, 0)), np.ascontiguousarray(true.transpose(2, 1, 0))
    assert bboxpred.metrics(pt.transpose(2, 1, 0), tt.transpose(2, 1, 0)) == bboxpred.metrics(pred, true)
    assert bboxpred.metrics(pred.tolist(), true.tolist())["ade"] == bboxpred.metrics(pred, true)["ade"]


# ---- 2D metrics (test.py's test_2d) ------------------------------------------------

CROSSING_KEYS = ("state_accuracy", "state_recall", "state_precision", "intention_accuracy")


@pytest.fixture(scope="module")
def csv_2d() -> dict[str, np.ndarray]:
    cols = metrics_ref.read_csv(os.path.join(FIXTURES, "metrics_ref_2d_data.csv"))
    return {k: np.array(v, dtype=np.float64) for k, v in cols.items()}


@pytest.fixture(scope="module")
def expected_2d() -> dict:
    with open(os.path.join(FIXTURES, "metrics_ref_2d_expected.json")) as f:
        return json.load(f)


@pytest.fixture(scope="module")
def big_2d() -> dict[str, np.ndarray]:
    return metrics_ref.random_data_2d(np.random.default_rng(6), 1037, 16, 16)


def crossing_args(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return dict(crossing=d["predicted_crossing"], crossing_true=d["crossing_true"], label=d["label"])


def check_crossing(got: dict, ref: dict) -> None:
    for k in CROSSING_KEYS:  # ratios of the same integer counts: exact
        assert got[k] == ref[k], k
    c = ref["state_counts"]
    np.testing.assert_array_equal(got["state_confusion"], [[c["tn"], c["fp"]], [c["fn"], c["tp"]]])
    assert got["crossing_count"] == got["count"]


def test_metrics_2d_match_committed_reference(csv_2d, expected_2d):
    assert expected_2d["box_dim"] == 4
    pred, true = csv_2d["predicted_bounding_box"], csv_2d["future_bounding_box"]
    got = bboxpred.metrics(pred, true, per_step=True, **crossing_args(csv_2d))
    ref = expected_2d["pooled"]
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 1e-12, k
    assert (got["count"], got["box_dim"], got["horizon"]) == (ref["count"], 4, expected_2d["horizon"])
    check_crossing(got, ref)
    ic = ref["intention_counts"]
    np.testing.assert_array_equal(got["intention_confusion"], [[ic["label0_pred0"], ic["label0_pred1"]],
                                                               [ic["label1_pred0"], ic["label1_pred1"]]])
    for k in ("displacement", "iou"):
        np.testing.assert_allclose(got["per_step"][k], ref["per_step"][k], rtol=1e-12)
    np.testing.assert_array_equal(got["per_step"]["state_accuracy"], ref["per_step"]["state_accuracy"])
    assert len(got["size_error"]) == 2 and got["per_step"]["size_error"].shape == (expected_2d["horizon"], 2)
    np.testing.assert_allclose(got["size_error"], ref["size_error"], rtol=1e-12)
    empty = 0
    for b, ref in expected_2d["batch_mean"].items():
        if ref["batches"] == 0:
            with pytest.raises(bboxpred.Error, match="no complete batch"):
                bboxpred.metrics(pred, true, batch_mean=int(b), **crossing_args(csv_2d))
            empty += 1
            continue
        got = bboxpred.metrics(pred, true, batch_mean=int(b), **crossing_args(csv_2d))
        for k in KEYS:
            assert rel(got[k], ref[k]) <= 1e-12, (b, k)
        check_crossing(got, ref)
        assert (got["count"], got["dropped"], got["batch_mean"]) == (ref["count"], ref["dropped"], int(b))
    assert empty == 1


@pytest.mark.parametrize("batch_mean", [None, 100, 64])
def test_metrics_2d_match_reference_functions(big_2d, batch_mean):
    pred, true = big_2d["predicted_bounding_box"], big_2d["future_bounding_box"]
    cross = (big_2d["predicted_crossing"], big_2d["crossing_true"], big_2d["label"])
    ref = metrics_ref.pooled(pred, true, crossing=cross) if batch_mean is None else \
        metrics_ref.batch_mean(pred, true, batch_mean, crossing=cross)
    got = bboxpred.metrics(pred, true, batch_mean, **crossing_args(big_2d))
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 1e-12, k
    check_crossing(got, ref)
    assert got["count"] == ref["count"]
    # The box metrics alone are the same without the crossing data.
    alone = bboxpred.metrics(pred, true, batch_mean)
    assert alone["ade"] == got["ade"] and "state_accuracy" not in alone


def test_metrics_2d_float32_and_input_forms(big_2d):
    pred, true = big_2d["predicted_bounding_box"], big_2d["future_bounding_box"]
    ref = metrics_ref.pooled(pred, true, crossing=(big_2d["predicted_crossing"], big_2d["crossing_true"],
                                                   big_2d["label"]))
    c32 = dict(crossing_args(big_2d), crossing=big_2d["predicted_crossing"].astype(np.float32))
    got = bboxpred.metrics(pred.astype(np.float32), true.astype(np.float32), **c32)
    for k in KEYS:
        assert rel(got[k], ref[k]) <= 2e-5, k
    check_crossing(got, ref)  # 4-decimal probabilities keep their order in float32
    # One-hot targets (the public loader's target_c), bool and int states and labels.
    onehot = np.stack([1 - big_2d["crossing_true"], big_2d["crossing_true"]], axis=-1)
    base = bboxpred.metrics(pred, true, **crossing_args(big_2d))
    for states, labels in [(onehot, big_2d["label"]), (big_2d["crossing_true"].astype(bool), big_2d["label"] == 1),
                           (big_2d["crossing_true"].astype(np.int64), big_2d["label"].astype(np.int8))]:
        other = bboxpred.metrics(pred, true, crossing=big_2d["predicted_crossing"], crossing_true=states, label=labels)
        for k in KEYS + CROSSING_KEYS:
            assert other[k] == base[k], k
    # Non-contiguous views give the same numbers.
    view = bboxpred.metrics(pred[::2], true[::2], crossing=big_2d["predicted_crossing"][::2],
                            crossing_true=onehot[::2], label=big_2d["label"][::2])
    copy = bboxpred.metrics(np.ascontiguousarray(pred[::2]), np.ascontiguousarray(true[::2]),
                            crossing=np.ascontiguousarray(big_2d["predicted_crossing"][::2]),
                            crossing_true=np.ascontiguousarray(big_2d["crossing_true"][::2]),
                            label=np.ascontiguousarray(big_2d["label"][::2]))
    assert view.keys() == copy.keys()
    for k in copy:
        assert np.array_equal(view[k], copy[k]), k


def test_metrics_2d_zero_division_and_ties():
    boxes = np.tile([100.0, 200.0, 20.0, 50.0], (2, 2, 1))  # 2 tracks x 2 steps

    def run(p1, states, labels):
        p1 = np.asarray(p1, dtype=np.float64).reshape(2, 2)
        return bboxpred.metrics(boxes, boxes, crossing=np.stack([1 - p1, p1], axis=-1),
                                crossing_true=np.asarray(states).reshape(2, 2), label=np.asarray(labels))

    m = run([0.1, 0.2, 0.3, 0.4], [0, 0, 0, 0], [0, 0])  # nothing positive anywhere
    assert (m["state_recall"], m["state_precision"], m["state_accuracy"]) == (1.0, 1.0, 1.0)
    m = run([0.9, 0.2, 0.3, 0.4], [0, 0, 0, 0], [0, 0])  # no positive target
    assert (m["state_recall"], m["state_precision"], m["state_accuracy"]) == (1.0, 0.0, 0.75)
    m = run([0.1, 0.2, 0.5, 0.4], [0, 1, 1, 0], [1, 1])  # no positive prediction (0.5: a tie -> 0)
    assert (m["state_recall"], m["state_precision"], m["intention_accuracy"]) == (0.0, 1.0, 0.0)
    m = run([0.1, 0.7, 0.6, 0.4], [0, 1, 1, 0], [1, 0])
    assert (m["state_recall"], m["state_precision"], m["state_accuracy"], m["intention_accuracy"]) == (1, 1, 1, 1)
    assert m["aiou"] == 1.0 and m["ade"] == 0.0


@pytest.mark.parametrize("batch_mean", [None, 100])
def test_accumulator_2d_chunks_merge_and_dimension(big_2d, batch_mean):
    pred, true = big_2d["predicted_bounding_box"], big_2d["future_bounding_box"]
    cr, st, lb = big_2d["predicted_crossing"], big_2d["crossing_true"], big_2d["label"]
    one = bboxpred.metrics(pred, true, batch_mean, **crossing_args(big_2d))
    acc = bboxpred.MetricsAccumulator(batch_mean=batch_mean)
    assert acc.box_dim is None
    for s in range(0, len(pred), 37):
        acc.add(pred[s:s + 37], true[s:s + 37], crossing=cr[s:s + 37], crossing_true=st[s:s + 37], label=lb[s:s + 37])
    assert acc.box_dim == 4 and acc.samples == len(pred)
    streamed = acc.result()
    for k in KEYS + CROSSING_KEYS + ("count", "dropped", "crossing_count"):
        assert rel(streamed[k], one[k]) <= 1e-15 if isinstance(one[k], float) else streamed[k] == one[k], k
    # Two workers with explicit sample indices, merged into a third in either order.
    cut = 450
    for order in ((0, 1), (1, 0)):
        parts = [bboxpred.MetricsAccumulator(16, batch_mean) for _ in range(2)]
        parts[1].add(pred[cut:], true[cut:], first_sample=cut, crossing=cr[cut:], crossing_true=st[cut:],
                     label=lb[cut:])
        parts[0].add(pred[:cut], true[:cut], crossing=cr[:cut], crossing_true=st[:cut], label=lb[:cut])
        merged = bboxpred.MetricsAccumulator(batch_mean=batch_mean)
        for i in order:
            merged.merge(parts[i])
        got = merged.result()
        for k in KEYS + CROSSING_KEYS:
            assert rel(got[k], one[k]) <= 1e-13, (order, k)
        np.testing.assert_array_equal(got["state_confusion"], one["state_confusion"])
    # One box dimension per accumulator.
    with pytest.raises(bboxpred.Error, match=r"dimension 6 \(3D boxes x, y, z, w, h, d\) in an accumulator of "
                                             r"dimension 4"):
        acc.add(np.ones((2, 16, 6)), np.ones((2, 16, 6)))
    assert acc.samples == len(pred)
    three = bboxpred.MetricsAccumulator(batch_mean=batch_mean, box_dim=6)
    assert three.box_dim == 6
    with pytest.raises(bboxpred.Error, match="dimension 4"):
        three.add(pred[:3], true[:3])
    three.add(np.ones((3, 16, 6)), np.ones((3, 16, 6)), first_sample=5000)
    with pytest.raises(bboxpred.Error, match="box dimensions differ"):
        three.merge(acc)
    with pytest.raises(bboxpred.Error, match="box_dim = 5"):
        bboxpred.MetricsAccumulator(box_dim=5)


def test_metrics_2d_bad_input(csv_2d):
    pred, true = csv_2d["predicted_bounding_box"][:4], csv_2d["future_bounding_box"][:4]
    cr, st, lb = csv_2d["predicted_crossing"][:4], csv_2d["crossing_true"][:4].copy(), csv_2d["label"][:4]
    with pytest.raises(bboxpred.Error, match=r"pred has boxes of 4 values but true of 6"):
        bboxpred.metrics(pred, np.ones((4, 6, 6)))
    with pytest.raises(bboxpred.Error, match=r"\[N, T, 6\] .* or \[N, T, 4\]"):
        bboxpred.metrics(np.ones((4, 6, 5)), np.ones((4, 6, 5)))
    with pytest.raises(bboxpred.Error, match="give all three"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=st)
    with pytest.raises(bboxpred.Error, match="are the 3D attribute task.s, but the boxes are 2D"):
        bboxpred.metrics(pred, true, pred_attributes=np.ones((4, 6, 3)), true_attributes=np.ones((4, 6, 3)),
                         crossing=cr, crossing_true=st, label=lb)
    with pytest.raises(bboxpred.Error, match=r"crossing: expected \[N, T, 2\]"):
        bboxpred.metrics(pred, true, crossing=cr[:, :5], crossing_true=st, label=lb)
    with pytest.raises(bboxpred.Error, match=r"crossing_true: expected \[N, T\]"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=st[:, :5], label=lb)
    with pytest.raises(bboxpred.Error, match=r"label: expected \[N\]"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=st, label=lb[:, None])
    bad = st.copy()
    bad[2, 3] = 0.5
    with pytest.raises(bboxpred.Error, match=r"crossing target 0.5 at track 2, step 3 \(0-based\)"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=bad, label=lb)
    bad[2, 3] = 1 + 2 ** -40  # not rounded to 1 on the way, even with float32 boxes
    with pytest.raises(bboxpred.Error, match="crossing target 1.0000000000009"):
        bboxpred.metrics(pred.astype(np.float32), true.astype(np.float32), crossing=cr.astype(np.float32),
                         crossing_true=bad, label=lb)
    with pytest.raises(bboxpred.Error, match=r"intention label 2 of track 1"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=st, label=np.array([0, 2, 0, 1]))
    nan = cr.copy()
    nan[1, 0, 1] = np.nan
    with pytest.raises(bboxpred.Error, match=r"non-finite predicted crossing probability at track 1, step 0"):
        bboxpred.metrics(pred, true, crossing=nan, crossing_true=st, label=lb)
    onehot = np.stack([1 - st, st], axis=-1)
    onehot[3, 1] = (0.5, 0.5)
    with pytest.raises(bboxpred.Error, match=r"one-hot pair \(0.5, 0.5\) at track 3, step 1"):
        bboxpred.metrics(pred, true, crossing=cr, crossing_true=onehot, label=lb)
    with pytest.raises(TypeError):
        bboxpred.metrics(pred, true, crossing=cr.astype(bool), crossing_true=st, label=lb)
    box = pred.copy()
    box[0, 5, 1] = np.inf
    with pytest.raises(bboxpred.Error, match=r"predicted box of track 0, step 5"):
        bboxpred.metrics(box, true)


FIXTURE_2D = os.path.join(FIXTURES, "h96_o16p16_2d_feedback_ht2_f16_used.safetensors")


def test_model_2d_matches_its_self_test_and_feeds_the_metrics():
    for dtype, tol in (("float64", 1e-9), ("float32", None)):
        model = bboxpred.PVLSTM.load(FIXTURE_2D, dtype=dtype)
        cfg = model.config
        assert (cfg["task"], cfg["box_dim"], cfg["crossing"], cfg["attribute"]) == ("2D_bounding_box-intention", 4, True, False)
        assert cfg["decoder"] == "feedback" and cfg["hardtanh_limit"] == 2.0 and cfg["image_size"] == (1920.0, 1080.0)
        st = model.self_test
        boxes, crossing = model.predict(st["observed"])
        assert boxes.shape == st["predicted"].shape and boxes.shape[2] == 4
        assert crossing.shape == st["crossing"].shape and crossing.shape[2] == 2
        bound = tol * max(1.0, np.abs(st["predicted"]).max()) if tol else 2 * st["f32_error"]
        assert np.abs(boxes - st["predicted"]).max() <= bound
        np.testing.assert_allclose(crossing.sum(axis=2), 1.0, rtol=0, atol=1e-6)
        # A 3D track is refused by name, not misread.
        with pytest.raises(bboxpred.Error, match=r"obs \(2D_bounding_box-intention\): expected an array \[N, T, 4\]"):
            model.predict(np.zeros((2, 16, 6)))
    # Overrides: a 640 x 360 image clamps every centre into it.
    small = bboxpred.PVLSTM.load(FIXTURE_2D, dtype="float64", image_size=(640, 360), verify_self_test=False)
    b, _ = small.predict(st["observed"])
    assert b[..., 0].max() <= 640 and b[..., 1].max() <= 360 and st["predicted"][..., 0].max() > 640
    with pytest.raises(bboxpred.Error, match="hardtanh limit"):
        bboxpred.PVLSTM.load(FIXTURE_2D, hardtanh_limit=0.0)
    with pytest.raises(bboxpred.Error, match="belong to the 2D task"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, hardtanh_limit=5.0)
    # The predictions go straight into the 2D metrics.
    states = np.zeros(crossing.shape[:2])
    states[0] = 1
    m = bboxpred.metrics(boxes, st["predicted"].astype(boxes.dtype), crossing=crossing, crossing_true=states,
                         label=states[:, -1])
    assert m["box_dim"] == 4 and m["ade"] < 1e-3 and 0 <= m["intention_accuracy"] <= 1


def test_baselines_2d():
    obs = np.zeros((2, 3, 4))
    obs[:, :, 0] = [[10, 20, 30], [1900, 1910, 1915]]
    obs[:, :, 1] = 500
    obs[:, :, 2:] = [40, 100]
    cv = bboxpred.constant_velocity(obs, 4)
    assert cv.shape == (2, 4, 4)
    np.testing.assert_array_equal(cv[0, :, 0], [40, 50, 60, 70])
    np.testing.assert_array_equal(cv[:, :, 2:], np.broadcast_to([40, 100], (2, 4, 2)))
    assert cv[1, -1, 0] == 1935 and bboxpred.constant_velocity(obs, 4, clamp=True)[1, -1, 0] == 1920
    zv = bboxpred.zero_velocity(obs, 2)
    np.testing.assert_array_equal(zv, np.repeat(obs[:, -1:], 2, axis=1))
    with pytest.raises(bboxpred.Error, match=r"expected an array \[N, T, 6 or 4\]"):
        bboxpred.zero_velocity(np.zeros((2, 3, 5)), 2)


def test_iou2d_equals_reference():
    rng = np.random.default_rng(12)
    a, b = random_boxes(rng, (300,), 4) * 100, random_boxes(rng, (300,), 4) * 100
    got = bboxpred.iou2d(a, b)
    np.testing.assert_allclose(got, metrics_ref.iou_2d(a, b), rtol=1e-12, atol=1e-15)
    assert (got > 0).sum() > 100
    np.testing.assert_allclose(bboxpred.iou2d(a[:, None], b[None, :5]), metrics_ref.iou_2d(a[:, None], b[None, :5]),
                               rtol=1e-12, atol=1e-15)
    assert bboxpred.iou2d([0.0, 0.0, 2.0, 2.0], [1.0, 0.0, 2.0, 2.0]) == pytest.approx(1 / 3, rel=1e-15)
    a[0, 2] = 0.0
    assert bboxpred.iou2d(a[0], b[0]) == 0.0  # the reference divides 0 by a positive or gives NaN


# ---- IoUs ---------------------------------------------------------------------------

def random_boxes(rng: np.random.Generator, shape: tuple[int, ...], dim: int) -> np.ndarray:
    half = dim // 2 if dim != 7 else 3
    centre = rng.uniform(-1, 1, shape + (half,))
    size = rng.uniform(0.3, 1.5, shape + (half,))
    parts = [centre, size] + ([rng.uniform(-np.pi, np.pi, shape + (1,))] if dim == 7 else [])
    return np.concatenate(parts, axis=-1)


@pytest.mark.parametrize("name,dim", [("iou3d", 6), ("iou2d", 4), ("oriented_iou3d", 7)])
def test_iou_broadcasting_equals_single_pairs(name, dim):
    f = getattr(bboxpred, name)
    rng = np.random.default_rng(dim)
    a, b = random_boxes(rng, (5, 1, 3), dim), random_boxes(rng, (4, 1), dim)
    got = f(a, b)
    assert got.shape == (5, 4, 3) and got.dtype == np.float64
    for i, j, k in np.ndindex(5, 4, 3):
        single = f(a[i, 0, k], b[j, 0])
        assert isinstance(single, float)
        assert got[i, j, k] == single
    assert f(a[0, 0, 0], b).shape == (4, 1)
    assert f(a.astype(np.float32), b.astype(np.float32)).dtype == np.float32
    np.testing.assert_allclose(f(b, a), got, rtol=0, atol=1e-12)  # symmetric (oriented: to rounding)
    assert f(np.zeros((0, dim)), b[0, 0]).shape == (0,)


def test_iou3d_equals_reference():
    rng = np.random.default_rng(1)
    a, b = random_boxes(rng, (200,), 6), random_boxes(rng, (200,), 6)
    np.testing.assert_allclose(bboxpred.iou3d(a, b), metrics_ref.iou_3d(a, b), rtol=1e-12, atol=1e-15)
    # Degenerate boxes give 0 (the reference gives a negative value or NaN).
    a[0, 3] = -1
    assert bboxpred.iou3d(a[0], b[0]) == 0.0


def test_oriented_iou3d_cases():
    rows = np.genfromtxt(os.path.join(FIXTURES, "oriented_iou_cases.csv"), delimiter=",", names=True,
                         dtype=None, encoding="utf-8")
    for axis in (0, 1, 2):
        sel = rows[rows["vertical_axis"] == axis]
        if len(sel) == 0:
            continue
        a = np.stack([sel[k] for k in ("ax", "ay", "az", "aw", "ah", "ad", "ayaw")], axis=-1)
        b = np.stack([sel[k] for k in ("bx", "by", "bz", "bw", "bh", "bd", "byaw")], axis=-1)
        np.testing.assert_allclose(bboxpred.oriented_iou3d(a, b, vertical_axis=axis), sel["iou"], atol=1e-6)
    # yaw 0 is the axis-aligned IoU.
    rng = np.random.default_rng(3)
    a, b = random_boxes(rng, (50,), 6), random_boxes(rng, (50,), 6)
    z = np.zeros((50, 1))
    np.testing.assert_allclose(bboxpred.oriented_iou3d(np.hstack([a, z]), np.hstack([b, z])),
                               bboxpred.iou3d(a, b), atol=1e-12)


# ---- accumulator and action accuracy ----------------------------------------------

@pytest.mark.parametrize("batch_mean", [None, 100])
def test_accumulator_chunks_and_merge(big, batch_mean):
    pred, true = big["predicted_bounding_box"], big["future_bounding_box"]
    pa, ta = big["predicted_attribute"], big["future_label"]
    one = bboxpred.metrics(pred, true, batch_mean, True, pred_attributes=pa, true_attributes=ta)
    acc = bboxpred.MetricsAccumulator(batch_mean=batch_mean)
    for s in range(0, len(pred), 37):
        acc.add(pred[s:s + 37], true[s:s + 37], pa[s:s + 37], ta[s:s + 37])
    assert acc.samples == len(pred) and acc.horizon == 12
    streamed = acc.result(per_step=True)
    assert streamed["ade"] == one["ade"] and streamed["aiou"] == one["aiou"]
    for k in KEYS + ("accuracy", "count", "dropped"):
        assert rel(streamed[k], one[k]) <= 1e-15 if isinstance(one[k], float) else streamed[k] == one[k]
    np.testing.assert_array_equal(streamed["confusion_all_steps"], one["confusion_all_steps"])
    # Two workers with explicit sample indices, merged in either order.
    cut = 450
    first, second = bboxpred.MetricsAccumulator(12, batch_mean), bboxpred.MetricsAccumulator(12, batch_mean)
    second.add(pred[cut:], true[cut:], pa[cut:], ta[cut:], first_sample=cut)
    first.add(pred[:cut], true[:cut], pa[:cut], ta[:cut])
    second.merge(first)
    merged = second.result()
    for k in KEYS + ("accuracy",):
        assert rel(merged[k], one[k]) <= 1e-15, k
    with pytest.raises(bboxpred.Error, match="itself"):
        second.merge(second)


@pytest.mark.parametrize("batch_mean", [None, 100])
def test_accumulator_pickles(big_2d, batch_mean):
    import pickle
    pred, true = big_2d["predicted_bounding_box"], big_2d["future_bounding_box"]
    cr, st, lb = big_2d["predicted_crossing"], big_2d["crossing_true"], big_2d["label"]
    one = bboxpred.metrics(pred, true, batch_mean, **crossing_args(big_2d))
    # Shards pickled (as a worker returns them), unpickled and merged in reverse order.
    shards = []
    for s in range(0, len(pred), 170):
        a = bboxpred.MetricsAccumulator(batch_mean=batch_mean, crossing_threshold=0.5)
        e = s + 170
        a.add(pred[s:e], true[s:e], first_sample=s, crossing=cr[s:e], crossing_true=st[s:e], label=lb[s:e])
        shards.append(pickle.dumps(a))
    merged = bboxpred.MetricsAccumulator(batch_mean=batch_mean)
    for b in reversed(shards):
        merged.merge(pickle.loads(b))
    got = merged.result()
    for k in KEYS + CROSSING_KEYS + ("intention_auc", "intention_f1"):
        assert rel(got[k], one[k]) <= 1e-12, k
    assert got["count"] == one["count"] and got["dropped"] == one["dropped"]
    # A copy is the same accumulator, by every protocol: the same result, bit for bit.
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        assert pickle.loads(pickle.dumps(merged, protocol)).result() .keys() == got.keys()
    copy = pickle.loads(pickle.dumps(merged, 0))
    again = copy.result()
    assert again.keys() == got.keys() and all(np.array_equal(again[k], got[k]) for k in got)
    assert (copy.horizon, copy.box_dim, copy.samples, copy.dtype) == (16, 4, len(pred), "float64")
    empty = pickle.loads(pickle.dumps(bboxpred.MetricsAccumulator(dtype="float32", batch_mean=7, box_dim=6)))
    assert (empty.dtype, empty.box_dim, empty.horizon, empty.samples) == ("float32", 6, None, 0)
    with pytest.raises(bboxpred.Error, match="batch of 7"):
        empty.add(np.ones((3, 2, 6)), np.ones((3, 2, 6)))
        empty.result()


@pytest.mark.parametrize("state", [(2,), (1, "float64", None, None, 0.5, b"junk"), (1, "float64", "x", None, 0.5, None),
                                   (1, "float64", None, None, 0.5, "text"), (1, "float64", None, 5, 0.5, None),
                                   (1, "float64", None, None, 1.5, None), ()])
def test_accumulator_hostile_pickles(state):
    # Each a bboxpred.Error or a TypeError of the module, never a crash.
    acc = bboxpred.MetricsAccumulator.__new__(bboxpred.MetricsAccumulator)
    with pytest.raises((bboxpred.Error, TypeError)):
        acc.__setstate__(state)
    good = bboxpred.MetricsAccumulator(batch_mean=3)
    good.add(np.ones((4, 2, 6)), np.ones((4, 2, 6)))
    pickle_state = good.__getstate__()
    for cut in range(0, len(pickle_state[5]), 7):  # every truncation of the bytes is refused
        bad = bboxpred.MetricsAccumulator.__new__(bboxpred.MetricsAccumulator)
        with pytest.raises(bboxpred.Error, match="pickled state"):
            bad.__setstate__(pickle_state[:5] + (pickle_state[5][:cut],))


def test_accumulator_shared_by_threads(big):
    pred, true = big["predicted_bounding_box"], big["future_bounding_box"]
    one = bboxpred.metrics(pred, true, batch_mean=100)
    acc = bboxpred.MetricsAccumulator(batch_mean=100)

    def work(part: int) -> None:  # interleaved batches with their sample indices
        for s in range(part * 50, len(pred), 100):
            acc.add(pred[s:s + 50], true[s:s + 50], first_sample=s)
            assert acc.samples >= 50 and acc.horizon == 12

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    got = acc.result()
    assert acc.samples == len(pred) and got["count"] == one["count"]
    for k in KEYS:
        assert rel(got[k], one[k]) <= 1e-15, k


def test_accumulator_errors():
    acc = bboxpred.MetricsAccumulator(batch_mean=100)
    with pytest.raises(bboxpred.Error, match="nothing was added"):
        acc.result()
    boxes = np.ones((10, 3, 6))
    acc.add(boxes, boxes)
    with pytest.raises(bboxpred.Error, match="make no complete batch of 100"):
        acc.result()
    with pytest.raises(bboxpred.Error, match="horizon is 3"):
        acc.add(np.ones((1, 4, 6)), np.ones((1, 4, 6)))
    f32 = bboxpred.MetricsAccumulator(dtype=np.float32)
    f32.add(boxes, boxes)
    assert f32.dtype == "float32" and f32.result()["aiou"] == 1.0
    with pytest.raises(bboxpred.Error, match="dtypes differ"):
        f32.merge(bboxpred.MetricsAccumulator())
    with pytest.raises(TypeError):
        bboxpred.MetricsAccumulator(dtype=np.int32)


def test_action_accuracy_counts():
    rng = np.random.default_rng(7)
    probs = rng.dirichlet([1, 1, 1], (300, 5))
    labels = rng.integers(0, 3, (300, 5))
    got = bboxpred.action_accuracy(probs, labels)
    pred = probs.argmax(-1)
    assert got["accuracy"] == np.mean(pred[:, -1] == labels[:, -1])
    assert got["accuracy_all_steps"] == pytest.approx(np.mean(pred == labels), rel=1e-15)
    np.testing.assert_allclose(got["per_step"], np.mean(pred == labels, axis=0), rtol=1e-15)
    conf = np.zeros((3, 3), dtype=np.int64)
    np.add.at(conf, (labels[:, -1], pred[:, -1]), 1)
    np.testing.assert_array_equal(got["confusion"], conf)
    conf_all = np.zeros((3, 3), dtype=np.int64)
    np.add.at(conf_all, (labels.ravel(), pred.ravel()), 1)
    np.testing.assert_array_equal(got["confusion_all_steps"], conf_all)
    assert got["count"] == 300
    onehot = bboxpred.action_accuracy(probs, np.eye(3)[labels])
    assert onehot["accuracy"] == got["accuracy"]
    with pytest.raises(bboxpred.Error, match="class 3"):
        bboxpred.action_accuracy(probs, np.full((300, 5), 3))
    with pytest.raises(TypeError):
        bboxpred.action_accuracy(probs, labels.astype(np.float64))
    with pytest.raises(bboxpred.Error, match="expected"):
        bboxpred.action_accuracy(probs, labels[:, :4])


# ---- baselines ----------------------------------------------------------------------

def test_baselines(big):
    obs = big["bounding_box"]
    np.testing.assert_array_equal(bboxpred.zero_velocity(obs, 12), metrics_ref.zero_velocity(obs, 12))
    for w in (1, 3):
        np.testing.assert_allclose(bboxpred.constant_velocity(obs, 12, window=w),
                                   metrics_ref.constant_velocity(obs, 12, w), rtol=1e-15, atol=1e-12)
    assert bboxpred.zero_velocity(obs.astype(np.float32), 4).dtype == np.float32
    far = obs[:2].copy()
    far[:, :, 0] = 150.0
    assert bboxpred.zero_velocity(far, 2, clamp=True)[:, :, 0].max() == 100.0
    with pytest.raises(bboxpred.Error, match="window of 8 velocities needs at least 9"):
        bboxpred.constant_velocity(obs, 3, window=8)
    assert bboxpred.zero_velocity(np.zeros((0, 4, 6)), 3).shape == (0, 3, 6)


# ---- the model ----------------------------------------------------------------------

def test_fixtures_present():
    assert len(WEIGHTS) >= 8


@pytest.mark.parametrize("path", WEIGHTS, ids=os.path.basename)
def test_model_matches_self_test(path):
    double = bboxpred.PVLSTM.load(path, dtype=np.float64)
    st = double.self_test
    assert st is not None and double.config["dtype"] == "float64"
    boxes, attrs = double.predict(st["observed"], st["horizon"])
    scale = max(1.0, np.abs(st["predicted"]).max())
    assert np.abs(boxes - st["predicted"]).max() <= 1e-9 * scale
    # The second output: attribute probabilities (3D), crossing probabilities (2D), or None.
    probs = st["attributes"] if st["attributes"] is not None else st["crossing"]
    f32_probs = st["f32_attr_error"] if st["attributes"] is not None else st["f32_crossing_error"]
    if probs is not None:
        assert np.abs(attrs - probs).max() <= 1e-9
    else:
        assert attrs is None
    single = bboxpred.PVLSTM.load(path)
    boxes32, attrs32 = single.predict(st["observed"].astype(np.float32), st["horizon"])
    assert boxes32.dtype == np.float32
    assert np.abs(boxes32 - st["predicted"]).max() <= 2 * st["f32_error"]
    if probs is not None:
        assert np.abs(attrs32 - probs).max() <= max(2 * f32_probs, 1e-6)
    # float64 input to a float32 model is converted; the library's own check agrees.
    np.testing.assert_array_equal(single.predict(st["observed"], st["horizon"])[0], boxes32)
    assert single.check_self_test()["passed"]


def torch_reference(path: str, obs: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray | None]:
    torch = pytest.importorskip("torch")
    import pvlstm_torch
    import safetensors_io

    tensors, meta = safetensors_io.load_file(path)
    attribute = meta.get("task") == "3D_bounding_box-attribute"
    crossing = meta.get("task") == "2D_bounding_box-intention"
    model = pvlstm_torch.model_from_tensors({k: torch.as_tensor(np.asarray(v, dtype=np.float64))
                                             for k, v in tensors.items()}, attribute=attribute, crossing=crossing)
    if crossing:
        w, h = (float(v) for v in meta.get("image_size", "1920x1080").split("x"))
        boxes, attrs = pvlstm_torch.predict_2d(model, obs, horizon, meta.get("decoder", "feedback"),
                                               meta.get("clamp", "reference") == "reference",
                                               float(meta.get("hardtanh_limit", "100")), (w, h))
        return boxes.numpy(), attrs.numpy()
    boxes, attrs = pvlstm_torch.predict_boxes(model, obs, horizon, meta.get("decoder", "last_velocity"),
                                              attribute, meta.get("clamp", "reference") == "reference",
                                              meta.get("input_frame", "absolute"))
    return boxes.numpy(), None if attrs is None else attrs.numpy()


@pytest.mark.parametrize("path", WEIGHTS, ids=os.path.basename)
def test_model_matches_pytorch(path):
    model = bboxpred.PVLSTM.load(path, dtype="float64")
    cfg = model.config
    rng = np.random.default_rng(11)
    t = np.arange(cfg["observe"])[None, :, None]
    if cfg["box_dim"] == 4:  # image boxes, pixels, some near the frame's edges
        start = np.column_stack([rng.uniform(0, 1920, 7), rng.uniform(0, 1080, 7), rng.uniform(20, 80, 7),
                                 rng.uniform(60, 200, 7)])
        obs = start[:, None, :] + t * np.concatenate([rng.normal(0, 6, (7, 1, 2)), np.zeros((7, 1, 2))], axis=-1)
    else:
        start = np.column_stack([rng.uniform(-5, 5, 7), rng.uniform(0, 2, 7), rng.uniform(5, 30, 7),
                                 rng.uniform(0.4, 0.9, 7), rng.uniform(1.4, 1.9, 7), rng.uniform(0.3, 0.8, 7)])
        obs = start[:, None, :] + t * np.concatenate([rng.normal(0, 0.3, (7, 1, 3)), np.zeros((7, 1, 3))], axis=-1)
    ref_boxes, ref_attrs = torch_reference(path, obs, cfg["horizon"])
    boxes, attrs = model.predict(obs)
    assert np.abs(boxes - ref_boxes).max() <= 1e-9 * max(1.0, np.abs(ref_boxes).max())
    if ref_attrs is not None and (cfg["attribute"] or cfg["crossing"]):
        assert np.abs(attrs - ref_attrs).max() <= 1e-9


def test_model_config_and_options():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE, horizon=7, decoder="feedback", threads=2)
    cfg = m.config
    assert (cfg["hidden_size"], cfg["observe"], cfg["horizon"], cfg["decoder"], cfg["threads"]) == (96, 4, 7, "feedback", 2)
    assert cfg["task"] == "3D_bounding_box-attribute" and cfg["kernel"] == m.kernel
    obs = m.self_test["observed"]
    assert m.predict(obs)[0].shape == (5, 7, 6)
    boxes, attrs = bboxpred.PVLSTM.load(ATTR_FIXTURE, task="3D_bounding_box").predict(obs)
    assert attrs is None and boxes.shape == (5, 4, 6)
    assert bboxpred.PVLSTM.load(ATTR_FIXTURE, bf16=True).config["bf16_weights"]
    with pytest.raises(bboxpred.Error, match=r"bf16=True needs dtype float32 \(BF16 weights are for float models\)"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, bf16=True, dtype=np.float64)


def test_int8_weights():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE, int8=True)
    assert m.config["int8_weights"] and not m.config["bf16_weights"]
    assert isinstance(m.config["int8_products"], bool)
    st = m.self_test
    boxes, attrs = m.predict(st["observed"])
    err = np.abs(boxes - st["predicted"]).max()
    assert 0 < err < 2e-2  # quantized, and within the sanity bound
    assert m.check_self_test()["passed"]
    widened = bboxpred.PVLSTM.load(ATTR_FIXTURE, int8=True, kernel="baseline")
    assert np.abs(widened.predict(st["observed"])[0] - boxes).max() < 1e-4  # the same scheme on every kernel
    with pytest.raises(bboxpred.Error, match=r"int8=True needs dtype float32 \(int8 weights are for float models\)"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, int8=True, dtype=np.float64)
    with pytest.raises(bboxpred.Error, match="exclude each other"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, int8=True, bf16=True)


def test_workspaces():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    obs = np.repeat(m.self_test["observed"], 30, axis=0)
    ref = m.predict(obs)
    ws = m.make_workspace(capacity=4)
    assert (ws.capacity, ws.threads) == (4, 1)
    got = m.predict(obs, workspace=ws)  # chunks of 4
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    other = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    with pytest.raises(bboxpred.Error, match="another model"):
        other.predict(obs, workspace=ws)
    with pytest.raises(TypeError):
        m.predict(obs, workspace="ws")
    with pytest.raises(bboxpred.Error, match="exceeds the limit of 65536"):
        m.make_workspace(capacity=10**6)


def test_two_threads_predict_at_once():
    m = bboxpred.PVLSTM.load(LONG_FIXTURE)
    rng = np.random.default_rng(2)
    inputs = [np.repeat(m.self_test["observed"], 200, axis=0) + rng.normal(0, 0.01, (1000, 15, 6))
              for _ in range(2)]
    expected = [m.predict(x)[0] for x in inputs]
    results: dict[int, list[np.ndarray]] = {0: [], 1: []}

    def work(i: int) -> None:
        ws = m.make_workspace() if i == 1 else None  # one explicit workspace, one from the pool
        for _ in range(3):
            results[i].append(m.predict(inputs[i], workspace=ws)[0])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(2):
        assert len(results[i]) == 3
        for r in results[i]:
            np.testing.assert_array_equal(r, expected[i])


def test_predict_releases_the_gil():
    m = bboxpred.PVLSTM.load(LONG_FIXTURE)
    obs = np.repeat(m.self_test["observed"], 600, axis=0)  # 3000 tracks, 60 steps
    start = time.perf_counter()
    m.predict(obs)
    alone = time.perf_counter() - start
    ticks = 0
    done = threading.Event()

    def run() -> None:
        m.predict(obs)
        done.set()

    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    # Holding the GIL, predict would leave this loop one or two iterations.
    assert alone > 0.05 and ticks >= 10, (alone, ticks)


# ---- bad input ----------------------------------------------------------------------

def test_error_is_value_error_with_the_library_message():
    assert issubclass(bboxpred.Error, ValueError)
    boxes = np.ones((4, 3, 6))
    bad = boxes.copy()
    bad[2, 1, 4] = np.nan
    with pytest.raises(bboxpred.Error) as e:
        bboxpred.metrics(bad, boxes)
    assert str(e.value) == "non-finite value in the predicted box of track 2, step 1 (0-based)"
    with pytest.raises(ValueError):
        bboxpred.metrics(boxes, bad * np.inf)


@pytest.mark.parametrize("bad,kind", [
    (np.ones((4, 3)), bboxpred.Error),                       # not [N, T, 6]
    (np.ones((4, 3, 5)), bboxpred.Error),
    (np.ones((4, 3, 6), dtype=object), TypeError),
    (np.ones((4, 3, 6), dtype=np.complex128), TypeError),
    (np.ones((4, 3, 6), dtype=bool), TypeError),
    (np.full((4, 3, 6), "x"), TypeError),
    ([[[1.0] * 6], [[1.0] * 5]], TypeError),                  # ragged
    (np.ma.masked_array(np.ones((4, 3, 6)), mask=np.eye(6, dtype=bool)[None, :3].repeat(4, 0)), TypeError),
] + ([(np.ones((4, 3, 6), dtype=np.longdouble), TypeError)] if np.dtype(np.longdouble).itemsize > 8 else []))
def test_bad_arrays(bad, kind):
    good = np.ones((4, 3, 6))
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    with pytest.raises(kind):
        bboxpred.metrics(bad, good)
    with pytest.raises(kind):
        bboxpred.zero_velocity(bad, 2)
    with pytest.raises(kind):
        m.predict(bad)
    with pytest.raises(kind):
        bboxpred.iou3d(bad, good)


def test_bad_values_and_sizes():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    boxes = np.ones((4, 3, 6))
    with pytest.raises(bboxpred.Error, match="differ in shape"):
        bboxpred.metrics(boxes, boxes[:3])
    with pytest.raises(bboxpred.Error, match="no tracks"):
        bboxpred.metrics(np.ones((0, 3, 6)), np.ones((0, 3, 6)))
    with pytest.raises(bboxpred.Error, match="must be positive"):
        bboxpred.metrics(np.ones((2, 0, 6)), np.ones((2, 0, 6)))
    with pytest.raises(bboxpred.Error, match="exceeds the limit of 1000"):
        bboxpred.metrics(np.ones((1, 1001, 6)), np.ones((1, 1001, 6)))
    with pytest.raises(bboxpred.Error, match="batch_mean = 0"):
        bboxpred.metrics(boxes, boxes, batch_mean=0)
    with pytest.raises(bboxpred.Error, match="no complete batch"):
        bboxpred.metrics(boxes, boxes, batch_mean=5)
    with pytest.raises(bboxpred.Error, match="give both"):
        bboxpred.metrics(boxes, boxes, pred_attributes=np.ones((4, 3, 3)))
    with pytest.raises(bboxpred.Error, match="non-finite"):
        bboxpred.iou3d(np.full(6, np.inf), np.ones(6))
    with pytest.raises(bboxpred.Error, match="do not broadcast"):
        bboxpred.iou3d(np.ones((2, 6)), np.ones((3, 6)))
    with pytest.raises(bboxpred.Error, match="vertical_axis"):
        bboxpred.oriented_iou3d(np.ones(7), np.ones(7), vertical_axis=3)
    obs = m.self_test["observed"].copy()
    obs[1, 2, 0] = np.nan
    with pytest.raises(bboxpred.Error, match="pedestrian 1, step 2"):
        m.predict(obs)
    with pytest.raises(bboxpred.Error, match="pedestrian 1, step 2"):
        bboxpred.zero_velocity(obs, 3)
    with pytest.raises(bboxpred.Error, match="at least 2 boxes"):
        m.predict(np.ones((3, 1, 6)))
    with pytest.raises(bboxpred.Error, match="horizon"):
        m.predict(m.self_test["observed"], horizon=0)
    with pytest.raises(bboxpred.Error, match="exceeds the limit of 1000"):
        bboxpred.zero_velocity(boxes, 10**6)
    empty = m.predict(np.ones((0, 4, 6)))
    assert empty[0].shape == (0, 4, 6) and empty[1].shape == (0, 4, 3)
    # Huge N through a broadcast view (no memory behind it): refused, never a crash.
    huge = np.broadcast_to(np.ones(6), (10**13, 4, 6))
    with pytest.raises(bboxpred.Error, match="out of memory|over the limit of 1024 MiB on a converted copy"):
        m.predict(huge)
    with pytest.raises(bboxpred.Error, match="out of memory|over the limit of 1024 MiB on a converted copy"):
        bboxpred.metrics(huge, huge)
    with pytest.raises(bboxpred.Error, match="out of memory|too large"):
        bboxpred.iou3d(huge, huge)


def test_bad_load():
    with pytest.raises(bboxpred.Error, match="no_such_file"):
        bboxpred.PVLSTM.load(os.path.join(FIXTURES, "no_such_file.safetensors"))
    with pytest.raises(bboxpred.Error, match="unknown task 'walk'"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, task="walk")
    with pytest.raises(bboxpred.Error, match="unknown task '2D_bounding_box'"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, task="2D_bounding_box")
    with pytest.raises(bboxpred.Error, match="tensors take 6-wide boxes"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, task="2D_bounding_box-intention")
    with pytest.raises(bboxpred.Error, match="unknown decoder"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, decoder="x")
    with pytest.raises(bboxpred.Error, match="unknown kernel"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, kernel="avx9000")
    with pytest.raises(bboxpred.Error, match="1 or 2"):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, threads=3)
    with pytest.raises(TypeError):
        bboxpred.PVLSTM.load(ATTR_FIXTURE, dtype=np.int8)
    with pytest.raises(TypeError):
        bboxpred.PVLSTM.load(42)
    with pytest.raises(bboxpred.Error):
        bboxpred.PVLSTM.load(os.path.join(FIXTURES, "metrics_ref_data.csv"))


# ---- the worked example -------------------------------------------------------------

def test_worked_example_reproduces_test_py(expected):
    import subprocess

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    script = os.path.join(ROOT, "examples", "evaluate_arrays.py")
    data = os.path.join(FIXTURES, "metrics_ref_data.csv")
    done = subprocess.run([sys.executable, script, data], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    ref = expected["batch_mean"]["100"]
    assert (f"ADE {ref['ade']:.6f} m  FDE {ref['fde']:.6f} m  AIOU {ref['aiou']:.6f}  FIOU {ref['fiou']:.6f}"
            in done.stdout)
    done = subprocess.run([sys.executable, script, data, "--weights", ATTR_FIXTURE], capture_output=True,
                          text=True, env=env)
    assert done.returncode == 0 and "ADE" in done.stdout, done.stderr


def test_stubs_and_docstrings_cover_the_api():
    import ast
    import inspect

    stub = os.path.join(os.path.dirname(bboxpred.__file__), "__init__.pyi")
    if not os.path.exists(stub):  # an in-tree run without the copied stub
        stub = os.path.join(ROOT, "python", "bboxpred", "__init__.pyi")
    tree = ast.parse(open(stub).read())
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    names |= {t.target.id for t in tree.body if isinstance(t, ast.AnnAssign) and isinstance(t.target, ast.Name)}
    assert set(bboxpred.__all__) <= names
    for name in bboxpred.__all__:
        obj = getattr(bboxpred, name)
        if callable(obj):
            assert inspect.getdoc(obj), name
    for cls, methods in [(bboxpred.PVLSTM, ["load", "predict", "make_workspace", "check_self_test"]),
                         (bboxpred.MetricsAccumulator, ["add", "merge", "result"])]:
        stub_cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
        stub_methods = {n.name for n in stub_cls.body if isinstance(n, ast.FunctionDef)}
        for m in methods:
            assert m in stub_methods and inspect.getdoc(getattr(cls, m)), (cls.__name__, m)


def test_review_fixes(big):
    """Found by a hostile review: each would pass a wrong result or a wrong file silently."""
    pred, true = big["predicted_bounding_box"], big["future_bounding_box"]
    f = os.path.join(FIXTURES, "h96_o4p4_attr_last.safetensors")
    # A NUL byte would truncate the path to another file.
    with pytest.raises(bboxpred.Error, match="^PVLSTM.load: path: a path with an embedded NUL byte$"):
        bboxpred.PVLSTM.load(f + "\0junk")
    # A workspace keeps its model alive: a new model cannot take over its address.
    a = bboxpred.PVLSTM.load(f)
    ws = a.make_workspace(1)
    del a
    import gc
    gc.collect()
    b = bboxpred.PVLSTM.load(f, decoder="feedback")
    obs = np.asarray(b.self_test["observed"])[:1]
    with pytest.raises(bboxpred.Error, match="another model"):
        b.predict(obs, workspace=ws)
    # Track indices past the largest integer are refused, not wrapped.
    acc = bboxpred.MetricsAccumulator(batch_mean=2)
    with pytest.raises(bboxpred.Error, match="past the largest index"):
        acc.add(pred[:3], true[:3], first_sample=2**63 - 2)
    # The CLI's key name.
    assert "degenerate_truth" in bboxpred.metrics(pred, true)
    # float32 data: the accumulator in float32 equals metrics().
    p32, t32 = pred.astype(np.float32), true.astype(np.float32)
    acc = bboxpred.MetricsAccumulator(dtype=p32.dtype)
    for p, t in zip(np.array_split(p32, 4), np.array_split(t32, 4)):
        acc.add(p, t)
    assert acc.result()["ade"] == bboxpred.metrics(p32, t32)["ade"]


def test_float16_is_widened_exactly():
    rng = np.random.default_rng(5)
    obs = rng.normal(size=(3, 4, 6)).astype(np.float16)
    obs[..., 3:] = np.abs(obs[..., 3:]) + np.float16(0.5)
    wide = obs.astype(np.float64)
    assert np.array_equal(bboxpred.constant_velocity(obs, 3), bboxpred.constant_velocity(wide, 3))
    assert bboxpred.metrics(obs, obs[:, ::-1])["ade"] == bboxpred.metrics(wide, wide[:, ::-1])["ade"]


def test_overflow_from_finite_input_raises_naming_the_pedestrian(tmp_path):
    obs = np.ones((2, 3, 6))
    obs[1, :, 0] = [-1.5e308, 0.0, 1.5e308]                     # finite, moving by 1.5e308 a step
    with pytest.raises(bboxpred.Error, match=r"^constant_velocity: pedestrian 1: the extrapolation overflows"):
        bboxpred.constant_velocity(obs, 2)

    # Finite weights whose velocities (3e38 m per step) overflow float positions.
    raw = open(ATTR_FIXTURE, "rb").read()
    n = int.from_bytes(raw[:8], "little")
    header, data = json.loads(raw[8:8 + n]), raw[8 + n:]
    s, e = header["fc_speed.bias"]["data_offsets"]
    data = data[:s] + np.full(6, 3e38, dtype="<f4").tobytes() + data[e:]
    del header["__metadata__"]["selftest"]
    hb = json.dumps(header).encode()
    hb += b" " * (-len(hb) % 8)
    path = tmp_path / "overflow.safetensors"
    path.write_bytes(len(hb).to_bytes(8, "little") + hb + data)
    m = bboxpred.PVLSTM.load(path)
    obs = np.ones((3, m.config["observe"], 6), dtype=np.float32)
    with pytest.raises(bboxpred.Error, match=r"^PVLSTM.predict: pedestrian 0: the prediction overflows"):
        m.predict(obs)


def test_int8_state_error_emulates_the_int8_path():
    # tools/int8_state_error.py's per-pedestrian variant is the scheme the library runs:
    # its boxes are bboxpred's int8 boxes to float32 rounding, far closer than to float.
    torch = pytest.importorskip("torch")
    import int8_state_error
    import safetensors_io
    m = bboxpred.PVLSTM.load(LONG_FIXTURE)
    q = bboxpred.PVLSTM.load(LONG_FIXTURE, int8=True)
    obs = q.self_test["observed"].astype(np.float64)
    tensors, meta = safetensors_io.load_file(LONG_FIXTURE)
    t = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in tensors.items()}
    horizon = int(meta["predict"])
    frame = meta.get("input_frame", "absolute")
    with torch.inference_mode():
        emulated = int8_state_error.predict(t, torch.from_numpy(obs), horizon, frame,
                                            int8_state_error.grouped(None), True).numpy()
        exact = int8_state_error.predict(t, torch.from_numpy(obs), horizon, frame, None, False).numpy()
    ours, float_boxes = q.predict(obs.astype(np.float32))[0], m.predict(obs.astype(np.float32))[0]
    assert np.abs(exact - float_boxes).max() < 1e-3
    to_float = np.abs(ours - float_boxes).max()
    assert to_float > 1e-3, to_float  # the int8 path really differs from float
    # A state entry near a rounding boundary can round the other way in float32 than in
    # float64 and move a track: bounded, and rare, so that most boxes agree to rounding.
    diff = np.abs(emulated - ours)
    assert diff.max() < to_float / 5, (diff.max(), to_float)
    assert np.median(diff) < np.median(np.abs(ours - float_boxes)) / 20, (np.median(diff), to_float)


def test_float64_beyond_float32_names_the_value(recwarn):
    # A finite float64 beyond float32's range, fed to a float model: named as out of
    # range before numpy's cast would turn it into inf (and warn).
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    obs = np.ones((2, m.config["observe"], 6))
    obs[1, 2, 0] = 1e300
    with pytest.raises(bboxpred.Error, match=r"^obs: value 1.0000000000000001e\+300 for pedestrian 1, step 2 "
                                             r"\(0-based\) is out of range of float32"):
        m.predict(obs)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    obs[1, 2, 0] = 3.5e38  # just beyond float32's largest, 3.4e38
    with pytest.raises(bboxpred.Error, match=r"out of range of float32"):
        m.predict(obs)
    # Within float32, and any value for the double model: no range error (a prediction,
    # or the overflow message of a prediction beyond the scalar's range).
    for model, v in ((m, 3.0e38), (bboxpred.PVLSTM.load(ATTR_FIXTURE, dtype=np.float64), 1e300)):
        obs[1, 2, 0] = v
        try:
            model.predict(obs)
        except bboxpred.Error as e:
            assert "out of range" not in str(e) and "overflows" in str(e)


def test_float32_accumulator_names_a_float64_value_beyond_float32(recwarn):
    # numpy's cast warned, then the value read as a non-finite box.
    acc = bboxpred.MetricsAccumulator(dtype="float32")
    boxes = np.ones((2, 3, 6))
    pred = boxes.copy()
    pred[1, 2, 4] = -1e39
    with pytest.raises(bboxpred.Error, match=r"^pred: value -9\.9+\d*e\+38 for track 1, step 2 \(0-based\), coordinate 4 "
                                             r"is out of range of float32, the accumulator's precision"):
        acc.add(pred, boxes)
    with pytest.raises(bboxpred.Error, match=r"^true: value 9\.9+\d*e\+38 .* out of range of float32"):
        acc.add(boxes, np.abs(pred))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    acc.add(boxes, boxes)  # refused batches left nothing behind
    assert acc.result()["count"] == 2


def test_messages_name_python_functions():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    with pytest.raises(bboxpred.Error) as e:
        m.predict(np.ones((2, 1, 6)))
    assert str(e.value).startswith("PVLSTM.predict: observe = 1")
    with pytest.raises(bboxpred.Error) as e:
        m.predict(np.ones((2, 3, 6)), horizon=10**9)
    assert "::" not in str(e.value) and "exceeds the limit" in str(e.value)
    with pytest.raises(bboxpred.Error) as e:
        bboxpred.constant_velocity(np.ones((2, 2, 6)), 2, window=2)
    assert str(e.value).startswith("constant_velocity: a window of 2")
    with pytest.raises(bboxpred.Error) as e:
        m.make_workspace(0)
    assert "::" not in str(e.value)


def test_observed_length_is_bounded_and_another_than_the_training_warns():
    m = bboxpred.PVLSTM.load(ATTR_FIXTURE)
    with pytest.raises(bboxpred.Error, match=r"^PVLSTM.predict: observed length = 1001 exceeds the limit of 1000$"):
        m.predict(np.ones((1, 1001, 6)))
    trained = m.config["observe"]
    with pytest.warns(UserWarning, match=rf"{trained + 1} observed boxes, but the model was trained on {trained}"):
        m.predict(np.ones((2, trained + 1, 6)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m.predict(np.ones((2, trained, 6)))


def test_class_inputs_of_the_other_task_are_refused():
    b3, b2 = np.ones((2, 3, 6)), np.ones((2, 3, 4))
    probs3 = np.full((2, 3, 3), 1 / 3)
    with pytest.raises(bboxpred.Error, match="are the 3D attribute task's, but the boxes are 2D"):
        bboxpred.metrics(b2, b2, pred_attributes=probs3, true_attributes=probs3)
    with pytest.raises(bboxpred.Error, match="are the 2D task's, but the boxes are 3D"):
        bboxpred.metrics(b3, b3, crossing=np.full((2, 3, 2), 0.5), crossing_true=np.zeros((2, 3)), label=np.zeros(2))


# ---- objects never initialised, paths that are not UTF-8, probabilities ----

_UNINITIALISED = r'''
import sys
import numpy as np
import bboxpred

M, W, A, T = bboxpred.PVLSTM, bboxpred.Workspace, bboxpred.MetricsAccumulator, bboxpred.Tracker
model = M.load(sys.argv[1])
obs = np.asarray(model.self_test["observed"])[:1]
boxes = np.ones((2, 3, 6))


class Sub(A):
    def __new__(cls):
        return A.__new__(cls)

    def __init__(self):  # never calls A.__init__
        pass


cases = {
    "PVLSTM.config": lambda: M.__new__(M).config,
    "PVLSTM.kernel": lambda: M.__new__(M).kernel,
    "PVLSTM.self_test": lambda: M.__new__(M).self_test,
    "PVLSTM.__repr__": lambda: repr(M.__new__(M)),
    "PVLSTM.check_self_test": lambda: M.__new__(M).check_self_test(),
    "PVLSTM.make_workspace": lambda: M.__new__(M).make_workspace(),
    "PVLSTM.predict": lambda: M.__new__(M).predict(obs),
    "PVLSTM.predict(workspace)": lambda: model.predict(obs, workspace=W.__new__(W)),
    "Workspace.capacity": lambda: W.__new__(W).capacity,
    "Workspace.threads": lambda: W.__new__(W).threads,
    "MetricsAccumulator.result": lambda: A.__new__(A).result(),
    "MetricsAccumulator.add": lambda: A.__new__(A).add(boxes, boxes),
    "MetricsAccumulator.merge(self)": lambda: A.__new__(A).merge(A()),
    "MetricsAccumulator.merge(other)": lambda: A().merge(A.__new__(A)),
    "MetricsAccumulator.horizon": lambda: A.__new__(A).horizon,
    "MetricsAccumulator.box_dim": lambda: A.__new__(A).box_dim,
    "MetricsAccumulator.samples": lambda: A.__new__(A).samples,
    "MetricsAccumulator.dtype": lambda: A.__new__(A).dtype,
    "a subclass without __init__": lambda: A.result(Sub.__new__(Sub)),
    "Tracker(model)": lambda: T(M.__new__(M)),
    "Tracker.update": lambda: T.__new__(T).update(0.0, ["a"], np.ones((1, 6))),
    "Tracker.evicted": lambda: T.__new__(T).evicted,
    "Tracker.fps": lambda: T.__new__(T).fps,
    "Tracker.max_gap": lambda: T.__new__(T).max_gap,
    "Tracker.evict_after": lambda: T.__new__(T).evict_after,
    "Tracker.live_tracks": lambda: T.__new__(T).live_tracks,
}
for name, case in cases.items():
    try:
        case()
    except TypeError as e:
        assert "never initialised" in str(e), (name, str(e))
    else:
        raise AssertionError(name + ": no TypeError")
# Objects that were initialised still work after all that.
assert model.predict(obs)[0].shape[0] == 1 and A().samples == 0
print("refused", len(cases))
'''


def test_objects_never_initialised_raise_type_error_instead_of_crashing():
    """X.__new__(X) skips the constructor; every method then read uninitialised memory
    (SIGSEGV, garbage, or pybind11's RuntimeError). Run in a child: a crash fails here."""
    import subprocess

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    done = subprocess.run([sys.executable, "-c", _UNINITIALISED, ATTR_FIXTURE], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0, f"exit {done.returncode}: {done.stderr[-2000:]}"
    assert done.stdout.startswith("refused 26"), done.stdout


def test_paths_that_are_not_utf8_load(tmp_path):
    """The CLI opens a file whose name is not UTF-8; Python takes its name as os.listdir
    gives it (str with surrogate escapes), as bytes, or as an os.PathLike of either."""
    import pathlib
    import shutil

    raw = os.path.join(os.fsencode(tmp_path), b"w\xff\xfe.safetensors")
    try:
        shutil.copyfile(ATTR_FIXTURE, raw)
    except OSError:
        pytest.skip("the file system refuses names that are not UTF-8")
    listed = os.path.join(str(tmp_path), os.listdir(tmp_path)[0])

    class BytesPath:
        def __fspath__(self) -> bytes:
            return raw

    want = bboxpred.PVLSTM.load(ATTR_FIXTURE).predict(np.ones((1, 4, 6)))[0]
    for path in (listed, raw, pathlib.Path(listed), BytesPath()):
        m = bboxpred.PVLSTM.load(path)
        assert m.config["path"] == listed and os.fsencode(m.config["path"]) == raw
        assert listed in repr(m)
        np.testing.assert_array_equal(m.predict(np.ones((1, 4, 6)))[0], want)
    # A missing such file: the library's message, its bytes escaped.
    with pytest.raises(bboxpred.Error, match=r"w\\xff\\xfe\.missing: cannot open"):
        bboxpred.PVLSTM.load(os.path.join(os.fsencode(tmp_path), b"w\xff\xfe.missing"))
    for bad in (42, None, [raw]):
        with pytest.raises(TypeError, match="str, bytes or os.PathLike"):
            bboxpred.PVLSTM.load(bad)
    with pytest.raises(bboxpred.Error, match="^PVLSTM.load: path: a path with an embedded NUL byte$"):
        bboxpred.PVLSTM.load(raw + b"\0junk")


def test_a_path_with_a_nul_byte_is_the_modules_error_naming_the_argument(tmp_path):
    # pybind11's and os.fsencode's conversions pass a NUL byte; it must not become a
    # builtin ValueError (or a path cut short at it).
    f = os.path.join(FIXTURES, "h96_o4p4_attr_last.safetensors")
    for path in (f + "\0x", os.fsencode(f) + b"\0x"):
        with pytest.raises(bboxpred.Error, match="^PVLSTM.load: path: a path with an embedded NUL byte$"):
            bboxpred.PVLSTM.load(path)
    from bboxpred import _core
    tracks = tmp_path / "t.csv"
    tracks.write_text(',bounding_box,future_bounding_box\n0,"[[0, 0, 10, 1, 1, 1], [0, 0, 10, 1, 1, 1]]",'
                      '"[[0, 0, 10, 1, 1, 1]]"\n')
    cases = [(lambda: _core._evaluate_rows(str(tracks) + "\0x", 0, 1, baseline="zero-velocity"), "evaluate: input"),
             (lambda: _core._evaluate_rows(str(tracks), 0, 1, weights=f + "\0x"), "evaluate: weights"),
             (lambda: _core._evaluate_rows(str(tracks), 0, 1, predictions=str(tracks) + "\0x"), "evaluate: predictions"),
             (lambda: _core._count_rows(str(tracks) + "\0x"), "_count_rows: path")]
    for call, what in cases:
        with pytest.raises(bboxpred.Error, match=f"^{what}: a path with an embedded NUL byte$"):
            call()


def test_copies_of_views_are_bounded_before_they_are_made():
    # A broadcast (or strided, or other-dtype) array is copied in full to convert it: a
    # 38 GB copy of a 384-byte view would get the process killed. Refused beforehand, by
    # argument; an array already in the needed form is not copied, whatever its size.
    ok = np.ones((1, 8, 6))
    big = np.broadcast_to(ok[:1], (10**8, 8, 6))
    big4 = np.broadcast_to(np.ones((1, 8, 4)), (10**8, 8, 4))
    flat = np.broadcast_to(np.ones(1), (10**9,))
    states = np.broadcast_to(np.ones((1, 8), dtype=bool), (10**8, 8))
    model = bboxpred.PVLSTM.load(os.path.join(FIXTURES, "h96_o4p4_attr_last.safetensors"))
    acc, modes = bboxpred.MetricsAccumulator(), bboxpred.MultimodalAccumulator(2, 8)
    cases = [
        (lambda: bboxpred.metrics(big, big), "pred"),
        (lambda: acc.add(big, big), "pred"),
        (lambda: bboxpred.metrics(big4, big4, crossing=big4[..., :2], crossing_true=states, label=flat[:10**8]),
         "crossing_true"),
        (lambda: bboxpred.multimodal_metrics(np.broadcast_to(ok[:, None], (10**8, 2, 8, 6)), big), "pred"),
        (lambda: modes.add(np.broadcast_to(ok[:, None], (10**8, 2, 8, 6)), big), "pred"),
        (lambda: bboxpred.binary_metrics(flat, flat), "scores"),
        (lambda: bboxpred.action_accuracy(big[..., :3], big[..., :3]), "labels|probs"),
        (lambda: bboxpred.zero_velocity(big, 3), "obs"),
        (lambda: bboxpred.constant_velocity(big, 3), "obs"),
        (lambda: model.predict(big[:, :4]), "obs"),
        (lambda: bboxpred.iou3d(np.broadcast_to(np.ones(6, np.int64), (10**9, 6)), ok[0, 0]), "iou3d: a"),
    ]
    for call, what in cases:
        with pytest.raises(bboxpred.Error, match=rf"^({what}): an array of shape \([0-9, ]+\) would be copied into .* "
                                                 r"over the limit of 1024 MiB on a converted copy"):
            call()
    assert acc.samples == 0 and modes.count == 0
    # Under the bound, a view is converted as before; a contiguous array is not copied.
    small = np.broadcast_to(ok[:1], (1000, 8, 6))
    assert bboxpred.metrics(small, small)["ade"] == 0.0


def test_probabilities_outside_0_1_are_refused_as_the_cli_does():
    """evaluate refuses a predicted probability of 1.0000001; metrics() took -5, 9 or 42."""
    b2, b3 = np.ones((2, 3, 4)), np.ones((2, 3, 6))
    states, labels = np.zeros((2, 3)), np.zeros(2)
    third = np.full((2, 3, 3), 1 / 3)
    for dtype in (np.float64, np.float32):
        cr = np.full((2, 3, 2), 0.5, dtype)
        cr[1, 2, 1] = dtype(1.0000001)
        with pytest.raises(bboxpred.Error, match=r"^crossing: track 1, step 2 \(0-based\): predicted crossing "
                                                 r"probability 1\.0000001 \(entry 1\) outside \[0, 1\]$"):
            bboxpred.metrics(b2.astype(dtype), b2.astype(dtype), crossing=cr, crossing_true=states, label=labels)
    for v in (-5.0, 9.0):
        with pytest.raises(bboxpred.Error, match=rf"^crossing: track 0, step 0 .* probability {v} \(entry 0\)"):
            bboxpred.metrics(b2, b2, crossing=np.full((2, 3, 2), v), crossing_true=states, label=labels)
    for v in (-7.0, 42.0):
        bad = third.copy()
        bad[0, 1, 2] = v
        with pytest.raises(bboxpred.Error, match=rf"^pred_attributes: track 0, step 1 \(0-based\): predicted "
                                                 rf"attribute probability {v} \(entry 2\) outside \[0, 1\]$"):
            bboxpred.metrics(b3, b3, pred_attributes=bad, true_attributes=third)
        with pytest.raises(bboxpred.Error, match=rf"^true_attributes: track 0, step 1 .* target attribute "
                                                 rf"probability {v}"):
            bboxpred.metrics(b3, b3, pred_attributes=third, true_attributes=bad)
        acc = bboxpred.MetricsAccumulator()
        with pytest.raises(bboxpred.Error, match=r"^pred_attributes: track 0, step 1"):
            acc.add(b3, b3, bad, third)
        assert acc.samples == 0
        with pytest.raises(bboxpred.Error, match=r"^probs: track 0, step 1 .* probability"):
            bboxpred.action_accuracy(bad, np.zeros((2, 3), dtype=np.int64))
    # The bounds themselves are probabilities; a non-finite one keeps the library's message.
    edge = np.zeros((2, 3, 2))
    edge[..., 1] = 1.0
    assert bboxpred.metrics(b2, b2, crossing=edge, crossing_true=states, label=labels)["state_accuracy"] == 0
    edge[0, 0, 0] = np.inf
    with pytest.raises(bboxpred.Error, match="non-finite predicted crossing probability at track 0, step 0"):
        bboxpred.metrics(b2, b2, crossing=edge, crossing_true=states, label=labels)


def test_binary_metrics_match_scikit_learn():
    sklearn_metrics = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(3)
    for n, levels in [(7, 3), (50, 5), (400, 1000), (2000, 11)]:
        scores = rng.integers(0, levels, n) / levels  # ties
        labels = (rng.uniform(size=n) < 0.3).astype(float)
        labels[:2] = [0, 1]
        for threshold in (0.5, 0.2):
            got = bboxpred.binary_metrics(scores, labels, threshold)
            pred = (scores > threshold).astype(int)
            ref = {"auc": sklearn_metrics.roc_auc_score(labels, scores),
                   "average_precision": sklearn_metrics.average_precision_score(labels, scores),
                   "f1": sklearn_metrics.f1_score(labels, pred, zero_division=1),
                   "precision": sklearn_metrics.precision_score(labels, pred, zero_division=1),
                   "recall": sklearn_metrics.recall_score(labels, pred, zero_division=1),
                   "balanced_accuracy": sklearn_metrics.balanced_accuracy_score(labels, pred),
                   "accuracy": sklearn_metrics.accuracy_score(labels, pred)}
            for k, v in ref.items():
                assert rel(got[k], v) <= 1e-9 or abs(got[k] - v) <= 1e-12, (n, threshold, k, got[k], v)
    one_class = bboxpred.binary_metrics([0.2, 0.9], [0, 0])
    assert one_class["auc"] is None and one_class["average_precision"] is None
    with pytest.raises(bboxpred.Error, match="label 1 is 2"):
        bboxpred.binary_metrics([0.2, 0.9], [0, 2])
    with pytest.raises(bboxpred.Error, match="1-D of one length"):
        bboxpred.binary_metrics([0.2, 0.9], [0])


def test_metrics_report_the_intention_as_a_binary_decision():
    sklearn_metrics = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(5)
    n, t = 300, 6
    truth = rng.uniform(100, 1000, (n, t, 4))
    pred = truth + rng.normal(0, 5, (n, t, 4))
    p = rng.uniform(size=(n, t))
    crossing = np.stack([1 - p, p], axis=-1)
    states = (rng.uniform(size=(n, t)) < 0.2).astype(float)
    label = (rng.uniform(size=n) < 0.25).astype(float)
    for threshold in (0.5, 0.3):
        m = bboxpred.metrics(pred, truth, crossing=crossing, crossing_true=states, label=label,
                             crossing_threshold=threshold)
        assert rel(m["intention_auc"], sklearn_metrics.roc_auc_score(label, p[:, -1])) <= 1e-9
        assert rel(m["intention_average_precision"], sklearn_metrics.average_precision_score(label, p[:, -1])) <= 1e-9
        decided = (p[:, -1] > threshold).astype(int)
        assert rel(m["intention_balanced_accuracy"], sklearn_metrics.balanced_accuracy_score(label, decided)) <= 1e-9
        assert rel(m["intention_accuracy"], sklearn_metrics.accuracy_score(label, decided)) <= 1e-9
        assert rel(m["state_accuracy"], np.mean((p > threshold) == (states == 1))) <= 1e-9
    acc = bboxpred.MetricsAccumulator(t, crossing_threshold=0.3)
    acc.add(pred[:100], truth[:100], crossing=crossing[:100], crossing_true=states[:100], label=label[:100])
    acc.add(pred[100:], truth[100:], crossing=crossing[100:], crossing_true=states[100:], label=label[100:])
    assert acc.result()["intention_auc"] == pytest.approx(m["intention_auc"], rel=1e-12)
    with pytest.raises(bboxpred.Error, match="crossing_threshold"):
        bboxpred.metrics(pred, truth, crossing=crossing, crossing_true=states, label=label, crossing_threshold=1.0)


def test_multimodal_metrics_match_the_numpy_port():
    import multimodal_ref
    rng = np.random.default_rng(11)
    for n, modes, t, dim in [(50, 6, 12, 6), (7, 1, 3, 4), (200, 3, 5, 6)]:
        true = rng.normal(0, 3, (n, t, dim))
        pred = true[:, None] + rng.normal(0, 1.5, (n, modes, t, dim))
        pred[:3, -1] = pred[:3, 0]  # tied modes
        probs = rng.dirichlet(np.ones(modes), n)
        probs[:4] = 1.0 / modes     # tied probabilities
        for p, k in [(None, None), (probs, None), (probs, max(1, modes - 1)), (probs * 0.5, 1)]:
            got = bboxpred.multimodal_metrics(pred, true, p, k=k, miss_threshold=2.0, per_step=True)
            ref = multimodal_ref.multimodal_metrics(pred, true, p, k=k, miss_threshold=2.0)
            for key in ("min_ade", "min_fde", "ade_of_min_fde", "miss_rate", "miss_rate_fde"):
                assert rel(got[key], ref[key]) <= 1e-9 or got[key] == ref[key], (n, k, key)
            assert (got["brier_min_fde"] is None) == (ref["brier_min_fde"] is None)
            if ref["brier_min_fde"] is not None:
                assert rel(got["brier_min_fde"], ref["brier_min_fde"]) <= 1e-9
            for curve in ("min_ade", "min_fde"):
                np.testing.assert_allclose(got["per_step"][curve], ref["per_step"][curve], rtol=1e-9)
    pred, true = np.zeros((2, 3, 4, 6)), np.zeros((2, 4, 6))
    with pytest.raises(bboxpred.Error, match="k = 2 < K needs probabilities"):
        bboxpred.multimodal_metrics(pred, true, k=2)
    with pytest.raises(bboxpred.Error, match="k = 4 outside 1 .. K = 3"):
        bboxpred.multimodal_metrics(pred, true, np.full((2, 3), 0.3), k=4)
    with pytest.raises(bboxpred.Error, match="probability outside"):
        bboxpred.multimodal_metrics(pred, true, np.full((2, 3), 1.5))
    bad = pred.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(bboxpred.Error, match="non-finite"):
        bboxpred.multimodal_metrics(bad, true)


# ---- calibrated uncertainty -----------------------------------------------------------

def _with_uncertainty(tmp_path, fixture: str, a: np.ndarray, b: np.ndarray) -> str:
    import shutil
    import weights_metadata  # tools/

    path = str(tmp_path / os.path.basename(fixture))
    shutil.copy(fixture, path)
    value = json.dumps({"version": 1, "model": "affine_speed", "distribution": "laplace",
                        "a": a.tolist(), "b": b.tolist()})
    assert weights_metadata.set_keys(path, {"uncertainty": value})
    return path


@pytest.mark.parametrize("fixture", [ATTR_FIXTURE, os.path.join(FIXTURES, "h21_o16p16_2d_feedback.safetensors")])
def test_predict_with_std(tmp_path, fixture):
    plain = bboxpred.PVLSTM.load(fixture)
    cfg = plain.config
    h, d, t = cfg["horizon"], cfg["box_dim"], max(cfg["observe"], 2)
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0.1, 1, (h, d)), rng.uniform(0, 2, (h, d))
    model = bboxpred.PVLSTM.load(_with_uncertainty(tmp_path, fixture, a, b))
    assert model.config["uncertainty"] == {"distribution": "laplace", "steps": h}
    assert plain.config["uncertainty"] is None
    obs = np.cumsum(rng.uniform(-1, 1, (9, t, d)), axis=1) + (500 if d == 4 else 0)
    obs[..., d // 2:] = np.abs(obs[..., d // 2:]) + 1
    boxes, probs, std = model.predict(obs, with_std=True)
    assert std.shape == (9, h, d) and std.dtype == np.float32
    # The NumPy form of the rule: a + b * |last observed centre displacement|, of the
    # boxes as the float32 model sees them.
    seen = obs.astype(np.float32).astype(np.float64)
    speed = np.linalg.norm(seen[:, -1, :d // 2] - seen[:, -2, :d // 2], axis=1)
    np.testing.assert_allclose(std, a[None] + b[None] * speed[:, None, None], rtol=1e-6)
    np.testing.assert_array_equal(boxes, plain.predict(obs)[0])
    assert len(model.predict(obs)) == 2  # without with_std, the tuple of before
    with pytest.raises(bboxpred.Error, match="no 'uncertainty'"):
        plain.predict(obs, with_std=True)
    with pytest.raises(bboxpred.Error, match="fitted for"):
        model.predict(obs, horizon=h + 1, with_std=True)


def test_tracker_with_std(tmp_path):
    fixture = os.path.join(FIXTURES, "h21_o16p16_2d_feedback.safetensors")
    cfg = bboxpred.PVLSTM.load(fixture).config
    h, t = cfg["horizon"], cfg["observe"]
    a, b = np.full((h, 4), 0.5), np.full((h, 4), 0.25)
    model = bboxpred.PVLSTM.load(_with_uncertainty(tmp_path, fixture, a, b))
    tracker = bboxpred.Tracker(model, fps=30)
    boxes = np.array([[600.0 + 3 * k, 400.0, 50.0, 120.0] for k in range(t)])
    for k in range(t):
        out = tracker.update(k / 30, ["p"], boxes[k:k + 1], with_std=True)
    ids, pred, probs, std, times = out
    assert ids == ["p"] and std.shape == (1, h, 4)
    np.testing.assert_allclose(std, 0.5 + 0.25 * 3.0, rtol=1e-6)
    np.testing.assert_array_equal(std, model.predict(boxes[None], with_std=True)[2])
    bare = bboxpred.Tracker(bboxpred.PVLSTM.load(fixture), fps=30)
    with pytest.raises(bboxpred.Error, match="no 'uncertainty'"):
        bare.update(0.0, ["p"], boxes[:1], with_std=True)


def test_multimodal_accumulator_streams_merges_and_pickles():
    import pickle
    import multimodal_ref  # tools/

    rng = np.random.default_rng(21)
    n, k, t = 300, 4, 6
    true = rng.normal(0, 3, (n, t, 6))
    pred = true[:, None] + rng.normal(0, 1.5, (n, k, t, 6))
    probs = rng.dirichlet(np.ones(k), n)
    one = bboxpred.multimodal_metrics(pred, true, probs, k=3, miss_threshold=2.5, per_step=True)
    ref = multimodal_ref.multimodal_metrics(pred, true, probs, k=3, miss_threshold=2.5)
    assert rel(one["min_ade"], ref["min_ade"]) <= 1e-9
    parts = []
    for s in range(0, n, 70):
        acc = bboxpred.MultimodalAccumulator(k, t, k=3, miss_threshold=2.5)
        acc.add(pred[s:s + 70], true[s:s + 70], probs[s:s + 70])
        parts.append(pickle.dumps(acc, s // 70 % (pickle.HIGHEST_PROTOCOL + 1)))  # every protocol
    merged = bboxpred.MultimodalAccumulator(k, t, k=3, miss_threshold=2.5)
    for b in reversed(parts):
        merged.merge(pickle.loads(b))
    got = merged.result(per_step=True)
    assert merged.count == n == got["count"]
    for key in ("min_ade", "min_fde", "ade_of_min_fde", "miss_rate", "miss_rate_fde", "brier_min_fde"):
        assert rel(got[key], one[key]) <= 1e-12, key
    np.testing.assert_allclose(got["per_step"]["min_fde"], one["per_step"]["min_fde"], rtol=1e-12)
    with pytest.raises(bboxpred.Error, match="differ"):
        merged.merge(bboxpred.MultimodalAccumulator(k, t))
    with pytest.raises(bboxpred.Error, match="itself"):
        merged.merge(merged)
    with pytest.raises(bboxpred.Error, match="needs probabilities to rank"):
        merged.add(pred[:5], true[:5])
    with pytest.raises(bboxpred.Error, match="no tracks"):
        bboxpred.MultimodalAccumulator(k, t).result()
    bad = bboxpred.MultimodalAccumulator.__new__(bboxpred.MultimodalAccumulator)
    with pytest.raises(bboxpred.Error, match="pickled state"):
        bad.__setstate__(merged.__getstate__()[:40])
    with pytest.raises(bboxpred.Error, match="do not average"):
        merged.add(pred[:5, :, :, :4], true[:5, :, :4], probs[:5])
    with pytest.raises(TypeError, match="never initialised"):
        bboxpred.MultimodalAccumulator.__new__(bboxpred.MultimodalAccumulator).result()
