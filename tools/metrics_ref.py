#!/usr/bin/env python3
"""NumPy port of the public PV-LSTM code's 3D metrics (vita-epfl/bounding-box-prediction,
utils.py ADE / FDE / AIOU / FIOU with is_3D=True, aggregated as test.py does), used to
check bboxpred's C++ metrics (include/bboxpred/metrics.hpp).

Arrays are (N, T, 6): N tracks, T future steps, boxes (x, y, z, w, h, d) in metres.
The formulas are utils.py's, element for element, in float64 (the public code runs them
in float32 on CUDA): no guard for degenerate boxes.

Aggregation:
  pooled          the mean over all tracks (and steps);
  batch-mean B    test.py: tracks in input order cut into batches of B, the last partial
                  batch dropped (DataLoader drop_last=True), each metric averaged per
                  batch, then `total += float(metric(batch))` and `total / counter`.

Usage:
  metrics_ref.py --csv FILE [--baseline zero-velocity|constant-velocity [--window K]]
                 [--horizon N] [--batch-size B ...] [--attribute-target observed|future]
  metrics_ref.py --random N T --observe O --seed S [--write-csv FILE] [--batch-size B ...]

--csv reads the public repository's CSV layout: `future_bounding_box` is the truth,
`predicted_bounding_box` the prediction (or a baseline from `bounding_box`);
`predicted_attribute` with `label` (observed frames, indexed 0 .. T-1, the public
loader's target) or `future_label` gives the attribute accuracy. --random makes a
reproducible data set (written with --write-csv in that layout). The result is printed
as one JSON object.
"""
from __future__ import annotations

import argparse
import ast
import csv
import json
import os
import sys

import numpy as np


# ---- utils.py, is_3D=True, on numpy arrays ------------------------------------------

def ADE(pred: np.ndarray, true: np.ndarray) -> float:
    displacement = np.sqrt((pred[:, :, 0] - true[:, :, 0]) ** 2 + (pred[:, :, 1] - true[:, :, 1]) ** 2
                           + (pred[:, :, 2] - true[:, :, 2]) ** 2)
    return float(np.mean(displacement))


def FDE(pred: np.ndarray, true: np.ndarray) -> float:
    displacement = np.sqrt((pred[:, -1, 0] - true[:, -1, 0]) ** 2 + (pred[:, -1, 1] - true[:, -1, 1]) ** 2
                           + (pred[:, -1, 2] - true[:, -1, 2]) ** 2)
    return float(np.mean(displacement))


def iou_3d(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Element-wise axis-aligned IoU of (..., 6) boxes, utils.py's AIOU body."""
    min_pred = pred[..., :3] - pred[..., 3:] / 2
    max_pred = pred[..., :3] + pred[..., 3:] / 2
    min_true = true[..., :3] - true[..., 3:] / 2
    max_true = true[..., :3] + true[..., 3:] / 2
    min_inter = np.maximum(min_pred, min_true)
    max_inter = np.minimum(max_pred, max_true)
    zeros = np.zeros(min_inter.shape[:-1])
    inter = (np.maximum(zeros, max_inter[..., 0] - min_inter[..., 0])
             * np.maximum(zeros, max_inter[..., 1] - min_inter[..., 1])
             * np.maximum(zeros, max_inter[..., 2] - min_inter[..., 2]))
    pred_a = pred[..., 3] * pred[..., 4] * pred[..., 5]
    true_a = true[..., 3] * true[..., 4] * true[..., 5]
    return inter / (pred_a + true_a - inter)


def AIOU(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(iou_3d(pred, true)))


def FIOU(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(iou_3d(pred[:, -1], true[:, -1])))


# ---- attribute accuracy (argmax, first on ties) ---------------------------------------

def accuracy_final(pred_attr: np.ndarray, target: np.ndarray) -> float:
    return float(np.mean(np.argmax(pred_attr[:, -1], axis=-1) == np.argmax(target[:, -1], axis=-1)))


def accuracy_all(pred_attr: np.ndarray, target: np.ndarray) -> float:
    return float(np.mean(np.argmax(pred_attr, axis=-1) == np.argmax(target, axis=-1)))


def metrics(pred, true, pred_attr=None, target=None) -> dict:
    out = {"ade": ADE(pred, true), "fde": FDE(pred, true), "aiou": AIOU(pred, true), "fiou": FIOU(pred, true)}
    if pred_attr is not None and target is not None:
        out["accuracy"] = accuracy_final(pred_attr, target)
        out["accuracy_all_steps"] = accuracy_all(pred_attr, target)
    return out


def batch_mean(pred, true, batch_size: int, pred_attr=None, target=None) -> dict:
    """test.py's loop: sum of per-batch floats over full batches / number of batches."""
    n = pred.shape[0]
    counter = 0
    totals: dict[str, float] = {}
    for start in range(0, n - batch_size + 1, batch_size):  # drop_last=True
        sl = slice(start, start + batch_size)
        m = metrics(pred[sl], true[sl],
                    None if pred_attr is None else pred_attr[sl], None if target is None else target[sl])
        counter += 1
        for k, v in m.items():
            totals[k] = totals.get(k, 0.0) + v
    out = {k: v / counter for k, v in totals.items()} if counter else {}
    out["count"] = counter * batch_size
    out["dropped"] = n - counter * batch_size
    out["batches"] = counter
    return out


def pooled(pred, true, pred_attr=None, target=None) -> dict:
    out = metrics(pred, true, pred_attr, target)
    disp = np.sqrt(np.sum((pred[..., :3] - true[..., :3]) ** 2, axis=-1))
    out["count"] = int(pred.shape[0])
    out["per_step"] = {"displacement": np.mean(disp, axis=0).tolist(),
                       "iou": np.mean(iou_3d(pred, true), axis=0).tolist()}
    if pred_attr is not None and target is not None:
        out["per_step"]["accuracy"] = np.mean(
            np.argmax(pred_attr, axis=-1) == np.argmax(target, axis=-1), axis=0).tolist()
    out["size_error"] = np.mean(np.abs(pred[..., 3:] - true[..., 3:]), axis=(0, 1)).tolist()
    return out


# ---- baselines (bboxpred's include/bboxpred/baselines.hpp defaults) -------------------

def zero_velocity(obs: np.ndarray, horizon: int) -> np.ndarray:
    return np.repeat(obs[:, -1:, :], horizon, axis=1)


def constant_velocity(obs: np.ndarray, horizon: int, window: int = 1) -> np.ndarray:
    last = obs[:, -1, :]
    v = (last[:, :3] - obs[:, -1 - window, :3]) / window
    steps = np.arange(1, horizon + 1, dtype=np.float64)
    pred = np.repeat(last[:, None, :], horizon, axis=1)
    pred[:, :, :3] = last[:, None, :3] + steps[None, :, None] * v[:, None, :]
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
                    "future_label", "predicted_attribute"):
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


def write_csv(path: str, data: dict[str, np.ndarray]) -> None:
    """The public layout: pandas-style str() of nested lists in quoted cells."""
    n = data["bounding_box"].shape[0]
    names = ["ID"] + list(data)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(names)
        for i in range(n):
            row = [str(i)]
            for k in data:
                a = data[k][i]
                if k in ("label", "future_label"):
                    row.append(str([[int(v) for v in r] for r in a.astype(int).tolist()]))
                else:
                    row.append(str([[float(v) for v in r] for r in a.tolist()]))
            w.writerow(row)
    os.replace(tmp, path)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="public-layout CSV with future_bounding_box and predictions")
    src.add_argument("--random", nargs=2, type=int, metavar=("N", "T"), help="N random tracks of T future steps")
    ap.add_argument("--observe", type=int, default=4, help="observed steps of --random data")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write-csv", help="write the --random data to this CSV")
    ap.add_argument("--baseline", choices=["zero-velocity", "constant-velocity"])
    ap.add_argument("--window", type=int, default=1, help="constant-velocity window")
    ap.add_argument("--horizon", type=int, help="use the first N future steps")
    ap.add_argument("--batch-size", type=int, action="append", default=[],
                    help="also report test.py's batch-mean aggregation with this batch size")
    ap.add_argument("--attribute-target", choices=["observed", "future"], default="observed")
    args = ap.parse_args(argv)

    if args.random:
        n, horizon = args.random
        data = random_data(np.random.default_rng(args.seed), n, horizon, args.observe)
        if args.write_csv:
            write_csv(args.write_csv, data)
    else:
        data = {k: np.array(v, dtype=np.float64) for k, v in read_csv(args.csv).items()}

    true = data["future_bounding_box"]
    horizon = args.horizon or true.shape[1]
    true = true[:, :horizon]
    if args.baseline == "zero-velocity":
        pred = zero_velocity(data["bounding_box"], horizon)
    elif args.baseline == "constant-velocity":
        pred = constant_velocity(data["bounding_box"], horizon, args.window)
    else:
        pred = data["predicted_bounding_box"][:, :horizon]
    pred_attr = target = None
    if "predicted_attribute" in data and args.baseline is None:
        key = "label" if args.attribute_target == "observed" else "future_label"
        if key in data:
            if data[key].shape[1] < horizon:  # the public loader would raise IndexError
                raise SystemExit(f"{key} has {data[key].shape[1]} entries per row, fewer than the "
                                 f"horizon {horizon}")
            pred_attr = data["predicted_attribute"][:, :horizon]
            target = data[key][:, :horizon]  # the public loader: label[i], i < T_pred

    out = {"horizon": horizon, "pooled": pooled(pred, true, pred_attr, target),
           "batch_mean": {str(b): batch_mean(pred, true, b, pred_attr, target) for b in args.batch_size}}
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
