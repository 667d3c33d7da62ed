#!/usr/bin/env python3
"""Independent reference for bboxpred's oriented 3D IoU (include/bboxpred/oriented_iou.hpp).

Each box (centre c, size s, yaw about world axis k) is the polytope
{x : |r_j . (x - c)| <= s_j / 2, j = 0, 1, 2} with r_j the columns of the 3D rotation
by yaw about +e_k (scipy.spatial.transform.Rotation). The intersection of two boxes is
the intersection of their 12 half-spaces (scipy.spatial.HalfspaceIntersection, with a
Chebyshev centre from scipy.optimize.linprog as interior point); its volume is the
volume of its convex hull (scipy.spatial.ConvexHull). No footprint polygons are used,
so this shares no code path with the C++ implementation.

--out gets one case per row: kind, vertical_axis, the boxes a and b as (x, y, z, w, h,
d, yaw), the intersection volume and the IoU (0 for a box with a size <= 0, the
library's rule), floats in repr() so that they round-trip exactly.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection
from scipy.spatial.transform import Rotation

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import write_csv  # noqa: E402

HEADER = ["kind", "vertical_axis", *(box + k for box in "ab" for k in ("x", "y", "z", "w", "h", "d", "yaw")),
          "intersection", "iou"]


def rotation(yaw: float, axis: int) -> np.ndarray:
    rotvec = np.zeros(3)
    rotvec[axis] = yaw
    return Rotation.from_rotvec(rotvec).as_matrix()


def halfspaces(box: np.ndarray, axis: int) -> np.ndarray:
    """Rows [n, -b] with n . x <= b, scipy's 'A x + b <= 0' form."""
    c, s, yaw = box[:3], box[3:6], box[6]
    r = rotation(yaw, axis)
    rows = []
    for j in range(3):
        n = r[:, j]
        off = float(n @ c)
        rows.append(np.concatenate([n, [-(off + s[j] / 2)]]))
        rows.append(np.concatenate([-n, [off - s[j] / 2]]))
    return np.array(rows)


def intersection_volume(a: np.ndarray, b: np.ndarray, axis: int) -> float:
    hs = np.vstack([halfspaces(a, axis), halfspaces(b, axis)])
    # Chebyshev centre: maximise t subject to n . x + t |n| <= b.
    norms = np.linalg.norm(hs[:, :3], axis=1)
    res = linprog(c=[0, 0, 0, -1], A_ub=np.hstack([hs[:, :3], norms[:, None]]), b_ub=-hs[:, 3],
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status == 2:  # infeasible even with zero depth: disjoint
        return 0.0
    if res.status != 0:
        raise RuntimeError(f"linprog failed: {res.message}")
    depth = res.x[3]
    scale = max(float(np.max(a[3:6])), float(np.max(b[3:6])))
    if depth <= 1e-9 * scale:  # empty, touching or thinner than the tolerance
        return 0.0
    inter = HalfspaceIntersection(hs, res.x[:3])
    return float(ConvexHull(inter.intersections).volume)


def iou(a: np.ndarray, b: np.ndarray, axis: int) -> tuple[float, float]:
    if np.any(a[3:6] <= 0) or np.any(b[3:6] <= 0):
        return 0.0, 0.0
    v = intersection_volume(a, b, axis)
    union = float(np.prod(a[3:6]) + np.prod(b[3:6]) - v)
    return v, v / union


KINDS = ["random", "random", "random", "close", "identical", "nested", "nested_rotated", "rot90", "rot90_swapped",
         "touching_face", "touching_vertical", "half_shift", "disjoint", "axis_aligned", "far_from_origin", "thin",
         "degenerate"]


def make_cases(rng: np.random.Generator, count: int) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """Random boxes of every kind the C++ implementation must get right."""
    cases = []
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        axis = 1 if rng.random() < 0.6 else int(rng.integers(0, 3))
        a = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(0.2, 2.0, 3), [rng.uniform(-math.pi, math.pi)]])
        b = np.concatenate([a[:3] + rng.normal(0, 0.7, 3), rng.uniform(0.2, 2.0, 3),
                            [rng.uniform(-math.pi, math.pi)]])
        cases.append((kind, axis, *arrange(kind, rng, a, b, axis)))
    return cases


def arrange(kind: str, rng: np.random.Generator, a: np.ndarray, b: np.ndarray, axis: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Boxes a and b (random at first) placed as the case kind says."""
    u, v = (axis + 1) % 3, (axis + 2) % 3
    r = rotation(a[6], axis)
    if kind == "close":
        b[:3] = a[:3] + rng.normal(0, 0.1, 3)
        b[3:6] = a[3:6] * rng.uniform(0.8, 1.2, 3)
        b[6] = a[6] + rng.normal(0, 0.2)
    elif kind in ("identical", "rot90", "rot90_swapped"):
        b = a.copy()
        if kind != "identical":
            b[6] = a[6] + math.pi / 2
        if kind == "rot90_swapped":  # the same box described the other way: IoU 1
            b[3 + u], b[3 + v] = a[3 + v], a[3 + u]
    elif kind == "nested":  # b inside a, same yaw, offset within the margins
        b[3:6] = a[3:6] * rng.uniform(0.2, 0.9, 3)
        b[:3] = a[:3] + r @ (rng.uniform(-1, 1, 3) * (a[3:6] - b[3:6]) / 2)
        b[6] = a[6]
    elif kind == "nested_rotated":  # b's footprint fits in a's inscribed circle
        radius = min(a[u], a[v]) / 2 * rng.uniform(0.3, 0.9)
        ang = rng.uniform(0, math.pi / 2)
        b[u], b[v] = 2 * radius * math.cos(ang), 2 * radius * math.sin(ang)
        b[axis] = a[axis] * rng.uniform(0.3, 0.9)
        b[:3] = a[:3].copy()
        b[axis] += rng.uniform(-1, 1) * (a[3 + axis] - b[3 + axis]) / 2
        b[6] = rng.uniform(-math.pi, math.pi)
    elif kind == "touching_face":  # b beside a along one of a's footprint axes
        b[6] = a[6]
        j = u if rng.random() < 0.5 else v
        offset = np.zeros(3)
        offset[j] = (1 if rng.random() < 0.5 else -1) * (a[3 + j] + b[3 + j]) / 2
        offset[axis] = rng.uniform(-0.3, 0.3)
        b[:3] = a[:3] + r @ offset
    elif kind == "half_shift":  # b = a moved by half a width along a local axis
        b = a.copy()
        j = u if rng.random() < 0.5 else v
        offset = np.zeros(3)
        offset[j] = a[3 + j] / 2
        b[:3] = a[:3] + r @ offset
    elif kind == "touching_vertical":  # b on top of a
        b[axis] = a[axis] + (a[3 + axis] + b[3 + axis]) / 2
    elif kind == "disjoint":
        b[:3] = a[:3] + rng.choice([-1, 1], 3) * 5.0
    elif kind == "axis_aligned":
        a[6] = b[6] = 0.0
    elif kind == "far_from_origin":
        shift = rng.uniform(-1000, 1000, 3)
        a[:3] += shift
        b[:3] += shift
    elif kind == "thin":
        a[3 + int(rng.integers(0, 3))] = rng.uniform(0.001, 0.01)
        b[:3] = a[:3] + rng.normal(0, 0.2, 3)
    elif kind == "degenerate":
        b[3 + int(rng.integers(0, 3))] = 0.0 if rng.random() < 0.5 else -0.3
    return a, b


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=20220101)
    ap.add_argument("--count", type=int, default=170)
    ap.add_argument("--out", required=True, help="CSV file to write")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = [[kind, axis, *(repr(float(x)) for x in np.concatenate([a, b])), *map(repr, iou(a, b, axis))]
            for kind, axis, a, b in make_cases(rng, args.count)]
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_csv(args.out, HEADER, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
