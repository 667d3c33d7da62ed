#!/usr/bin/python3
"""Writes K-mode predictions for `bboxpred evaluate --predictions` into --out DIR, and
the metrics expected of them from the NumPy ports tools/multimodal_ref.py and
tools/metrics_ref.py (never from bboxpred): tracks CSVs (ID, bounding_box,
future_bounding_box) of 3D (metres, K 4), 2D (pixels, K 3) and 1500 3D tracks, each with
modes_*.csv (predicted_bounding_box, predicted_modes, mode_probabilities),
modes_*_only.csv (no predicted_bounding_box) and modes_*_noprob.csv (predicted_modes
alone). The data has exact ties, equal probabilities, probabilities that do not sum to 1
and modes exactly at the miss threshold. cases.json lists the runs tests/cli_modes.py
makes: {"name", "args" (evaluate's, files relative to DIR), "expected" {key: value,
per_step: {...}}, "absent" [keys the output must not have]}.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import metrics_ref  # noqa: E402
import multimodal_ref  # noqa: E402

SINGLE_KEYS = ("ade", "fde", "aiou", "fiou", "size_error", "degenerate", "degenerate_predicted",
               "degenerate_truth")


def make_set(rng: np.random.Generator, n: int, observe: int, future: int, modes: int, dim: int,
             threshold: float) -> dict:
    """Tracks and K modes of them. Positions are multiples of 1/16 (pixels: whole), so
    that a mode displaced by exactly `threshold` along x is exactly that far."""
    steps = observe + future
    unit = 1 / 16 if dim == 6 else 1.0
    if dim == 6:
        start = np.stack([rng.integers(-160, 160, n), rng.integers(0, 32, n), rng.integers(80, 640, n)], 1) * unit
        vel = np.stack([rng.integers(-6, 7, n), np.zeros(n, int), rng.integers(-6, 7, n)], 1) * unit
        size = np.stack([rng.integers(6, 14, n), rng.integers(24, 30, n), rng.integers(5, 11, n)], 1) * unit
    else:
        start = np.stack([rng.integers(200, 1700, n), rng.integers(300, 800, n)], 1).astype(float)
        vel = np.stack([rng.integers(-9, 10, n), rng.integers(-3, 4, n)], 1).astype(float)
        size = np.stack([rng.integers(20, 90, n), rng.integers(50, 220, n)], 1).astype(float)
    centre = dim // 2
    t = np.arange(steps)[None, :, None]
    boxes = np.concatenate([start[:, None, :] + vel[:, None, :] * t,
                            np.broadcast_to(size[:, None, :], (n, steps, centre))], axis=2)
    true = boxes[:, observe:]
    scale = 1.2 if dim == 6 else 18.0
    # Each mode: a random drift and noise off the truth (sizes off a little too).
    drift = rng.normal(0, scale, (n, modes, 1, centre)) * (np.arange(1, future + 1)[None, None, :, None] / future)
    noise = rng.normal(0, scale / 4, (n, modes, future, centre))
    pred = np.repeat(true[:, None], modes, axis=1).copy()
    pred[..., :centre] += drift + noise
    pred[..., centre:] *= np.exp(rng.normal(0, 0.1, (n, modes, future, centre)))
    probs = rng.random((n, modes))
    probs[::3] /= probs[::3].sum(axis=1, keepdims=True)  # a third sum to 1, the others do not
    for i in range(n):
        kind = i % 7
        if kind == 0:  # mode 2 repeats mode 0, the more probable: a tie in ADE and FDE
            pred[i, 2] = pred[i, 0]
            probs[i, 2], probs[i, 0] = 0.75, 0.25
        elif kind == 1:  # every mode equally probable: the ranking keeps the index order
            probs[i] = 0.25
        elif kind == 2:  # the least probable mode is exact; 0 and 1 among the probabilities
            pred[i, 1] = true[i]
            probs[i] = 0.5
            probs[i, 1], probs[i, modes - 1] = 0.0, 1.0
        elif kind == 3:  # mode 0 exactly `threshold` away at every step, the rest farther
            pred[i, :, :, :centre] = true[i, None, :, :centre]
            pred[i, :, :, 0] += threshold * (1 + np.arange(modes))[:, None]
        elif kind == 4:  # every mode beyond the threshold at one step at least
            pred[i, :, -1, 1] += 3 * threshold
    return {"obs": boxes[:, :observe], "true": true, "pred": pred, "probs": probs}


def write_sets(out: Path, tag: str, s: dict) -> None:
    """tracks_TAG.csv and the three layouts of modes_TAG*.csv."""
    values = {"bounding_box": s["obs"], "future_bounding_box": s["true"], "predicted_bounding_box": single(s),
              "predicted_modes": s["pred"], "mode_probabilities": s["probs"]}
    files = {f"tracks_{tag}": ["bounding_box", "future_bounding_box"],
             f"modes_{tag}": ["predicted_bounding_box", "predicted_modes", "mode_probabilities"],
             f"modes_{tag}_only": ["predicted_modes", "mode_probabilities"],
             f"modes_{tag}_noprob": ["predicted_modes"]}
    for name, columns in files.items():
        with open(out / f"{name}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["ID", *columns])
            for i in range(len(s["true"])):
                w.writerow([f"t{i}", *(repr(values[c][i].tolist()) for c in columns)])


def single(s: dict) -> np.ndarray:
    """predicted_bounding_box: each row's most probable mode."""
    best = np.argmax(s["probs"], axis=1)
    return s["pred"][np.arange(len(best)), best]


def case(name: str, tag: str, s: dict, file: str, *, k=None, threshold=None, horizon=None, batch=None,
         per_step=False) -> dict:
    """One evaluate run on modes file `file` of the set `s` (tracks_TAG.csv), and what it must print."""
    probabilities = "_noprob" not in file
    n, modes, future = s["pred"].shape[:3]
    h = horizon or future
    used = n if not batch else n // batch * batch
    pred, true = s["pred"][:used, :, :h], s["true"][:used, :h]
    probs = s["probs"][:used] if probabilities else None
    thr = 2.0 if threshold is None else threshold
    mm = multimodal_ref.multimodal_metrics(pred, true, probs, k=k, miss_threshold=thr)
    args = ["--input", f"tracks_{tag}.csv", "--predictions", file, "--json"]
    options = {"--k": k, "--miss-threshold": threshold, "--horizon": horizon, "--batch-mean": batch}
    for flag, value in options.items():
        if value is not None:
            args += [flag, repr(value)]
    args += ["--per-step"] * per_step
    exp = {key: float(mm[key]) for key in ("min_ade", "min_fde", "ade_of_min_fde", "miss_rate", "miss_rate_fde")}
    if probabilities:
        exp["brier_min_fde"] = float(mm["brier_min_fde"])
    exp.update(modes=modes, k=k or modes, miss_threshold=thr, multimodal_count=used, count=used, horizon=h,
               observe=s["obs"].shape[1], box_dim=s["true"].shape[2], input=f"tracks_{tag}.csv", model=file,
               aggregation="batch-mean" if batch else "pooled")
    if batch:
        exp.update(batch_size=batch, dropped=n - used)
    if per_step:
        exp["per_step"] = {"min_ade": mm["per_step"]["min_ade"].tolist(),
                           "min_fde": mm["per_step"]["min_fde"].tolist()}
    both = "_only" not in file and "_noprob" not in file
    absent = [] if probabilities else ["brier_min_fde"]
    if both:  # the single-mode keys too, from metrics_ref
        ps = single(s)[:, :h]
        ref = metrics_ref.batch_mean(ps, s["true"][:, :h], batch) if batch else metrics_ref.pooled(ps, s["true"][:, :h])
        exp.update({key: float(ref[key]) for key in ("ade", "fde", "aiou", "fiou")})
        if per_step:
            exp["per_step"].update(displacement=ref["per_step"]["displacement"], iou=ref["per_step"]["iou"])
    else:
        absent += list(SINGLE_KEYS)
        if per_step:
            absent += ["per_step.displacement", "per_step.iou", "per_step.size_error"]
    if not per_step:
        absent.append("per_step")
    # The cases must tell the rules apart: some tracks miss, some do not.
    if name in ("3d_both", "2d_both", "3d_only_k2"):
        assert 0 < mm["miss_rate"] < 1 and 0 < mm["miss_rate_fde"] < 1, (name, mm["miss_rate"], mm["miss_rate_fde"])
    return {"name": name, "args": args, "expected": exp, "absent": absent}


def check_ties(s: dict) -> None:
    """The tie rows hold a tie the rule decides: two modes of equal FDE, the one of
    higher index the more probable (brier-minFDE takes its probability)."""
    fde = np.linalg.norm(s["pred"][:, :, -1, :3] - s["true"][:, None, -1, :3], axis=-1)
    tie = [i for i in range(0, len(fde), 7) if fde[i, 0] == fde[i, 2] and s["probs"][i, 2] > s["probs"][i, 0]]
    assert tie, "no tie rows"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20240601)
    s3 = make_set(rng, 37, 3, 6, 4, 6, 2.0)
    s2 = make_set(rng, 23, 4, 5, 3, 4, 20.0)
    many = make_set(rng, 1500, 2, 4, 3, 6, 2.0)
    check_ties(s3)
    for tag, s in (("3d", s3), ("2d", s2), ("3d_many", many)):
        write_sets(a.out, tag, s)
    cases = [
        case("3d_both", "3d", s3, "modes_3d.csv", per_step=True),
        case("3d_only_k2", "3d", s3, "modes_3d_only.csv", k=2, threshold=1.5, per_step=True),
        case("3d_only_k1", "3d", s3, "modes_3d_only.csv", k=1, threshold=2.0),
        case("3d_only_k4", "3d", s3, "modes_3d_only.csv", k=4),
        case("3d_noprob", "3d", s3, "modes_3d_noprob.csv", threshold=1.5, per_step=True),
        case("3d_both_h3_b10", "3d", s3, "modes_3d.csv", k=3, horizon=3, batch=10),
        case("3d_noprob_h4_b8", "3d", s3, "modes_3d_noprob.csv", horizon=4, batch=8, per_step=True),
        case("2d_both", "2d", s2, "modes_2d.csv", threshold=20.0, per_step=True),
        case("2d_noprob_b5", "2d", s2, "modes_2d_noprob.csv", batch=5),
        case("2d_only_k2_h3", "2d", s2, "modes_2d_only.csv", k=2, horizon=3, threshold=20.0),
        case("3d_many", "3d_many", many, "modes_3d_many_only.csv", k=2, per_step=True),
        case("3d_many_b96", "3d_many", many, "modes_3d_many.csv", batch=96),
    ]
    (a.out / "cases.json").write_text(json.dumps(cases, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
