#!/usr/bin/python3
"""Scores predictions the way the public PV-LSTM test.py does, from NumPy arrays.

test.py averages ADE, FDE, AIOU and FIOU over batches of 100 tracks in loader order and
drops the last partial batch (DataLoader drop_last=True). bboxpred.metrics(...,
batch_mean=100) gives those numbers; this example reads a CSV in the public layout
(`future_bounding_box`, and `predicted_bounding_box` or, with --weights, the PV-LSTM's
prediction from `bounding_box`), prints them, and checks them against
tools/metrics_ref.py, the NumPy transcription of test.py's loop and utils.py's formulas.

  .venv/bin/python examples/evaluate_arrays.py tests/fixtures/metrics_ref_data.csv
      (after the README's venv install; with the CMake build instead:
       PYTHONPATH=build-python/python /usr/bin/python3 examples/evaluate_arrays.py ...)
  ... examples/evaluate_arrays.py tracks.csv --weights weights/pvlstm_ethucy_8x12.safetensors
"""
from __future__ import annotations

import argparse
import ast
import csv
import os
import sys

import numpy as np

import bboxpred


def read_boxes(path: str, columns: list[str]) -> dict[str, np.ndarray]:
    """The list cells of `columns` as arrays [N, T, D] (every row has the same T)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {c: np.array([ast.literal_eval(r[c]) for r in rows], dtype=np.float64) for c in columns}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv", help="CSV with future_bounding_box and predicted_bounding_box (or bounding_box)")
    ap.add_argument("--weights", help="predict with this PV-LSTM instead of reading predicted_bounding_box")
    ap.add_argument("--batch-size", type=int, default=100, help="test.py's batch size (default 100)")
    args = ap.parse_args(argv)

    if args.weights:
        data = read_boxes(args.csv, ["bounding_box", "future_bounding_box"])
        model = bboxpred.PVLSTM.load(args.weights, dtype=np.float64)
        true = data["future_bounding_box"]
        pred, _ = model.predict(data["bounding_box"], horizon=true.shape[1])
    else:
        data = read_boxes(args.csv, ["predicted_bounding_box", "future_bounding_box"])
        true = data["future_bounding_box"]
        pred = data["predicted_bounding_box"][:, :true.shape[1]]

    m = bboxpred.metrics(pred, true, batch_mean=args.batch_size)
    print(f"{m['count']} tracks in {m['count'] // args.batch_size} batches of {args.batch_size} "
          f"({m['dropped']} dropped), {m['horizon']} steps")
    print(f"ADE {m['ade']:.6f} m  FDE {m['fde']:.6f} m  AIOU {m['aiou']:.6f}  FIOU {m['fiou']:.6f}")

    # The same numbers from the NumPy transcription of test.py, when it is at hand.
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tools"))
    try:
        import metrics_ref
    except ImportError:
        return 0
    ref = metrics_ref.batch_mean(pred, true, args.batch_size)
    worst = max(abs(m[k] - ref[k]) / abs(ref[k]) for k in ("ade", "fde", "aiou", "fiou"))
    print(f"tools/metrics_ref.py (test.py's loop in NumPy): largest relative difference {worst:.1e}")
    return 0 if worst <= 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
