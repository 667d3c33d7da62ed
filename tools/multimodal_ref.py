#!/usr/bin/python3
"""NumPy port of the multimodal metrics (docs/metrics.md), written from their sources'
definitions: nuScenes (minADE_k, minFDE_k, MissRateTopK), Argoverse 1 / 2 (the ADE of
the min-FDE mode, the miss rate of the min FDE, brier-minFDE), Trajnet++ (top-k). The
reference the C++ / Python bboxpred.multimodal_metrics are tested against.

    pred [N, K, T, D], true [N, T, D], probabilities [N, K] or None; D = 6 (centre x, y,
    z) or 4 (centre x, y).
"""
from __future__ import annotations

import numpy as np


def multimodal_metrics(pred, true, probabilities=None, k=None, miss_threshold=2.0) -> dict:
    pred, true = np.asarray(pred, np.float64), np.asarray(true, np.float64)
    n, modes, horizon, dim = pred.shape
    centre = dim // 2
    if probabilities is not None:
        probs = np.asarray(probabilities, np.float64)
        order = np.argsort(-probs, axis=1, kind="stable")[:, : (k or modes)]
    else:
        probs, order = None, np.broadcast_to(np.arange(modes), (n, modes))
    chosen = np.take_along_axis(pred, order[:, :, None, None], axis=1)             # [N, k, T, D]
    dist = np.linalg.norm(chosen[..., :centre] - true[:, None, :, :centre], axis=-1)  # [N, k, T]
    ade, fde = dist.mean(axis=2), dist[:, :, -1]
    best_ade, best_fde = ade.argmin(axis=1), fde.argmin(axis=1)                    # first minimum
    rows = np.arange(n)
    out = {
        "min_ade": ade[rows, best_ade].mean(),
        "min_fde": fde[rows, best_fde].mean(),
        "ade_of_min_fde": ade[rows, best_fde].mean(),
        "miss_rate": (dist.max(axis=2) > miss_threshold).all(axis=1).mean(),
        "miss_rate_fde": (fde[rows, best_fde] > miss_threshold).mean(),
        "brier_min_fde": None,
        "count": n,
        "per_step": {"min_ade": dist[rows, best_ade].mean(axis=0), "min_fde": dist[rows, best_fde].mean(axis=0)},
    }
    if probs is not None:
        p_best = probs[rows, order[rows, best_fde]]
        out["brier_min_fde"] = (fde[rows, best_fde] + (1 - p_best) ** 2).mean()
    return out
