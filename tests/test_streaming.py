"""pytest suite of bboxpred.Tracker: the streaming rule against its NumPy reference
(tools/stream_reference.py), predict() on the rule's windows, gaps, eviction and bad
frames.

Run from the repository root with the module importable (PYTHONPATH=<build>/python):
/usr/bin/python3 -m pytest -q tests/test_streaming.py
"""
from __future__ import annotations

import os
import sys
import threading
import warnings

import numpy as np
import pytest

import bboxpred

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import stream_reference  # noqa: E402

ETHUCY = os.path.join(ROOT, "weights", "pvlstm_ethucy_8x12.safetensors")
JAAD = os.path.join(ROOT, "weights", "pvlstm_jaad_16x16.safetensors")


@pytest.fixture(scope="module")
def ethucy():
    return bboxpred.PVLSTM.load(ETHUCY)


def random_stream(dim: int, fps: float, period: float, jitter: float, drop: float, seed: int, tracks: int = 25,
                  seconds: float = 20.0):
    """Frames (t, ids, boxes [n, dim]) of random walkers seen every `period` s."""
    rng = np.random.default_rng(seed)
    frames: dict[float, list[tuple[str, np.ndarray]]] = {}
    steps = int(seconds / period)
    for k in range(tracks):
        start, length = rng.integers(0, steps // 2), rng.integers(3, steps)
        box = rng.uniform(-5, 5, dim)
        if dim == 4:
            box = np.array([rng.uniform(200, 1700), rng.uniform(300, 800), 40.0, 100.0])
        vel = rng.normal(0, 1, dim) * period * (1.0 if dim == 6 else 20.0)
        vel[3 if dim == 6 else 2:] = 0
        for f in range(start, min(steps, start + length)):
            box = box + vel
            if rng.uniform() < drop:
                continue
            t = round(f * period + (jitter * period * rng.uniform(-1, 1) if f else 0.0), 9)
            frames.setdefault(t, []).append((f"p{k}", box.copy()))
    return [(t, [i for i, _ in v], np.array([b for _, b in v])) for t, v in sorted(frames.items())]


def replay(tracker, frames):
    out = []
    for t, ids, boxes in frames:
        got_ids, got, probs, times = tracker.update(t, ids, boxes)
        out.append((t, got_ids, got, probs, times))
    return out


def reference_windows(frames, fps, observe, max_gap=None):
    by_frame: dict[float, list[tuple[str, np.ndarray]]] = {}
    for t, pid, w in stream_reference.windows(frames, fps, observe, max_gap):
        by_frame.setdefault(t, []).append((pid, w))
    return by_frame


@pytest.mark.parametrize("period,jitter,drop", [(0.4, 0.0, 0.0), (0.4, 0.2, 0.15), (0.13, 0.2, 0.1), (0.05, 0.1, 0.0)])
def test_tracker_follows_the_reference_rule(ethucy, period, jitter, drop):
    frames = random_stream(6, 2.5, period, jitter, drop, seed=int(period * 100))
    ref = reference_windows(frames, 2.5, 8)
    tracker = bboxpred.Tracker(ethucy)
    seen = 0
    for t, ids, boxes, probs, times in replay(tracker, frames):
        want = ref.get(t, [])
        assert ids == [pid for pid, _ in want]
        if not want:
            continue
        seen += len(ids)
        exp, exp_probs = ethucy.predict(np.array([w for _, w in want], dtype=np.float32))
        tol = 1e-5 if jitter == 0 and period == 0.4 else 1e-4
        assert np.abs(boxes - exp).max() <= tol
        assert np.abs(probs - exp_probs).max() <= tol
        np.testing.assert_allclose(times, t + np.arange(1, 13) / 2.5)
    assert seen > 100


def test_regular_input_is_predict_bit_for_bit_2d():
    model = bboxpred.PVLSTM.load(JAAD)
    frames = random_stream(4, 30.0, 1 / 30, 0.0, 0.0, seed=7, seconds=2.0)
    tracker = bboxpred.Tracker(model)
    ref = reference_windows(frames, 30.0, 16)
    seen = 0
    for t, ids, boxes, probs, _ in replay(tracker, frames):
        want = ref.get(t, [])
        assert ids == [pid for pid, _ in want]
        if want:
            exp, exp_probs = model.predict(np.array([w for _, w in want], dtype=np.float32))
            assert np.array_equal(boxes, exp) and np.array_equal(probs, exp_probs)
            seen += len(ids)
    assert seen > 50


def test_gap_cut_and_eviction(ethucy):
    tracker = bboxpred.Tracker(ethucy, max_gap=0.8, evict_after=1.0)
    assert (tracker.fps, tracker.max_gap, tracker.evict_after) == (2.5, 0.8, 1.0)
    box = np.ones((1, 6))
    for k in range(8):
        tracker.update(0.4 * k, [("tuple", 1)], box * k)
    assert tracker.update(3.2, [("tuple", 1)], box * 8)[0] == [("tuple", 1)]
    tracker.update(3.6, [99], box)
    assert tracker.update(4.8, [99], box)[0] == []  # 1.2 s gap: cut
    # ("tuple", 1) unseen for 1.6 s > 1.0 s, and 99 for 1.2 s: evicted, then 99 restarts
    assert sorted(map(str, tracker.evicted)) == ["('tuple', 1)", "99"]
    assert tracker.live_tracks == 1
    assert tracker.update(5.2, [99], box)[0] == []


def test_refused_frames_change_nothing(ethucy):
    a, b = bboxpred.Tracker(ethucy, capacity=2), bboxpred.Tracker(ethucy, capacity=2)
    box = np.arange(12, dtype=np.float64).reshape(2, 6)
    for k in range(9):
        t = 0.4 * k
        bad = box.copy()
        bad[1, 2] = np.nan
        with pytest.raises(bboxpred.Error, match=r"id 'q' at timestamp .*: non-finite box"):
            a.update(t, ["p", "q"], bad)
        with pytest.raises(bboxpred.Error, match="twice in the frame"):
            a.update(t, ["p", "p"], box)
        with pytest.raises(bboxpred.Error, match="beyond the capacity of 2"):
            a.update(t, ["p", "q", "new"], np.vstack([box, box[:1]]))
        with pytest.raises(bboxpred.Error, match=r"boxes has shape \(2, 4\), expected \[2, 6\]"):
            a.update(t, ["p", "q"], box[:, :4])
        with pytest.raises(TypeError, match="sequence of ids"):
            a.update(t, "pq", box)
        ra, rb = a.update(t, ["p", "q"], box + k), b.update(t, ["p", "q"], box + k)
        assert ra[0] == rb[0] and np.array_equal(ra[1], rb[1])
    with pytest.raises(bboxpred.Error, match="before the previous frame's"):
        a.update(0.0, ["p"], box[:1])
    assert a.live_tracks == 2  # "new" was refused, and forgotten


def test_a_float64_box_beyond_float32_is_named_without_a_warning(ethucy):
    # As PVLSTM.predict: refused as out of float32's range before numpy's cast could warn
    # (RuntimeWarning: overflow encountered in cast) and turn it into inf.
    a, b = bboxpred.Tracker(ethucy), bboxpred.Tracker(ethucy)
    box = np.array([[0.0, 0.0, 10.0, 0.6, 1.7, 0.6], [1.0, 0.0, 10.0, 0.6, 1.7, 0.6]])
    a.update(0.0, ["p", "z"], box), b.update(0.0, ["p", "z"], box)
    for value in (1e39, -3.5e38):
        bad = box + 0.1
        bad[1, 3] = value
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a leaked RuntimeWarning fails the test
            with pytest.raises(bboxpred.Error, match=r"^Tracker.update: boxes: value -?[0-9.e+]+ for id 'z' "
                                                     r"\(box 1, coordinate 3\) is out of range of float32"):
                a.update(0.4, ["p", "z"], bad)
    assert a.live_tracks == 2
    ra, rb = a.update(0.4, ["p", "z"], box + 0.1), b.update(0.4, ["p", "z"], box + 0.1)
    assert ra[0] == rb[0] and np.array_equal(ra[1], rb[1])  # the refused frames changed nothing
    # float32's largest is taken; the double model takes 1e39.
    edge = box + 0.2
    edge[1, 3] = float(np.finfo(np.float32).max)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a.update(0.8, ["p", "z"], edge)
    wide = bboxpred.Tracker(bboxpred.PVLSTM.load(ETHUCY, dtype=np.float64))
    far = box.copy()
    far[1, 3] = 1e39
    wide.update(0.0, ["p", "z"], far)
    assert wide.live_tracks == 2


def test_time_base_required_and_checked():
    m = bboxpred.PVLSTM.load(os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_attr_last.safetensors"))
    assert m.config["fps"] is None
    with pytest.raises(bboxpred.Error, match="no 'fps' metadata"):
        bboxpred.Tracker(m)
    with pytest.raises(bboxpred.Error, match="fps = -2"):
        bboxpred.Tracker(m, fps=-2.0)
    with pytest.raises(bboxpred.Error, match="max_gap = 0"):
        bboxpred.Tracker(m, max_gap=0.0, fps=10.0)
    assert bboxpred.Tracker(m, fps=10.0).max_gap == pytest.approx(0.2)


def test_one_tracker_one_thread(ethucy):
    tracker = bboxpred.Tracker(ethucy, capacity=4096, history=512)
    boxes = np.random.default_rng(0).normal(size=(4000, 6))
    ids = list(range(4000))
    errors = []

    def hammer(offset):
        for k in range(5):
            try:
                tracker.update(offset + k, ids, boxes)
            except bboxpred.Error as e:
                errors.append(str(e))

    threads = [threading.Thread(target=hammer, args=(100 * i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # Concurrent calls are refused (or ordered by timestamp), never a race.
    assert all("in use by another thread" in e or "before the previous frame's" in e
               or "already observed" in e for e in errors)


def test_review_fixes(ethucy, tmp_path):
    """Found by a fresh-clone review: each gave a wrong prediction, a foreign exception
    or a leak."""
    # Nanoseconds given as seconds: t - k / fps rounds to t, one observation looked whole.
    tracker = bboxpred.Tracker(ethucy)
    with pytest.raises(bboxpred.Error, match="cannot resolve the model's step"):
        tracker.update(1.7e18, ["a"], np.ones((1, 6)))
    assert tracker.update(1.7e9, ["a"], np.ones((1, 6)))[0] == []  # Unix seconds resolve
    # An unhashable id later in the list: a TypeError naming ids, and nothing interned.
    for k in range(3):
        with pytest.raises(TypeError, match="Tracker.update: ids: unhashable"):
            tracker.update(1.7e9 + 0.4 * (k + 1), [f"x{k}", []], np.ones((2, 6)))
    assert tracker.live_tracks == 1
    # Option names as Python spells them.
    with pytest.raises(bboxpred.Error, match="max_gap = -1"):
        bboxpred.Tracker(ethucy, max_gap=-1.0)
    with pytest.raises(bboxpred.Error, match="fps = 1e-310"):
        bboxpred.Tracker(ethucy, fps=1e-310)
    # A prediction that overflows keeps its frame, and its ids stay known afterwards.
    import safetensors_io
    tensors, meta = safetensors_io.load_file(os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_attr_last.safetensors"))
    tensors["fc_speed.bias"] = np.full_like(tensors["fc_speed.bias"], 3e38)
    meta.pop("selftest", None)
    bad = tmp_path / "overflow.safetensors"
    safetensors_io.save_file(tensors, bad, metadata=meta)
    over = bboxpred.Tracker(bboxpred.PVLSTM.load(str(bad)), fps=2.5)
    box = np.ones((1, 6))
    for k in range(3):
        over.update(0.4 * k, ["a"], box)
    with pytest.raises(bboxpred.Error, match="overflows"):
        over.update(1.2, ["a", "b"], np.ones((2, 6)))
    over.update(1.6, ["c"], box)
    over.update(9.0, ["d"], box)  # evicts a, b and c: each id is still known by name
    assert sorted(over.evicted) == ["a", "b", "c"]
