#!/usr/bin/env python3
"""NumPy port of the public PV-LSTM code's metrics (vita-epfl/bounding-box-prediction):
utils.py's ADE / FDE / AIOU / FIOU, element for element in float64, for 3D boxes
(x, y, z, w, h, d; test_3d) and 2D image boxes (x, y, w, h; test_2d, with its crossing
state and intention figures: argmax states, sklearn's accuracy, binary recall and
precision with zero_division=1, written out), aggregated pooled or as test.py's loop
(--batch-size B: full batches in input order, the mean of the per-batch means). The
reference of bboxpred's C++ and Python metrics (docs/metrics.md).

--csv reads the public CSV layout (the truth `future_bounding_box`, the prediction
`predicted_bounding_box` or a --baseline, `predicted_attribute` against `label` (the
observed labels, as test.py), 2D `predicted_crossing` against `crossing_true` and `label`); --random
makes a reproducible data set (--write-csv writes it in that layout). Prints JSON.
"""
from __future__ import annotations

import argparse
import ast
import csv
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csv as write_rows  # noqa: E402


# ---- utils.py, on numpy arrays: is_3D from the box dimension ------------------------

def is_3d(boxes: np.ndarray) -> bool:
    if boxes.shape[-1] not in (4, 6):
        raise ValueError(f"boxes of {boxes.shape[-1]} values: 6 (3D) or 4 (2D) expected")
    return boxes.shape[-1] == 6


def displacement(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """utils.py's centre distance, its terms summed in its order: x, y (, z)."""
    c = 3 if is_3d(pred) else 2
    return np.sqrt(sum((pred[..., i] - true[..., i]) ** 2 for i in range(c)))


def ADE(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(displacement(pred, true)))


def FDE(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(displacement(pred[:, -1], true[:, -1])))


def iou(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Element-wise axis-aligned IoU of (..., 6) or (..., 4) boxes, utils.py's AIOU body
    (its products in its order)."""
    c = 3 if is_3d(pred) else 2
    lo = np.maximum(pred[..., :c] - pred[..., c:] / 2, true[..., :c] - true[..., c:] / 2)
    hi = np.minimum(pred[..., :c] + pred[..., c:] / 2, true[..., :c] + true[..., c:] / 2)
    inter = np.prod(np.maximum(0.0, hi - lo), axis=-1)  # w * h (* d), left to right
    return inter / (np.prod(pred[..., c:], axis=-1) + np.prod(true[..., c:], axis=-1) - inter)


iou_2d = iou_3d = iou  # the names tests/test_python.py and bench_metrics_numpy.py use


def AIOU(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(iou(pred, true)))


def FIOU(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(iou(pred[:, -1], true[:, -1])))


# ---- test_2d's crossing figures (sklearn's scores written out) ----------------------

def accuracy_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    return float(np.average(np.asarray(y_true) == np.asarray(y_pred)))


def _binary_counts(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[int, int, int]:
    """(tp, fp, fn) with positive label 1."""
    t, p = np.asarray(y_true) == 1, np.asarray(y_pred) == 1
    return int(np.sum(t & p)), int(np.sum(~t & p)), int(np.sum(t & ~p))


def recall_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """sklearn's recall_score(average='binary', zero_division=1)."""
    tp, _, fn = _binary_counts(y_true, y_pred)
    return 1.0 if tp + fn == 0 else tp / (tp + fn)


def precision_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """sklearn's precision_score(average='binary', zero_division=1)."""
    tp, fp, _ = _binary_counts(y_true, y_pred)
    return 1.0 if tp + fp == 0 else tp / (tp + fp)


def crossing_lists(pred_crossing: np.ndarray, crossing_true: np.ndarray, label: np.ndarray):
    """One batch's contribution to test_2d's lists: (state_preds, state_targets,
    intent_preds, intent_targets). pred_crossing (n, T, 2), crossing_true (n, T) 0/1,
    label (n,) 0/1."""
    state_preds = np.argmax(pred_crossing.reshape(-1, 2), axis=1)
    state_targets = crossing_true.reshape(-1)
    intent_preds = np.argmax(pred_crossing, axis=2)[:, -1]
    return state_preds, state_targets, intent_preds, label.reshape(-1)


def crossing_scores(state_preds, state_targets, intent_preds, intent_targets) -> dict:
    tp, fp, fn = _binary_counts(state_targets, state_preds)
    return {"state_accuracy": accuracy_score(state_targets, state_preds),
            "state_recall": recall_score(state_targets, state_preds),
            "state_precision": precision_score(state_targets, state_preds),
            "intention_accuracy": accuracy_score(intent_targets, intent_preds),
            "state_counts": {"tp": tp, "fp": fp, "fn": fn, "tn": int(len(state_targets)) - tp - fp - fn}}


def attribute_hits(pred_attr: np.ndarray, target: np.ndarray) -> np.ndarray:
    """[n, T] attribute argmax matches (the first on ties)."""
    return np.argmax(pred_attr, axis=-1) == np.argmax(target, axis=-1)


def metrics(pred, true, pred_attr=None, target=None) -> dict:
    out = {"ade": ADE(pred, true), "fde": FDE(pred, true), "aiou": AIOU(pred, true), "fiou": FIOU(pred, true)}
    if pred_attr is not None and target is not None:
        hits = attribute_hits(pred_attr, target)
        out.update(accuracy=float(np.mean(hits[:, -1])), accuracy_all_steps=float(np.mean(hits)))
    return out


def batch_mean(pred, true, batch_size: int, pred_attr=None, target=None, crossing=None) -> dict:
    """test.py's loop: sum of per-batch floats over full batches / number of batches.
    crossing: (pred_crossing, crossing_true, label) of the 2D task, scored over the lists
    extended batch after batch (test_2d)."""
    n = pred.shape[0]
    counter = 0
    totals: dict[str, float] = {}
    lists: list[list[np.ndarray]] = [[], [], [], []]
    for start in range(0, n - batch_size + 1, batch_size):  # drop_last=True
        sl = slice(start, start + batch_size)
        m = metrics(pred[sl], true[sl],
                    None if pred_attr is None else pred_attr[sl], None if target is None else target[sl])
        counter += 1
        for k, v in m.items():
            totals[k] = totals.get(k, 0.0) + v
        if crossing is not None:
            for acc, part in zip(lists, crossing_lists(*(c[sl] for c in crossing))):
                acc.append(part)
    out = {k: v / counter for k, v in totals.items()}
    if crossing is not None and counter:
        out.update(crossing_scores(*(np.concatenate(x) for x in lists)))
    out.update(count=counter * batch_size, dropped=n - counter * batch_size, batches=counter)
    return out


def pooled(pred, true, pred_attr=None, target=None, crossing=None) -> dict:
    out = metrics(pred, true, pred_attr, target)
    centre = 3 if is_3d(pred) else 2
    out["count"] = int(pred.shape[0])
    out["per_step"] = {"displacement": np.mean(displacement(pred, true), axis=0).tolist(),
                       "iou": np.mean(iou(pred, true), axis=0).tolist()}
    if pred_attr is not None and target is not None:
        out["per_step"]["accuracy"] = np.mean(attribute_hits(pred_attr, target), axis=0).tolist()
    if crossing is not None:
        state_preds, state_targets, intent_preds, intent_targets = crossing_lists(*crossing)
        out.update(crossing_scores(state_preds, state_targets, intent_preds, intent_targets))
        out["per_step"]["state_accuracy"] = np.mean(
            (state_preds == state_targets).reshape(-1, pred.shape[1]), axis=0).tolist()
        out["intention_counts"] = {f"label{a}_pred{b}": int(np.sum((intent_targets == a) & (intent_preds == b)))
                                   for a in (0, 1) for b in (0, 1)}
    out["size_error"] = np.mean(np.abs(pred[..., centre:] - true[..., centre:]), axis=(0, 1)).tolist()
    return out


# ---- baselines (bboxpred's include/bboxpred/baselines.hpp defaults) -------------------

def zero_velocity(obs: np.ndarray, horizon: int) -> np.ndarray:
    return np.repeat(obs[:, -1:, :], horizon, axis=1)


def constant_velocity(obs: np.ndarray, horizon: int, window: int = 1) -> np.ndarray:
    c = 3 if is_3d(obs) else 2  # the centre's coordinates
    last = obs[:, -1, :]
    v = (last[:, :c] - obs[:, -1 - window, :c]) / window
    steps = np.arange(1, horizon + 1, dtype=np.float64)
    pred = np.repeat(last[:, None, :], horizon, axis=1)
    pred[:, :, :c] = last[:, None, :c] + steps[None, :, None] * v[:, None, :]
    return pred


# ---- data -----------------------------------------------------------------------------

def read_csv(path: str) -> dict[str, list]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no data rows")
    cols: dict[str, list] = {}
    for name in rows[0]:
        if name in ("bounding_box", "future_bounding_box", "predicted_bounding_box", "label",
                    "predicted_attribute", "crossing_true", "predicted_crossing"):
            cols[name] = [ast.literal_eval(r[name]) for r in rows]
    return cols


def random_data(rng: np.random.Generator, n: int, horizon: int, observe: int) -> dict[str, np.ndarray]:
    """Walking pedestrians in a camera frame, noisy predictions, random attributes."""
    total = observe + horizon
    p0 = np.stack([rng.uniform(-10, 10, n), rng.uniform(-1, 2, n), rng.uniform(5, 40, n),
                   rng.uniform(0.4, 0.9, n), rng.uniform(1.4, 1.9, n), rng.uniform(0.3, 0.8, n)], axis=1)
    vel = np.zeros((n, 6))
    vel[:, 0] = rng.normal(0, 0.15, n)
    vel[:, 2] = rng.normal(0, 0.15, n)
    t = np.arange(total, dtype=np.float64)
    boxes = p0[:, None, :] + t[None, :, None] * vel[:, None, :]
    boxes[:, :, :3] += np.cumsum(rng.normal(0, 0.03, (n, total, 3)), axis=1)
    boxes[:, :, 3:] *= rng.uniform(0.95, 1.05, (n, total, 3))
    boxes = np.round(boxes, 4)
    obs, true = boxes[:, :observe], boxes[:, observe:]
    noise = rng.normal(0, 0.1, (n, horizon, 3)) * np.sqrt(np.arange(1, horizon + 1))[None, :, None]
    pred = true.copy()
    pred[:, :, :3] += noise
    pred[:, :, 3:] *= rng.uniform(0.8, 1.2, (n, horizon, 3))
    pred = np.round(pred, 4)
    label = np.eye(3)[rng.integers(0, 3, (n, observe))]
    future_label = np.eye(3)[rng.integers(0, 3, (n, horizon))]
    attr = np.round(rng.dirichlet([1.0, 1.0, 1.0], (n, horizon)), 4)
    return {"bounding_box": obs, "future_bounding_box": true, "predicted_bounding_box": pred,
            "label": label, "future_label": future_label, "predicted_attribute": attr}


def random_data_2d(rng: np.random.Generator, n: int, horizon: int, observe: int) -> dict[str, np.ndarray]:
    """JAAD-like data: pedestrians' image boxes (x, y, w, h) in pixels of 1920 x 1080
    frames, noisy predictions, per-step crossing states (a crossing stretch starting in
    the future for some tracks, none during observation, as the public dataset class
    keeps), label = 1 if any future step crosses, predicted (not crossing, crossing)
    probabilities with some exact ties."""
    total = observe + horizon
    w = rng.uniform(20, 120, n)
    p0 = np.stack([rng.uniform(100, 1820, n), rng.uniform(450, 750, n), w, w * rng.uniform(2.0, 3.0, n)], axis=1)
    vel = np.zeros((n, 4))
    vel[:, 0] = rng.normal(0, 4, n)
    vel[:, 1] = rng.normal(0, 0.5, n)
    vel[:, 2:] = p0[:, 2:] * rng.normal(0, 0.004, (n, 1))
    t = np.arange(total, dtype=np.float64)
    boxes = p0[:, None, :] + t[None, :, None] * vel[:, None, :]
    boxes[:, :, :2] += np.cumsum(rng.normal(0, 1.0, (n, total, 2)), axis=1)
    boxes = np.round(boxes, 2)
    obs, true = boxes[:, :observe], boxes[:, observe:]
    pred = true.copy()
    pred[:, :, :2] += rng.normal(0, 4, (n, horizon, 2)) * np.sqrt(np.arange(1, horizon + 1))[None, :, None]
    pred[:, :, 2:] *= rng.uniform(0.85, 1.15, (n, horizon, 2))
    pred = np.round(pred, 2)
    crossing = np.zeros((n, horizon))
    crosses = rng.random(n) < 0.45
    start = rng.integers(0, horizon, n)
    length = rng.integers(1, horizon + 1, n)
    steps = np.arange(horizon)[None, :]
    crossing[(steps >= start[:, None]) & (steps < (start + length)[:, None]) & crosses[:, None]] = 1.0
    label = (crossing.max(axis=1) == 1.0).astype(np.float64)
    # Probability of crossing: informative but wrong at times, exact ties at 5 % of steps.
    p1 = np.clip(0.25 + 0.5 * crossing + rng.normal(0, 0.3, (n, horizon)), 0, 1)
    p1 = np.round(p1, 4)
    p1[rng.random((n, horizon)) < 0.05] = 0.5
    pred_crossing = np.stack([np.round(1 - p1, 4), p1], axis=-1)
    return {"bounding_box": obs, "future_bounding_box": true,
            "crossing_obs": np.zeros((n, observe)), "crossing_true": crossing, "label": label,
            "predicted_bounding_box": pred, "predicted_crossing": pred_crossing}


def write_csv(path: str, data: dict[str, np.ndarray]) -> None:
    """The public layout: pandas-style str() of nested lists in quoted cells."""
    def cell(k: str, a: np.ndarray) -> str:
        if k in ("label", "future_label"):
            return str([[int(v) for v in r] for r in a.astype(int).tolist()])
        return str([[float(v) for v in r] for r in a.tolist()])

    write_rows(path, ["ID"] + list(data),
              ([str(i)] + [cell(k, data[k][i]) for k in data] for i in range(data["bounding_box"].shape[0])))


def write_csv_2d(path: str, data: dict[str, np.ndarray]) -> None:
    """The public JAAD dataset class's CSV (pandas to_csv of str() cells, its column
    order), with `predicted_bounding_box` and `predicted_crossing` appended."""
    n, observe = data["bounding_box"].shape[:2]
    names = ["ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename", "crossing_obs",
             "crossing_true", "label", "predicted_bounding_box", "predicted_crossing"]

    def row(i: int) -> list[str]:
        made = {"ID": str(float(1 + i // 3)), "scenefolderpath": str([f"video_{1 + i // 7:04d}"] * observe),
                "filename": str([f"{10 * i + k:05d}.png" for k in range(observe)]),
                "label": str(float(data["label"][i]))}  # the cells that are not str(data[k][i].tolist())
        return [made[k] if k in made else str(data[k][i].tolist()) for k in names]

    write_rows(path, names, (row(i) for i in range(n)))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="public-layout CSV with future_bounding_box and predictions")
    src.add_argument("--random", nargs=2, type=int, metavar=("N", "T"), help="N random tracks of T future steps")
    ap.add_argument("--observe", type=int, default=4, help="observed steps of --random data")
    ap.add_argument("--box-dim", type=int, choices=[6, 4], default=6,
                    help="--random data: 6 (3D boxes, attributes) or 4 (JAAD-like 2D boxes, crossing)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write-csv", help="write the --random data to this CSV")
    ap.add_argument("--baseline", choices=["zero-velocity", "constant-velocity"])
    ap.add_argument("--window", type=int, default=1, help="constant-velocity window")
    ap.add_argument("--horizon", type=int, help="use the first N future steps")
    ap.add_argument("--batch-size", type=int, action="append", default=[],
                    help="also report test.py's batch-mean aggregation with this batch size")
    args = ap.parse_args(argv)
    if any(b < 1 for b in args.batch_size):
        ap.error(f"--batch-size must be at least 1, got {min(args.batch_size)}")

    if args.random:
        n, horizon = args.random
        make = random_data if args.box_dim == 6 else random_data_2d
        data = make(np.random.default_rng(args.seed), n, horizon, args.observe)
        if args.write_csv:
            os.makedirs(os.path.dirname(os.path.abspath(args.write_csv)), exist_ok=True)
            (write_csv if args.box_dim == 6 else write_csv_2d)(args.write_csv, data)
    else:
        data = {k: np.array(v, dtype=np.float64) for k, v in read_csv(args.csv).items()}

    horizon = args.horizon or data["future_bounding_box"].shape[1]
    true = data["future_bounding_box"][:, :horizon]
    if args.baseline == "zero-velocity":
        pred = zero_velocity(data["bounding_box"], horizon)
    elif args.baseline == "constant-velocity":
        pred = constant_velocity(data["bounding_box"], horizon, args.window)
    else:
        pred = data["predicted_bounding_box"][:, :horizon]
    pred_attr = target = crossing = None
    two_d = not is_3d(true)
    if two_d and "predicted_crossing" in data and args.baseline is None:
        crossing = (data["predicted_crossing"][:, :horizon], data["crossing_true"][:, :horizon], data["label"])
    elif "predicted_attribute" in data and "label" in data and args.baseline is None and not two_d:
        if data["label"].shape[1] < horizon:  # the public loader would raise IndexError
            raise SystemExit(f"label has {data['label'].shape[1]} entries per row, fewer than the "
                             f"horizon {horizon}")
        pred_attr = data["predicted_attribute"][:, :horizon]
        target = data["label"][:, :horizon]  # the public loader: label[i], i < T_pred

    out = {"horizon": horizon, "box_dim": int(true.shape[-1]), "pooled": pooled(pred, true, pred_attr, target, crossing),
           "batch_mean": {str(b): batch_mean(pred, true, b, pred_attr, target, crossing) for b in args.batch_size}}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
