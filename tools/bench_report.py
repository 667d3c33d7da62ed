#!/usr/bin/python3
"""Merge bench/bench_pvlstm.cpp's Google Benchmark JSON (the full run, and the target
rows on each build and kernel), tools/bench_torch.py's and tools/bench_onnxruntime.mjs's
JSON (timings and BF16 accuracy) and hyperfine's (the whole `bboxpred predict` process)
into docs/benchmarks.md and its latency plot, with the performance targets judged on
this run (bench_targets.py). Run by scripts/bench.sh, which passes the machine-load
readings and the commands it ran.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import re
import statistics
import subprocess
import sys
from dataclasses import dataclass, replace
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report_md  # noqa: E402
from bench_torch import JAAD, NUSCENES, SHAPES_BY_NAME, Case  # noqa: E402
from report_md import ratio, table, times  # noqa: E402

# Above these the run is flagged as made on a busy machine: the one-minute load
# average before the run, and the CPU (in cores) that other processes used during it.
BUSY_LOADAVG = 0.5
BUSY_FOREIGN_CORES = 0.1
FLAGS_OF_INTEREST = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_tile")
NAME = re.compile(r"^pvlstm/(?P<dtype>f32|f64|bf16|i8)/H(?P<hidden>\d+)(?P<dyn>dyn)?/(?P<shape>\w+)"
                  r"(?:/ws(?P<ws>\d+))?/batch:(?P<batch>\d+)")
SHAPES = {"o4p4_attr": "observe 4, predict 4, attribute head (the paper's nuScenes setting)",
          "o15p60": "observe 15, predict 60, no attribute head"}
# The 2D task's rows have their own section (boxes in pixels, another weights file), so
# the 3D tables, targets and plot see the 3D rows only.
SHAPE_2D = JAAD.name
DTYPES = ("f32", "f64", "bf16", "i8")
# The target rows (targets.toml [bench]): one thread, H = 512, observe 4 / predict 4
# with the attribute head.
TARGET_SHAPE = report_md.targets("bench")["shape"]
TARGET_HIDDEN = report_md.targets("bench")["hidden"]
# Builds of --kernel-run, as the kernels table names them: bench.sh's build directory
# (-march=native) and DIR-generic, configured with -DBBOXPRED_NATIVE=OFF.
BUILDS = {"native": "native (`-march=native`)", "generic": "`BBOXPRED_NATIVE=OFF`"}
# Sections other scripts generate into the same file, each between its markers: carried
# over as they are, so that one run does not erase another's.
KEPT_SECTIONS = ("bench_python.py", "replay_report.py")


@dataclass(frozen=True)
class Key:
    dtype: str
    hidden: int
    dynamic: bool
    shape: str
    batch: int
    threads: int  # Google Benchmark threads, each predicting its own batch
    ws: int = 1  # threads of each predict() call's workspace

    @property
    def torch_key(self) -> Key:
        """PyTorch has no compile-time sizes: the run-time-size row compares with the same model."""
        return replace(self, dynamic=False, ws=1)


def target_key(dtype: str, batch: int, ws: int = 1, dynamic: bool = False) -> Key:
    return Key(dtype, TARGET_HIDDEN, dynamic, TARGET_SHAPE, batch, 1, ws)


def split_2d(rows: dict[Key, Any]) -> tuple[dict[Key, Any], dict[Key, Any]]:
    """(3D rows, 2D rows) of a bboxpred, PyTorch or ONNX Runtime result set."""
    return ({k: v for k, v in rows.items() if k.shape != SHAPE_2D},
            {k: v for k, v in rows.items() if k.shape == SHAPE_2D})


@dataclass
class CppRow:
    us_per_ped: float
    gflops: float
    pct_peak: float
    peak: float
    cv_pct: float | None  # of the repetitions' real time, when there were several


def load_cpp(path: str) -> tuple[dict[Key, CppRow], dict[tuple[str, int], float], dict[str, Any]]:
    """(pvlstm rows, peak_fma GFLOP/s by (dtype, threads), context with the
    repetitions and the errors added). Medians over repetitions when the run had
    them, else the single run."""
    with open(path) as f:
        doc = json.load(f)
    context = dict(doc.get("context", {}), errors={},
                   repetitions=max((int(b.get("repetitions", 1)) for b in doc["benchmarks"]), default=1))
    entries: dict[str, dict[str, dict[str, Any]]] = {}
    for b in doc["benchmarks"]:
        if b.get("error_occurred"):
            context["errors"][b["run_name"]] = str(b.get("error_message"))
        else:
            kind = b.get("aggregate_name", "") if b.get("run_type") == "aggregate" else "single"
            entries.setdefault(b["run_name"], {})[kind] = b
    rows: dict[Key, CppRow] = {}
    peaks: dict[tuple[str, int], float] = {}
    for run_name, kinds in entries.items():
        b = kinds.get("median") or kinds.get("single")
        if b is None:
            continue
        stream = re.match(r"^stream_read/f32/MiB:(\d+)", run_name)
        dot = re.match(r"^peak_(vnni/i8|dpbf16/bf16)/", run_name)
        peak = re.match(r"^peak_fma/(f32|f64)/", run_name)
        m = NAME.match(run_name)
        if stream:
            context.setdefault("stream_read_gbs", {})[int(stream.group(1))] = float(b["GB/s"])
        elif dot:
            if int(b["threads"]) == 1:
                context.setdefault("dot_peaks", {})[dot.group(1).split("/")[1]] = float(b["GOP/s"])
        elif peak:
            peaks[(peak.group(1), int(b["threads"]))] = float(b["GFLOP/s"])
        elif m:
            cv = kinds.get("cv", {}).get("real_time")
            key = Key(m["dtype"], int(m["hidden"]), bool(m["dyn"]), m["shape"], int(m["batch"]),
                      int(b["threads"]), int(m["ws"] or 1))
            rows[key] = CppRow(float(b["us_per_ped"]), float(b["GFLOP/s"]), float(b["pct_peak"]),
                               float(b["peak_GFLOPs"]), None if cv is None else 100 * float(cv))
    return rows, peaks, context


def load_torch(paths: list[str]) -> tuple[dict[Key, dict[str, Any]], list[dict[str, Any]]]:
    """The rows and documents of bench_torch.py run (or bench_onnxruntime.mjs) outputs."""
    rows: dict[Key, dict[str, Any]] = {}
    docs = []
    for path in paths:
        with open(path) as f:
            docs.append(json.load(f))
        for r in docs[-1]["results"]:
            rows[Key(r["dtype"], r["hidden"], False, r["shape"], r["batch"], r["threads"])] = r
    return rows, docs


def lscpu() -> dict[str, str]:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    return {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in out.splitlines() if ":" in line)}


def fmt(x: float | None, digits: int = 1) -> str:
    return report_md.num(x, digits, "–", group=True)


def field(rows: dict[Key, Any], key: Key, name: str = "us_per_ped") -> float | None:
    """A field of a bboxpred (CppRow) or PyTorch / ONNX Runtime (dict) row, None if absent."""
    r = rows.get(key)
    v = None if r is None else getattr(r, name) if isinstance(r, CppRow) else r.get(name)
    return None if v is None else float(v)


us = field  # µs per pedestrian of a row, None if absent: field's default


def of_type(k: Key, dtype: str) -> Key:
    return replace(k, dtype=dtype)


def sort_key(k: Key) -> tuple[Any, ...]:
    return (k.threads, k.ws, list(SHAPES).index(k.shape) if k.shape in SHAPES else 9, DTYPES.index(k.dtype),
            k.hidden, k.dynamic, k.batch)


def h_label(k: Key) -> str:
    return f"{k.hidden}{' (run-time)' if k.dynamic else ''}"


def describe(k: Key) -> str:
    return f"{k.dtype} H {h_label(k)} {k.shape} batch {k.batch}"


def error(row: dict[str, Any] | None, unit: str = "") -> str:
    """A PyTorch or ONNX Runtime row's max box error against float64."""
    return "–" if row is None or row.get("max_abs_error") is None else f"{row['max_abs_error']:.2g}{unit}"


def latency_table(keys: list[Key], cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    show_cv = any(field(cpp, k, "cv_pct") is not None for k in keys)
    rows = [[k.shape, h_label(k), k.dtype, str(k.batch), fmt(us(torch, k.torch_key)), fmt(us(cpp, k)),
             times(ratio(us(torch, k.torch_key), us(cpp, k))), fmt(field(cpp, k, "gflops")),
             fmt(field(cpp, k, "pct_peak")), fmt(field(torch, k.torch_key, "gflops"))]
            + ([fmt(field(cpp, k, "cv_pct"))] if show_cv else []) for k in keys]
    return table(["shape", "H", "type", "batch", "PyTorch µs/ped", "bboxpred µs/ped", "PyTorch / bboxpred",
                  "bboxpred GFLOP/s", "% of peak", "PyTorch GFLOP/s"] + (["bboxpred cv %"] if show_cv else []), rows)


def ort_table(ort: dict[Key, dict[str, Any]], cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    """ONNX Runtime beside PyTorch and bboxpred (PVLSTM<float, 512>) on the same rows."""
    rows = []
    for k in sorted((k for k in ort if k.dtype == "f32"), key=sort_key):
        o, t, c = us(ort, k), us(torch, k), us(cpp, k)
        rows.append([k.shape, str(k.hidden), str(k.batch), fmt(o), fmt(t), fmt(c), times(ratio(o, c)),
                     times(ratio(t, c)), error(ort[k])])
    return table(["shape", "H", "batch", "ONNX Runtime µs/ped", "PyTorch µs/ped", "bboxpred µs/ped",
                  "ONNX Runtime / bboxpred", "PyTorch / bboxpred", "ONNX Runtime max box error (m)"], rows)


def bf16_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    rows = []
    for k in sorted((k for k in cpp if k.dtype == "bf16" and k.threads == 1 and k.ws == 1), key=sort_key):
        b, c, t = us(cpp, k), us(cpp, of_type(k, "f32")), us(torch, of_type(k, "f32").torch_key)
        rows.append([k.shape, h_label(k), str(k.batch), fmt(t), fmt(c), fmt(b), times(ratio(t, b)),
                     times(ratio(c, b)), fmt(cpp[k].gflops), fmt(cpp[k].cv_pct)])
    return table(["shape", "H", "batch", "PyTorch f32 µs/ped", "bboxpred f32 µs/ped",
                  "bboxpred BF16 µs/ped", "PyTorch f32 / BF16", "bboxpred f32 / BF16", "BF16 GFLOP/s",
                  "BF16 cv %"], rows)


# The shapes of bench_pvlstm.cpp's int8 rows, in table order.
INT8_SHAPES = ("o4p4_attr", "o15p60", SHAPE_2D)


def int8_keys(*sets: dict[Key, Any]) -> list[Key]:
    """The 1-thread H = 512 i8 rows of any of `sets` (bboxpred, PyTorch, ONNX Runtime)."""
    return sorted({k for rows in sets for k in rows
                   if k.dtype == "i8" and k.hidden == TARGET_HIDDEN and not k.dynamic and k.threads == 1
                   and k.ws == 1 and k.shape in INT8_SHAPES},
                  key=lambda k: (INT8_SHAPES.index(k.shape), k.batch))


def int8_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], ort: dict[Key, dict[str, Any]]) -> list[str]:
    """bboxpred's int8 rows (3D and 2D: give the unsplit row sets) beside bboxpred float
    and BF16, PyTorch dynamic quantization and ONNX Runtime float (and int8 where it
    was exported); "–" where a side lacks the row. Ratios: the other / bboxpred i8."""
    ort8 = any(k.dtype == "i8" for k in ort)
    rows = []
    for k in int8_keys(cpp, torch, ort):
        i8, f32, bf16 = us(cpp, k), us(cpp, of_type(k, "f32")), us(cpp, of_type(k, "bf16"))
        t8, o32, o8 = us(torch, k), us(ort, of_type(k, "f32")), us(ort, k)
        unit = " px" if k.shape == SHAPE_2D else " m"
        rows.append([k.shape, str(k.batch), fmt(i8), fmt(f32), times(ratio(f32, i8)), times(ratio(bf16, i8)),
                     fmt(t8), times(ratio(t8, i8)), fmt(o32), times(ratio(o32, i8))]
                    + ([fmt(o8), times(ratio(o8, i8))] if ort8 else [])
                    + [fmt(field(cpp, k, "cv_pct")), error(torch.get(k), unit)]
                    + ([error(ort.get(k), unit)] if ort8 else []))
    return table(["shape", "batch", "bboxpred i8 µs/ped", "bboxpred f32 µs/ped", "speed-up over f32",
                  "speed-up over BF16", "PyTorch int8 µs/ped", "PyTorch int8 / bboxpred i8",
                  "ONNX Runtime f32 µs/ped", "ONNX Runtime f32 / bboxpred i8"]
                 + (["ONNX Runtime int8 µs/ped", "ONNX Runtime int8 / bboxpred i8"] if ort8 else [])
                 + ["bboxpred i8 cv %", "PyTorch int8 max box error"]
                 + (["ONNX Runtime int8 max box error"] if ort8 else []), rows)


def int8_products(context: dict[str, Any]) -> str:
    """How the C++ int8 rows multiplied, from the benchmark's bboxpred_int8_products."""
    return {"true": "used AVX512-VNNI products (`vpdpbusd`, int32 accumulation)",
            "false": "did not use VNNI products (this CPU or kernel has none): the same int8 products, "
                     "widened to float"}.get(str(context.get("bboxpred_int8_products")),
                                             "may or may not have used VNNI products (the benchmark's context "
                                             "does not say)")


def ws2_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    rows = []
    for k in sorted((k for k in cpp if k.ws == 2 and k.threads == 1), key=sort_key):
        one, w = us(cpp, replace(k, ws=1)), us(cpp, k)
        rows.append([k.shape, h_label(k), k.dtype, str(k.batch), fmt(one), fmt(w), times(ratio(w, one)),
                     times(ratio(one, w)), fmt(us(torch, replace(k, dtype="f32", ws=1, threads=2).torch_key)),
                     fmt(cpp[k].cv_pct)])
    return table(["shape", "H", "type", "batch", "1 thread µs/ped", "ws2 µs/ped", "latency ws2 / 1 thread",
                  "speed-up", "PyTorch f32 2 threads µs/ped", "ws2 cv %"], rows)


def scaling_rows(cpp: dict[Key, CppRow]) -> list[tuple[Key, float | None, float | None]]:
    """(1-thread key, scaling of two batches on two threads, of one call on ws2) at
    batches >= targets.toml's scaling_min_batch: 1-thread µs/ped over 2-thread µs/ped."""
    bases = sorted({replace(k, threads=1, ws=1) for k in cpp if (k.threads == 2 or k.ws == 2)
                    and k.batch >= report_md.targets("bench")["scaling_min_batch"]}, key=sort_key)
    return [(b, ratio(us(cpp, b), us(cpp, replace(b, threads=2))), ratio(us(cpp, b), us(cpp, replace(b, ws=2))))
            for b in bases]


def scaling_table(cpp: dict[Key, CppRow]) -> list[str]:
    rows = [[b.shape, h_label(b), b.dtype, str(b.batch), fmt(us(cpp, b)), fmt(us(cpp, replace(b, threads=2))),
             times(two), fmt(us(cpp, replace(b, ws=2))), times(ws2)] for b, two, ws2 in scaling_rows(cpp)]
    return table(["shape", "H", "type", "batch", "1 thread µs/ped", "2 batches on 2 threads µs/ped",
                  "scaling", "one call on ws2 µs/ped", "scaling"], rows)


def table_2d(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], ort: dict[Key, dict[str, Any]]) -> list[str]:
    """The 2D shape, one thread: bboxpred float and BF16 weights, PyTorch float32 and
    ONNX Runtime, per batch, with the ratios against bboxpred float (and BF16)."""
    keys = sorted({of_type(k, "f32") for k in cpp if k.threads == 1 and k.ws == 1}
                  | {k for k in torch if k.threads == 1 and k.dtype == "f32"}, key=sort_key)
    rows = []
    for k in keys:
        c, b, t, o = us(cpp, k), us(cpp, of_type(k, "bf16")), us(torch, k.torch_key), us(ort, k.torch_key)
        rows.append([str(k.hidden), str(k.batch), fmt(t), fmt(c), times(ratio(t, c)), fmt(b),
                     times(ratio(t, b)), times(ratio(c, b))] + ([fmt(o), times(ratio(o, c))] if ort else [])
                    + [fmt(field(cpp, k, name)) for name in ("gflops", "pct_peak", "cv_pct")]
                    + [error(torch.get(k.torch_key))])
    return table(["H", "batch", "PyTorch f32 µs/ped", "bboxpred f32 µs/ped", "PyTorch / bboxpred",
                  "bboxpred BF16 µs/ped", "PyTorch / BF16", "bboxpred f32 / BF16"]
                 + (["ONNX Runtime µs/ped", "ONNX Runtime / bboxpred"] if ort else [])
                 + ["bboxpred GFLOP/s", "% of peak", "bboxpred cv %", "PyTorch f32 max box error (px)"], rows)


def accuracy_table(acc: list[dict[str, Any]], torch: dict[Key, dict[str, Any]]) -> list[str]:
    rows = []
    for r in acc:
        # The timed PyTorch float32 case holding every track (the largest batch) was
        # checked against the same float64 boxes.
        t32 = next((v for k, v in torch.items() if k.dtype == "f32" and k.hidden == r["hidden"]
                    and k.shape == r["shape"] and k.threads == 1 and k.batch == r["tracks"]), None)
        cells = [f"{r[c]:.2g}" if c in r else "–" for c in ("box_bf16_vs_f32", "box_f32_vs_torch64",
                                                             "box_bf16_vs_torch64", "attr_bf16_vs_f32",
                                                             "attr_f32_vs_torch64")]
        rows.append([r["shape"], str(r["hidden"]), str(r["tracks"]), str(r["horizon"])] + cells[:3]
                    + [error(t32)] + cells[3:])
    return table(["shape", "H", "tracks", "horizon", "boxes BF16 − float (m)",
                  "boxes float − PyTorch f64 (m)", "boxes BF16 − PyTorch f64 (m)",
                  "boxes PyTorch f32 − f64 (m)", "attributes BF16 − float",
                  "attributes float − PyTorch f64"], rows)


@dataclass
class Process:
    tracks: int
    overhead: float | None  # whole process over inference time
    row: list[str]  # of the whole-process table


def load_process(path: str, tracks_csv: str, cpp: dict[Key, CppRow]) -> Process:
    with open(path) as f:
        result = json.load(f)["results"][0]
    with open(tracks_csv, newline="") as f:
        tracks = sum(1 for _ in csv.reader(f)) - 1
    # The CLI runs PVLSTM<float> (hidden size known at run time), one thread, batch 64.
    inference = us(cpp, target_key("f32", 64, dynamic=True))
    inference_s = None if inference is None else tracks * inference * 1e-6
    t = result["times"]
    median = float(result.get("median", statistics.median(t)))
    overhead = ratio(median, inference_s)
    return Process(tracks, overhead, [str(tracks), str(len(t))] + [
        f"{v:.3f}" for v in (median, min(t), max(t), float(result["user"]), float(result["system"]))]
        + ["–" if inference_s is None else f"{inference_s:.3f}", times(overhead)])


@dataclass
class KernelRun:
    build: str  # a key of BUILDS
    requested: str  # BBOXPRED_KERNEL of the run
    rows: dict[Key, CppRow]
    context: dict[str, Any]


def kernel_rows(runs: list[KernelRun], build: str) -> dict[Key, CppRow]:
    """The rows of `build` on its automatic kernel ({} if it did not run)."""
    return next((r.rows for r in runs if r.build == build and r.requested == "automatic"), {})


def kernel_table(runs: list[KernelRun]) -> list[str]:
    native = kernel_rows(runs, "native")
    columns = [(dtype, batch) for dtype in ("f32", "bf16", "i8") for batch in (1, 64)]
    rows = []
    for r in runs:
        kernel = r.context.get("bboxpred_kernel", "?")
        cells = [BUILDS.get(r.build, r.build), f"`{r.requested}`", f"`{kernel}`"]
        for dtype, batch in columns:
            v = us(r.rows, target_key(dtype, batch))
            cells += [fmt(v), times(ratio(v, us(native, target_key(dtype, batch))))]
        cvs = [c.cv_pct for c in r.rows.values() if c.cv_pct is not None]
        vnni = {"true": "yes", "false": "no"}.get(str(r.context.get("bboxpred_int8_products")), "–")
        rows.append(cells + [vnni, fmt(max(cvs) if cvs else None)])
    labels = {"f32": "float", "bf16": "BF16", "i8": "int8"}
    head = ["build", "`BBOXPRED_KERNEL`", "kernel"]
    for dtype, batch in columns:
        head += [f"{labels[dtype]} batch {batch} µs/ped", "/ native"]
    return table(head + ["int8 VNNI products", "max cv %"], rows)


def plot(path: str, cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], caveat: str) -> None:
    plt = report_md.pyplot()

    def curve(ax: Any, rows: dict[Key, Any], label: str, style: str, marker: str, color: str,
              **match: Any) -> None:
        pts = sorted((k.batch, us(rows, k)) for k in rows
                     if all(getattr(k, a) == b for a, b in match.items()))
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, marker=marker, color=color, label=label)

    fig, axes = plt.subplots(1, 3, figsize=(17, 7.5))
    # (label, bboxpred's rows or PyTorch's, dtype, run-time H, threads, ws, line style, marker, colour)
    curves = [("bboxpred f32", cpp, "f32", False, 1, 1, "-", "o", "C0"),
              ("bboxpred f32, run-time H", cpp, "f32", True, 1, 1, "-", "o", "C2"),
              ("bboxpred f64", cpp, "f64", False, 1, 1, "-", "s", "C0"),
              ("bboxpred BF16 weights", cpp, "bf16", False, 1, 1, "-", "^", "C1"),
              ("bboxpred int8 weights", cpp, "i8", False, 1, 1, "-", "v", "C5"),
              ("bboxpred f32, one call on 2 threads (ws2)", cpp, "f32", False, 1, 2, "-.", "o", "C4"),
              ("bboxpred BF16, one call on 2 threads (ws2)", cpp, "bf16", False, 1, 2, "-.", "^", "C1"),
              ("bboxpred f32, 2 batches on 2 threads", cpp, "f32", False, 2, 1, ":", "o", "C0"),
              ("PyTorch f32, 1 thread", torch, "f32", False, 1, 1, "--", "o", "C3"),
              ("PyTorch f64, 1 thread", torch, "f64", False, 1, 1, "--", "s", "C3"),
              ("PyTorch dynamic int8, 1 thread", torch, "i8", False, 1, 1, "--", "v", "C5"),
              ("PyTorch f32, 2 threads", torch, "f32", False, 2, 1, ":", "o", "C3")]
    for ax, shape, title in ((axes[0], "o4p4_attr", "H = 512, observe 4 / predict 4 + attributes"),
                             (axes[1], "o15p60", "H = 512, observe 15 / predict 60")):
        for label, rows, dtype, dynamic, threads, ws, style, marker, color in curves:
            curve(ax, rows, label, style, marker, color, shape=shape, hidden=512, dtype=dtype,
                  dynamic=dynamic, threads=threads, ws=ws)
        ax.set_title(title)
    for i, h in enumerate(sorted({k.hidden for k in cpp} | {k.hidden for k in torch})):
        for label, rows, style, dtype in (("bboxpred", cpp, "-", "f32"), ("bboxpred BF16", cpp, "-.", "bf16"),
                                          ("PyTorch", torch, "--", "f32")):
            curve(axes[2], rows, f"{label} H = {h}", style, "o", f"C{i}", shape="o4p4_attr", hidden=h,
                  threads=1, dynamic=False, ws=1, dtype=dtype)
    axes[2].set_title("1 thread, observe 4 / predict 4 + attributes")
    batches = sorted({k.batch for k in cpp} | {k.batch for k in torch})
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(batches, [str(b) for b in batches])
        ax.set_yscale("log")
        ax.set_xlabel("batch (pedestrians per call)")
        ax.set_ylabel("µs per pedestrian")
        ax.grid(True, which="both", alpha=0.3)
        # Below the axes: inside, the legends hide the batch-1 points.
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.suptitle("PV-LSTM latency per pedestrian" + (f" — {caveat}" if caveat else ""))
    report_md.save_figure(fig, path, 110)


def kept_sections(path: str) -> str:
    if not os.path.exists(path):
        return ""
    with open(path) as f:
        text = f.read()
    found = (re.search(rf"<!-- {re.escape(n)}: begin -->.*?<!-- {re.escape(n)}: end -->\n?", text, re.S)
             for n in KEPT_SECTIONS)
    return "\n".join(m.group(0).rstrip("\n") + "\n" for m in found if m)


def machine_lines(cpu: dict[str, str], context: dict[str, Any], build: str,
                  torch_docs: list[dict[str, Any]]) -> list[str]:
    flags = set(cpu.get("Flags", "").split())
    machine = [f"- CPU: {cpu.get('Model name', '?')}, {cpu.get('CPU(s)', '?')} logical CPUs "
               f"({cpu.get('Socket(s)', '?')} socket × {cpu.get('Core(s) per socket', '?')} cores × "
               f"{cpu.get('Thread(s) per core', '?')} threads), {context.get('mhz_per_cpu', '?')} MHz "
               "nominal",
               "- flags: " + ", ".join(f"{f} {'yes' if f in flags else 'no'}" for f in FLAGS_OF_INTEREST)]
    machine += [f"- C++ build: {build}"] if build else []
    machine += [f"- Google Benchmark library build type: {context.get('library_build_type', '?')} (Debian's "
                "package; it affects the harness only, not the timed code)",
                f"- bboxpred weights: `{context.get('bboxpred_weights', '?')}`, inputs: "
                f"`{context.get('bboxpred_inputs', '?')}`, peak: {context.get('bboxpred_peak', '?')}"]
    for doc in torch_docs[:1]:
        conf = doc["torch_config"]
        blas = re.search(r"BLAS_INFO=([^,\s]+)", conf)
        capability = re.search(r"CPU capability usage: (\S+)", conf)
        env = ", ".join(f"`{k}={v}`" for k, v in doc["env"].items() if not k.endswith("NUM_THREADS"))
        unset = [v for v in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if v not in doc["env"]]
        core = doc.get("openblas_core")
        machine.append(f"- PyTorch {doc['torch_version']}: `BLAS_INFO={blas.group(1) if blas else '?'}` in "
                       f"`torch.__config__.show()`, BLAS library loaded: `{doc['blas_loaded']}`; "
                       f"CPU capability {capability.group(1) if capability else '?'}; "
                       f"environment {env or '(none)'}"
                       + (f" ({', '.join(f'`{v}`' for v in unset)} unset)" if unset else ""))
        machine.append("- OpenBLAS kernels (`openblas_get_corename`): "
                       + (f"`{core}`" if core else "no OpenBLAS loaded") + "; "
                       "PyTorch's boxes matched each weights file's float64 self-test (max abs error "
                       + ", ".join(f"{k} {v:.2g}" for k, v in doc.get("selftest_max_abs_error", {}).items())
                       + " m) and every timed case matched PyTorch float64 before being timed")
    return machine


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cpp", required=True, help="bench_pvlstm --benchmark_format=json output")
    p.add_argument("--torch", action="append", default=[], help="bench_torch.py run output (repeatable)")
    p.add_argument("--md", required=True)
    p.add_argument("--plot", required=True)
    p.add_argument("--command", default="", help="the command that produced the run")
    p.add_argument("--detail", action="append", default=[], help="an underlying command, for the record")
    p.add_argument("--started", default="", help="start time of the run")
    p.add_argument("--loadavg-start", default="", help="/proc/loadavg before the run")
    p.add_argument("--foreign-cores", type=float, help="CPU used by other processes during the run, in cores")
    p.add_argument("--build", default="", help="compiler and flags of the C++ build")
    p.add_argument("--revision", default="", help="source revision")
    p.add_argument("--quick", action="store_true", help="the run used short repetitions")
    p.add_argument("--accuracy", help="bench_torch.py accuracy output (BF16 and float errors)")
    p.add_argument("--ort", help="tools/bench_onnxruntime.mjs output (the ONNX Runtime anchor)")
    p.add_argument("--int8-accuracy", help="scripts/bf16_accuracy.sh's report (docs/bf16-accuracy.md)")
    p.add_argument("--process", help="hyperfine --export-json output of the whole-process run")
    p.add_argument("--process-input", help="the tracks CSV that run predicted (for its track count)")
    p.add_argument("--kernel-run", nargs=3, action="append", default=[], metavar=("BUILD", "KERNEL", "JSON"),
                   help=f"bench_pvlstm JSON of the target rows on build BUILD ({', '.join(BUILDS)}) with "
                        "BBOXPRED_KERNEL=KERNEL (repeatable; ratios against native automatic)")
    return p


@dataclass
class Results:
    """The run's inputs, loaded. cpp, torch and ort are the 3D rows of the *_all sets,
    cpp2d, torch2d and ort2d their 2D task's (split_2d)."""
    cpp_all: dict[Key, CppRow]
    peaks: dict[tuple[str, int], float]
    context: dict[str, Any]
    torch_all: dict[Key, dict[str, Any]]
    torch_docs: list[dict[str, Any]]
    ort_all: dict[Key, dict[str, Any]]
    ort_doc: dict[str, Any] | None
    acc: list[dict[str, Any]] | None  # bench_torch.py accuracy's rows
    process: Process | None
    kernels: list[KernelRun]
    i8_acc: list[dict[str, str]] | None  # scripts/bf16_accuracy.sh's int8 rows

    def __post_init__(self) -> None:
        self.cpp, self.cpp2d = split_2d(self.cpp_all)
        self.torch, self.torch2d = split_2d(self.torch_all)
        self.ort, self.ort2d = split_2d(self.ort_all)


def load_results(p: argparse.ArgumentParser, args: argparse.Namespace) -> Results:
    """The files of `args`, p.error on an unusable run. --accuracy, --ort and
    --int8-accuracy may name files that do not exist (bench.sh passes --accuracy
    whether or not that run wrote it): they count as not given."""
    import bench_targets  # it reads this module's rows: imported once this module is complete

    cpp_all, peaks, context = load_cpp(args.cpp)
    if not cpp_all:
        p.error(f"{args.cpp}: no pvlstm results")
    if args.process and not args.process_input:
        p.error("--process needs --process-input")
    torch_all, torch_docs = load_torch(args.torch)
    ort_all, ort_docs = load_torch([args.ort] if args.ort and os.path.exists(args.ort) else [])
    acc: list[dict[str, Any]] | None = None
    if args.accuracy and os.path.exists(args.accuracy):
        with open(args.accuracy) as f:
            acc = json.load(f)["results"]
    process = load_process(args.process, args.process_input, split_2d(cpp_all)[0]) if args.process else None
    kernels = []
    for build, requested, path in args.kernel_run:
        rows, _, kernel_context = load_cpp(path)
        kernels.append(KernelRun(build, requested, rows, kernel_context))
    i8_acc = None
    if args.int8_accuracy and os.path.exists(args.int8_accuracy):
        i8_acc = bench_targets.load_int8_accuracy(args.int8_accuracy)
    return Results(cpp_all, peaks, context, torch_all, torch_docs, ort_all, ort_docs[0] if ort_docs else None,
                   acc, process, kernels, i8_acc)


def run_lines(args: argparse.Namespace) -> list[str]:
    """The report's record of the run: when, what ran, on which source, how loaded."""
    run = [f"- date: {args.started or dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}",
           f"- command: `{args.command or '(not given)'}`"] + [f"  - `{d}`" for d in args.detail]
    run += [f"- source: {args.revision}"] if args.revision else []
    run.append(f"- load: `/proc/loadavg` before the run `{args.loadavg_start or '?'}`; other processes' CPU "
               f"during the run {fmt(args.foreign_cores, 2)} cores (flagged busy above load {BUSY_LOADAVG} "
               f"or {BUSY_FOREIGN_CORES} cores)")
    return run


def flop_warnings(r: Results) -> list[str]:
    """PyTorch's GFLOP/s uses bench_torch.py's copy of the FLOP count: a warning if it no
    longer agrees with the C++ counters (GFLOP/s x us/ped = FLOP per pedestrian x 1e-3,
    for one run: an odd number of repetitions, whose median is one of them)."""
    for k, c in r.cpp_all.items() if r.context["repetitions"] % 2 else ():
        want = Case(k.dtype, k.hidden, SHAPES_BY_NAME[k.shape], k.batch).flops_per_pedestrian()
        if abs(c.gflops * c.us_per_ped * 1e3 - want) > 1e-4 * want:
            return [f"**FLOP counts differ**: {k} has {c.gflops * c.us_per_ped * 1e3:.4g} FLOP per "
                    f"pedestrian in C++, {want:.4g} in tools/bench_torch.py; the PyTorch GFLOP/s "
                    "column is off."]
    return []


def checks_2d(r: Results) -> str:
    """The self-tests the 2D rows' PyTorch and ONNX Runtime timings passed, "" if none ran."""
    doc2d = next((d for d in r.torch_docs if d.get("selftest_max_abs_error_2d_px")), None)
    checks = ("; PyTorch's boxes matched the file's float64 self-test (max abs error "
              + ", ".join(f"{k} {v:.2g}" for k, v in doc2d["selftest_max_abs_error_2d_px"].items())
              + " px) and its crossing probabilities within 1e-4" if doc2d else "")
    if r.ort_doc is not None and r.ort_doc.get("selftest_max_abs_error_2d_px") is not None:
        checks += f"; ONNX Runtime's self-test boxes to {r.ort_doc['selftest_max_abs_error_2d_px']:.2g} px"
    return checks


def prose_values(args: argparse.Namespace, r: Results, load1: float, busy: bool) -> dict[str, Any]:
    """The values the template's prose quotes (its `d`)."""
    import bench_targets  # see load_results

    context = r.context
    bound = {k: f"{float(context[k]):g}" if context.get(k) else ""
             for k in ("bboxpred_bf16_box_tolerance", "bboxpred_int8_box_tolerance")}
    tdoc = next((x for x in r.torch_docs if x.get("quantized_engine")), None)
    return {"busy": busy, "load1": load1, "foreign": fmt(args.foreign_cores, 2), "quick": args.quick,
            "hidden": TARGET_HIDDEN, "shape": TARGET_SHAPE, "run": run_lines(args),
            "machine": machine_lines(lscpu(), context, args.build, r.torch_docs),
            "dots": ", ".join(f"`{bench_targets.DOT_INSTRUCTIONS[d]}` {fmt(v)} GOP/s"
                              for d, v in sorted(context.get("dot_peaks", {}).items())),
            "stream": ", ".join(f"{mib} MiB {fmt(v)} GB/s"
                                for mib, v in sorted(context.get("stream_read_gbs", {}).items())),
            "mflop": Case("f32", 512, NUSCENES, 1).flops_per_pedestrian() * 1e-6,
            "repetitions": context["repetitions"],
            "warnings": flop_warnings(r) + [f"**{name} failed**: {message}"
                                           for name, message in context["errors"].items()],
            "shapes": "; ".join(f"`{k}` {v}" for k, v in SHAPES.items()),
            "int8": {"products": int8_products(context), "bound": bound["bboxpred_int8_box_tolerance"],
                     "torch": tdoc, "tol": (tdoc or {}).get("int8_tolerance", {}), "ort": bool(r.ort_all),
                     "ort8": any(k.dtype == "i8" for k in r.ort_all)},
            "scaling_min_batch": report_md.targets("bench")["scaling_min_batch"], "ort": r.ort_doc,
            "shape_2d": SHAPE_2D, "mflop_2d": Case("f32", 512, JAAD, 1).flops_per_pedestrian() * 1e-6,
            "weights_2d": context.get("bboxpred_weights_2d", "?"), "checks_2d": checks_2d(r),
            "kernel_reps": max((k.context["repetitions"] for k in r.kernels), default=1),
            "kernel_warnings": [f"**{name} failed** ({k.build}, `BBOXPRED_KERNEL={k.requested}`): {message}"
                                for k in r.kernels for name, message in k.context["errors"].items()],
            "bf16_bound": bound["bboxpred_bf16_box_tolerance"],
            "accuracy_commands": [c for row in r.acc or [] for c in row["commands"]],
            "tracks": r.process.tracks if r.process else 0, "plot": os.path.basename(args.plot)}


def tables(r: Results) -> dict[str, list[str]]:
    """The template's tables (its `t`), [] for a section the run has no rows for."""
    import bench_targets  # see load_results

    cpp, torch = r.cpp, r.torch
    keys = sorted(set(cpp) | set(torch), key=sort_key)
    used = {k.dtype: v.peak for k, v in cpp.items()}
    two = [k for k in keys if k.threads == 2]
    targets = bench_targets.targets(cpp, torch, r.context, r.acc, r.process, r.kernels, r.ort, r.i8_acc)
    return {"targets": table(["target", "measured", "status"],
                             ([x.what, x.measured, report_md.status(x.met)] for x in targets)),
            "peak": table(["kernel", "1 thread GFLOP/s", "2 threads GFLOP/s", "peak used (per core)"],
                          [[x, fmt(r.peaks.get((x, 1))), fmt(r.peaks.get((x, 2))), fmt(used.get(x))]
                           for x in ("f32", "f64")]),
            "one": latency_table([k for k in keys if k.threads == 1 and k.ws == 1 and k.dtype not in ("bf16", "i8")],
                                 cpp, torch),
            "bf16": bf16_table(cpp, torch) if any(k.dtype == "bf16" for k in cpp) else [],
            "int8": (int8_table(r.cpp_all, r.torch_all, r.ort_all)
                     if int8_keys(r.cpp_all, r.torch_all, r.ort_all) else []),
            "ws2": ws2_table(cpp, torch) if any(k.ws == 2 for k in cpp) else [],
            "two": latency_table(two, cpp, torch) if two else [],
            "scaling": scaling_table(cpp) if scaling_rows(cpp) else [],
            "ort": ort_table(r.ort, cpp, torch) if r.ort_doc is not None else [],
            "two_d": table_2d(r.cpp2d, r.torch2d, r.ort2d) if r.cpp2d or r.torch2d else [],
            "kernels": kernel_table(r.kernels) if r.kernels else [],
            "accuracy": accuracy_table(r.acc, torch) if r.acc else [],
            "process": table(["tracks", "runs", "median s", "min s", "max s", "user s", "system s",
                              "inference s", "whole / inference"], [r.process.row]) if r.process else []}


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    r = load_results(p, args)
    load1 = float(args.loadavg_start.split()[0]) if args.loadavg_start else 0.0
    busy = load1 > BUSY_LOADAVG or (args.foreign_cores or 0.0) > BUSY_FOREIGN_CORES
    d = prose_values(args, r, load1, busy)
    md = report_md.prose("bench_report", "document", d=d, t=tables(r)) + [""]
    os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
    kept = kept_sections(args.md)
    report_md.write_atomic(args.md, "\n".join(md) + "\n" + ("\n" + kept if kept else ""))
    caveats = (["measured on a BUSY machine, noisy"] if busy else []) + (["quick run"] if args.quick else [])
    plot(args.plot, r.cpp, r.torch, ", ".join(caveats))
    print(f"wrote {args.md} and {args.plot}")
    return 0


if __name__ == "__main__":
    # As the module bench_report, whose classes bench_targets imports (not a second copy as __main__).
    import bench_report
    sys.exit(bench_report.main())
