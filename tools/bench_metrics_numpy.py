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

TRACKS, HORIZON = 62500, 16
PAIRS = TRACKS * HORIZON

# (row label, C++ benchmark name, NumPy callable or None)
ROWS = [
    ("centre distance (double)", "BM_CenterDistance<double>",
     lambda p, t: np.sqrt(np.sum((p[..., :3] - t[..., :3]) ** 2, axis=-1)).sum()),
    ("centre distance (float)", "BM_CenterDistance<float>", "f32-distance"),
    ("axis-aligned 3D IoU (double)", "BM_Iou3<double>", lambda p, t: ref.iou_3d(p, t).sum()),
    ("axis-aligned 3D IoU (float)", "BM_Iou3<float>", "f32-iou"),
    ("ADE + FDE + AIOU + FIOU", "BM_AdeFdeAiouFiou<double>",
     lambda p, t: ref.ADE(p, t) + ref.FDE(p, t) + ref.AIOU(p, t) + ref.FIOU(p, t)),
    ("all metrics, pooled (+ per-step, sizes)", "BM_Accumulator<double>/0", lambda p, t: ref.pooled(p, t)),
    ("all metrics, batch mean B = 100", "BM_Accumulator<double>/100", lambda p, t: ref.batch_mean(p, t, 100)),
    ("all metrics, pooled, float input", "BM_Accumulator<float>/0", "f32-pooled"),
    ("oriented 3D IoU (exact polygon clip)", "BM_OrientedIou<double>", None),
]


def data(dtype) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(42)
    t = np.stack([rng.uniform(-10, 10, PAIRS), rng.normal(0, 0.2, PAIRS), rng.uniform(5, 40, PAIRS),
                  rng.uniform(0.4, 0.9, PAIRS), rng.uniform(1.4, 1.9, PAIRS), rng.uniform(0.4, 0.9, PAIRS)], axis=1)
    p = t.copy()
    p[:, :3] += rng.normal(0, 0.2, (PAIRS, 3))
    p[:, 3:] *= 1 + 0.3 * rng.normal(0, 0.2, (PAIRS, 3))
    return p.reshape(TRACKS, HORIZON, 6).astype(dtype), t.reshape(TRACKS, HORIZON, 6).astype(dtype)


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
        for b in j["benchmarks"]:
            if b.get("run_type", "iteration") == "iteration" and "items_per_second" in b:
                cpp[b["name"]] = b["items_per_second"]
    p64, t64 = data(np.float64)
    p32, t32 = data(np.float32)
    f32 = {"f32-distance": ROWS[0][2], "f32-iou": ROWS[2][2], "f32-pooled": ROWS[5][2]}

    print(f"10^6 box pairs ({TRACKS} tracks x {HORIZON} steps); items/s = pairs per second; "
          f"NumPy {np.__version__}, Python {platform.python_version()}, median of {args.repeat} runs"
          + (f"; C++ on {context.get('num_cpus', '?')} x {context.get('mhz_per_cpu', '?')} MHz, one thread" if context else ""))
    print()
    print("| metric | C++ (items/s) | NumPy (items/s) | C++ / NumPy |")
    print("| --- | ---: | ---: | ---: |")
    for label, name, fn in ROWS:
        c = cpp.get(name)
        if isinstance(fn, str):
            n = PAIRS / time_it(f32[fn], p32, t32, args.repeat)
        elif fn is not None:
            n = PAIRS / time_it(fn, p64, t64, args.repeat)
        else:
            n = None
        cs = f"{c / 1e6:.1f} M" if c else "-"
        ns = f"{n / 1e6:.1f} M" if n else "n/a"
        ratio = f"{c / n:.1f} x" if (c and n) else "-"
        print(f"| {label} | {cs} | {ns} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
