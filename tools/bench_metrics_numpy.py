#!/usr/bin/env python3
"""Times the NumPy port of the public code's metrics (tools/metrics_ref.py) on 10^6 box
pairs (62500 tracks x 16 steps) and prints a Markdown table beside the C++ numbers of
bench/bench_metrics (Google Benchmark JSON, --cpp-json).

    bench_metrics_numpy.py [--cpp-json bench.json] [--repeat 5]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import metrics_ref as ref  # noqa: E402
from report_md import table  # noqa: E402

TRACKS, HORIZON = 62500, 16
PAIRS = TRACKS * HORIZON


def distance(p: np.ndarray, t: np.ndarray) -> float:
    return np.sqrt(np.sum((p[..., :3] - t[..., :3]) ** 2, axis=-1)).sum()


def means(p: np.ndarray, t: np.ndarray) -> float:
    return ref.ADE(p, t) + ref.FDE(p, t) + ref.AIOU(p, t) + ref.FIOU(p, t)


# (row label, C++ benchmark name, NumPy function or None, its input's dtype)
ROWS = [
    ("centre distance (double)", "BM_CenterDistance<double>", distance, np.float64),
    ("centre distance (float)", "BM_CenterDistance<float>", distance, np.float32),
    ("axis-aligned 3D IoU (double)", "BM_Iou3<double>", lambda p, t: ref.iou_3d(p, t).sum(), np.float64),
    ("axis-aligned 3D IoU (float)", "BM_Iou3<float>", lambda p, t: ref.iou_3d(p, t).sum(), np.float32),
    ("ADE + FDE + AIOU + FIOU", "BM_AdeFdeAiouFiou<double>", means, np.float64),
    ("all metrics, pooled (+ per-step, sizes)", "BM_Accumulator<double>/0", ref.pooled, np.float64),
    ("all metrics, batch mean B = 100", "BM_Accumulator<double>/100", lambda p, t: ref.batch_mean(p, t, 100),
     np.float64),
    ("all metrics, pooled, float input", "BM_Accumulator<float>/0", ref.pooled, np.float32),
    ("oriented 3D IoU (exact polygon clip)", "BM_OrientedIou<double>", None, np.float64),
]


def data() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(42)
    t = np.stack([rng.uniform(-10, 10, PAIRS), rng.normal(0, 0.2, PAIRS), rng.uniform(5, 40, PAIRS),
                  rng.uniform(0.4, 0.9, PAIRS), rng.uniform(1.4, 1.9, PAIRS), rng.uniform(0.4, 0.9, PAIRS)], axis=1)
    p = t.copy()
    p[:, :3] += rng.normal(0, 0.2, (PAIRS, 3))
    p[:, 3:] *= 1 + 0.3 * rng.normal(0, 0.2, (PAIRS, 3))
    return p.reshape(TRACKS, HORIZON, 6), t.reshape(TRACKS, HORIZON, 6)


def time_it(fn, p, t, repeat: int) -> float:
    fn(p, t)  # warm-up
    runs = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn(p, t)
        runs.append(time.perf_counter() - start)
    return statistics.median(runs)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cpp-json", help="Google Benchmark --benchmark_format=json output of bench_metrics")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cpp: dict[str, float] = {}
    context = {}
    if args.cpp_json:
        with open(args.cpp_json) as f:
            j = json.load(f)
        context = j.get("context", {})
        cpp = {b["name"]: b["items_per_second"] for b in j["benchmarks"]
               if b.get("run_type", "iteration") == "iteration" and "items_per_second" in b}
    inputs = {dtype: tuple(a.astype(dtype) for a in data()) for dtype in (np.float64, np.float32)}

    print(f"10^6 box pairs ({TRACKS} tracks x {HORIZON} steps); items/s = pairs per second; "
          f"NumPy {np.__version__}, Python {platform.python_version()}, median of {args.repeat} runs"
          + (f"; C++ on {context.get('num_cpus', '?')} x {context.get('mhz_per_cpu', '?')} MHz, one thread"
             if context else ""))
    rows = []
    for label, name, fn, dtype in ROWS:
        c = cpp.get(name)
        n = None if fn is None else PAIRS / time_it(fn, *inputs[dtype], args.repeat)
        rows.append([label, f"{c / 1e6:.1f} M" if c else "-", f"{n / 1e6:.1f} M" if n else "n/a",
                     f"{c / n:.1f} x" if (c and n) else "-"])
    print()
    print("\n".join(table(["metric", "C++ (items/s)", "NumPy (items/s)", "C++ / NumPy"], rows, "lrrr")))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
