#!/usr/bin/python3
"""Merge bench/bench_pvlstm.cpp's Google Benchmark JSON (the full run, and the target
rows on each build and kernel), tools/bench_torch.py's JSON (timings and BF16
accuracy) and hyperfine's JSON (the whole `bboxpred predict` process) into
docs/benchmarks.md and its latency plot, with a table of the performance targets
judged on this run. Run by scripts/bench.sh, which passes the machine-load readings
and the commands it ran.

Example:
  /usr/bin/python3 tools/bench_report.py --cpp cpp.json --torch torch1.json --torch torch2.json \\
      --accuracy accuracy.json --process process.json --process-input process_tracks.csv \\
      --kernel-run native automatic kernel_native.json --kernel-run generic avx2 kernel_avx2.json \\
      --command "scripts/bench.sh" --md docs/benchmarks.md --plot docs/benchmarks_latency.png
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
from typing import Any, Callable, Iterable

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_torch import JAAD, NUSCENES, SHAPES_BY_NAME, Case  # noqa: E402

# Above these the run is flagged as made on a busy machine: the one-minute load
# average before the run, and the CPU (in cores) that other processes used during it.
BUSY_LOADAVG = 0.5
BUSY_FOREIGN_CORES = 0.1
FLAGS_OF_INTEREST = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_tile")
NAME = re.compile(r"^pvlstm/(?P<dtype>f32|f64|bf16|i8)/H(?P<hidden>\d+)(?P<dyn>dyn)?/(?P<shape>\w+)"
                  r"(?:/ws(?P<ws>\d+))?/batch:(?P<batch>\d+)")
SHAPES = {"o4p4_attr": "observe 4, predict 4, attribute head (the paper's nuScenes setting)",
          "o15p60": "observe 15, predict 60, no attribute head"}
# The 2D task's shape: its rows have their own section (boxes in pixels, another
# weights file), so the 3D tables, targets and plot see the 3D rows only.
SHAPE_2D = JAAD.name


def split_2d(rows: dict[Key, Any]) -> tuple[dict[Key, Any], dict[Key, Any]]:
    """(3D rows, 2D rows) of a bboxpred, PyTorch or ONNX Runtime result set."""
    return ({k: v for k, v in rows.items() if k.shape != SHAPE_2D},
            {k: v for k, v in rows.items() if k.shape == SHAPE_2D})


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
        return Key(self.dtype, self.hidden, False, self.shape, self.batch, self.threads)


# The targets: one thread, H = 512, observe 4 / predict 4 with the attribute
# head, per pedestrian.
TARGET_SHAPE = "o4p4_attr"
TARGET_HIDDEN = 512
F32_BATCH64_US = 175.0
F32_BATCH64_VS_TORCH = 1.28
F32_BATCH1_US = 750.0
BF16_BATCH1_US = 400.0
BF16_BATCH64_US = 100.0
# int8 recurrent weights (LoadOptions::int8Weights), same row shape.
I8_BATCH64_US = 40.0
I8_BATCH64_VS_ORT = 5.0  # against ONNX Runtime float32
I8_BATCH1_US = 200.0
# int8 accuracy, from scripts/bf16_accuracy.sh's int8 table (docs/bf16-accuracy.md):
# max box difference from float on the shipped 3D models' test sets, and the class
# head's accuracy change.
I8_BOX_ERROR_M = 0.05
I8_ACCURACY_POINTS = 0.5
# Against ONNX Runtime float32, at each of these batches.
F32_VS_ORT = 1.3
BF16_VS_ORT = 3.0
VS_ORT_BATCHES = (1, 8, 64)
TWO_THREAD_SCALING = 1.8  # at every batch of at least SCALING_MIN_BATCH
SCALING_MIN_BATCH = 32
PROCESS_OVERHEAD = 1.10  # whole `bboxpred predict` / its inference time
# The BBOXPRED_NATIVE=OFF build at most this much slower than the native one, on the
# float and the BF16 target rows at batches 1 and 64 (both builds' automatic kernel).
NATIVE_OFF_SLOWDOWN = 1.10
# "Other shapes must not fall off a cliff", made checkable: in no 1-thread series
# (type, H, shape) does the time per pedestrian grow by more than this from one batch
# size to the next (a second row reports, stricter, whether any row is slower than PyTorch).
CLIFF_STEP = 1.25


def target_key(dtype: str, batch: int, ws: int = 1, threads: int = 1, dynamic: bool = False) -> Key:
    return Key(dtype, TARGET_HIDDEN, dynamic, TARGET_SHAPE, batch, threads, ws)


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
    entries: dict[str, dict[str, dict[str, Any]]] = {}
    errors: dict[str, str] = {}
    for b in doc["benchmarks"]:
        if b.get("error_occurred"):
            errors[b["run_name"]] = str(b.get("error_message"))
            continue
        kind = b.get("aggregate_name", "") if b.get("run_type") == "aggregate" else "single"
        entries.setdefault(b["run_name"], {})[kind] = b
    rows: dict[Key, CppRow] = {}
    peaks: dict[tuple[str, int], float] = {}
    context = dict(doc.get("context", {}))
    context["repetitions"] = max((int(b.get("repetitions", 1)) for b in doc["benchmarks"]), default=1)
    context["errors"] = errors
    for run_name, kinds in entries.items():
        b = kinds.get("median") or kinds.get("single")
        if b is None:
            continue
        cv = kinds.get("cv", {}).get("real_time")
        stream = re.match(r"^stream_read/f32/MiB:(\d+)", run_name)
        if stream:
            context.setdefault("stream_read_gbs", {})[int(stream.group(1))] = float(b["GB/s"])
            continue
        dot = re.match(r"^peak_(vnni/i8|dpbf16/bf16)/", run_name)
        if dot and int(b["threads"]) == 1:
            context.setdefault("dot_peaks", {})[dot.group(1).split("/")[1]] = float(b["GOP/s"])
            continue
        peak = re.match(r"^peak_fma/(f32|f64)/", run_name)
        if peak:
            peaks[(peak.group(1), int(b["threads"]))] = float(b["GFLOP/s"])
            continue
        m = NAME.match(run_name)
        if not m:
            continue
        key = Key(m["dtype"], int(m["hidden"]), bool(m["dyn"]), m["shape"], int(m["batch"]), int(b["threads"]),
                  int(m["ws"] or 1))
        rows[key] = CppRow(float(b["us_per_ped"]), float(b["GFLOP/s"]), float(b["pct_peak"]),
                           float(b["peak_GFLOPs"]), None if cv is None else 100 * float(cv))
    return rows, peaks, context


def load_torch(paths: list[str]) -> tuple[dict[Key, dict[str, Any]], list[dict[str, Any]]]:
    rows: dict[Key, dict[str, Any]] = {}
    docs = []
    for path in paths:
        with open(path) as f:
            doc = json.load(f)
        docs.append(doc)
        for r in doc["results"]:
            rows[Key(r["dtype"], r["hidden"], False, r["shape"], r["batch"], r["threads"])] = r
    return rows, docs


def lscpu() -> dict[str, str]:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    return {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in out.splitlines() if ":" in line)}


def fmt(x: float | None, digits: int = 1) -> str:
    if x is None:
        return "–"
    if abs(x) >= 10000:
        return f"{x:,.0f}"
    return f"{x:.{digits}f}"


DTYPES = ("f32", "f64", "bf16", "i8")


def sort_key(k: Key) -> tuple[Any, ...]:
    return (k.threads, k.ws, list(SHAPES).index(k.shape) if k.shape in SHAPES else 9, DTYPES.index(k.dtype),
            k.hidden, k.dynamic, k.batch)


def ratio(num: float | None, den: float | None) -> float | None:
    return num / den if num is not None and den else None


def times(x: float | None) -> str:
    return f"{x:.2f}×" if x is not None else "–"


def markdown_table(head: list[str], rows: Iterable[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]


def h_label(k: Key) -> str:
    return f"{k.hidden}{' (run-time)' if k.dynamic else ''}"


def describe(k: Key) -> str:
    return f"{k.dtype} H {h_label(k)} {k.shape} batch {k.batch}"


def table(keys: list[Key], cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    show_cv = any(cpp[k].cv_pct is not None for k in keys if k in cpp)
    head = ["shape", "H", "type", "batch", "PyTorch µs/ped", "bboxpred µs/ped", "PyTorch / bboxpred",
            "bboxpred GFLOP/s", "% of peak", "PyTorch GFLOP/s"]
    if show_cv:
        head.append("bboxpred cv %")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k in keys:
        c, t = cpp.get(k), torch.get(k.torch_key)
        ratio = t["us_per_ped"] / c.us_per_ped if c and t else None
        cells = [k.shape, f"{k.hidden}{' (run-time)' if k.dynamic else ''}", k.dtype, str(k.batch),
                 fmt(t["us_per_ped"] if t else None), fmt(c.us_per_ped if c else None),
                 f"{ratio:.2f}×" if ratio else "–", fmt(c.gflops if c else None),
                 fmt(c.pct_peak if c else None), fmt(t["gflops"] if t else None)]
        if show_cv:
            cells.append(fmt(c.cv_pct if c else None))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def ort_table(ort: dict[Key, dict[str, Any]], cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    """ONNX Runtime beside PyTorch and bboxpred (PVLSTM<float, 512>) on the same rows."""
    rows = []
    for k in sorted((k for k in ort if k.dtype == "f32"), key=sort_key):
        o, t, c = float(ort[k]["us_per_ped"]), us(torch, k), us(cpp, k)
        rows.append([k.shape, str(k.hidden), str(k.batch), fmt(o), fmt(t), fmt(c), times(ratio(o, c)),
                     times(ratio(t, c)), f"{ort[k]['max_abs_error']:.2g}"])
    return markdown_table(["shape", "H", "batch", "ONNX Runtime µs/ped", "PyTorch µs/ped", "bboxpred µs/ped",
                           "ONNX Runtime / bboxpred", "PyTorch / bboxpred", "ONNX Runtime max box error (m)"], rows)


def us(rows: dict[Key, Any], key: Key) -> float | None:
    """µs per pedestrian of a bboxpred (CppRow) or PyTorch (dict) row, None if absent."""
    r = rows.get(key)
    if r is None:
        return None
    return r.us_per_ped if isinstance(r, CppRow) else float(r["us_per_ped"])


def bf16_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    keys = sorted((k for k in cpp if k.dtype == "bf16" and k.threads == 1 and k.ws == 1), key=sort_key)
    rows = []
    for k in keys:
        f32 = replace(k, dtype="f32")
        b, c, t = cpp[k].us_per_ped, us(cpp, f32), us(torch, f32.torch_key)
        rows.append([k.shape, h_label(k), str(k.batch), fmt(t), fmt(c), fmt(b), times(ratio(t, b)),
                     times(ratio(c, b)), fmt(cpp[k].gflops), fmt(cpp[k].cv_pct)])
    return markdown_table(["shape", "H", "batch", "PyTorch f32 µs/ped", "bboxpred f32 µs/ped",
                           "bboxpred BF16 µs/ped", "PyTorch f32 / BF16", "bboxpred f32 / BF16",
                           "BF16 GFLOP/s", "BF16 cv %"], rows)


# The shapes of bench_pvlstm.cpp's int8 rows, in table order.
INT8_SHAPES = ("o4p4_attr", "o15p60", SHAPE_2D)


def int8_keys(*sets: dict[Key, Any]) -> list[Key]:
    """The 1-thread H = 512 i8 rows of any of `sets` (bboxpred, PyTorch, ONNX Runtime)."""
    return sorted({k for rows in sets for k in rows
                   if k.dtype == "i8" and k.hidden == TARGET_HIDDEN and not k.dynamic and k.threads == 1
                   and k.ws == 1 and k.shape in INT8_SHAPES},
                  key=lambda k: (INT8_SHAPES.index(k.shape), k.batch))


def box_error(row: dict[str, Any] | None, shape: str) -> str:
    """A PyTorch or ONNX Runtime row's max box error against float64, with its unit."""
    if row is None or row.get("max_abs_error") is None:
        return "–"
    return f"{row['max_abs_error']:.2g} {'px' if shape == SHAPE_2D else 'm'}"


def int8_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], ort: dict[Key, dict[str, Any]]) -> list[str]:
    """bboxpred's int8 rows (3D and 2D: give the unsplit row sets) beside bboxpred float
    and BF16, PyTorch dynamic quantization and ONNX Runtime float (and int8 where it
    was exported); "–" where a side lacks the row. Ratios: the other / bboxpred i8."""
    show_ort8 = any(k.dtype == "i8" for k in ort)
    rows = []
    for k in int8_keys(cpp, torch, ort):
        i8, f32, bf16 = us(cpp, k), us(cpp, replace(k, dtype="f32")), us(cpp, replace(k, dtype="bf16"))
        t8, o32, o8 = us(torch, k), us(ort, replace(k, dtype="f32")), us(ort, k)
        row = [k.shape, str(k.batch), fmt(i8), fmt(f32), times(ratio(f32, i8)), times(ratio(bf16, i8)), fmt(t8),
               times(ratio(t8, i8)), fmt(o32), times(ratio(o32, i8))]
        if show_ort8:
            row += [fmt(o8), times(ratio(o8, i8))]
        row += [fmt(cpp[k].cv_pct if k in cpp else None), box_error(torch.get(k), k.shape)]
        if show_ort8:
            row.append(box_error(ort.get(k), k.shape))
        rows.append(row)
    head = ["shape", "batch", "bboxpred i8 µs/ped", "bboxpred f32 µs/ped", "speed-up over f32",
            "speed-up over BF16", "PyTorch int8 µs/ped", "PyTorch int8 / bboxpred i8", "ONNX Runtime f32 µs/ped",
            "ONNX Runtime f32 / bboxpred i8"]
    if show_ort8:
        head += ["ONNX Runtime int8 µs/ped", "ONNX Runtime int8 / bboxpred i8"]
    head += ["bboxpred i8 cv %", "PyTorch int8 max box error"]
    if show_ort8:
        head.append("ONNX Runtime int8 max box error")
    return markdown_table(head, rows)


def int8_products(context: dict[str, Any]) -> str:
    """How the C++ int8 rows multiplied, from the benchmark's bboxpred_int8_products."""
    return {"true": "used AVX512-VNNI products (`vpdpbusd`, int32 accumulation)",
            "false": "did not use VNNI products (this CPU or kernel has none): the same int8 products, "
                     "widened to float"}.get(str(context.get("bboxpred_int8_products")),
                                             "may or may not have used VNNI products (the benchmark's context "
                                             "does not say)")


def ws2_table(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[str]:
    keys = sorted((k for k in cpp if k.ws == 2 and k.threads == 1), key=sort_key)
    rows = []
    for k in keys:
        one = us(cpp, replace(k, ws=1))
        t2 = us(torch, replace(k, dtype="f32", ws=1, threads=2).torch_key)
        w = cpp[k].us_per_ped
        rows.append([k.shape, h_label(k), k.dtype, str(k.batch), fmt(one), fmt(w), times(ratio(w, one)),
                     times(ratio(one, w)), fmt(t2), fmt(cpp[k].cv_pct)])
    return markdown_table(["shape", "H", "type", "batch", "1 thread µs/ped", "ws2 µs/ped",
                           "latency ws2 / 1 thread", "speed-up", "PyTorch f32 2 threads µs/ped", "ws2 cv %"], rows)


def scaling_rows(cpp: dict[Key, CppRow]) -> list[tuple[Key, float | None, float | None]]:
    """(1-thread key, scaling of two batches on two threads, of one call on ws2) at
    batches >= SCALING_MIN_BATCH: 1-thread µs/ped over 2-thread µs/ped."""
    bases = sorted({replace(k, threads=1, ws=1) for k in cpp if (k.threads == 2 or k.ws == 2)
                    and k.batch >= SCALING_MIN_BATCH}, key=sort_key)
    return [(b, ratio(us(cpp, b), us(cpp, replace(b, threads=2))), ratio(us(cpp, b), us(cpp, replace(b, ws=2))))
            for b in bases]


def scaling_table(cpp: dict[Key, CppRow]) -> list[str]:
    rows = [[b.shape, h_label(b), b.dtype, str(b.batch), fmt(us(cpp, b)), fmt(us(cpp, replace(b, threads=2))),
             times(two), fmt(us(cpp, replace(b, ws=2))), times(ws2)] for b, two, ws2 in scaling_rows(cpp)]
    return markdown_table(["shape", "H", "type", "batch", "1 thread µs/ped", "2 batches on 2 threads µs/ped",
                           "scaling", "one call on ws2 µs/ped", "scaling"], rows)


def table_2d(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], ort: dict[Key, dict[str, Any]]) -> list[str]:
    """The 2D shape, one thread: bboxpred float and BF16 weights, PyTorch float32 and
    ONNX Runtime, per batch, with the ratios against bboxpred float (and BF16)."""
    keys = sorted({replace(k, dtype="f32") for k in cpp if k.threads == 1 and k.ws == 1}
                  | {k for k in torch if k.threads == 1 and k.dtype == "f32"}, key=sort_key)
    show_ort = bool(ort)
    rows = []
    for k in keys:
        c, b, t = us(cpp, k), us(cpp, replace(k, dtype="bf16")), us(torch, k.torch_key)
        o = us(ort, k.torch_key) if show_ort else None
        row = [str(k.hidden), str(k.batch), fmt(t), fmt(c), times(ratio(t, c)), fmt(b), times(ratio(t, b)),
               times(ratio(c, b))]
        if show_ort:
            row += [fmt(o), times(ratio(o, c))]
        terr = torch.get(k.torch_key, {}).get("max_abs_error")
        row += [fmt(cpp[k].gflops if k in cpp else None), fmt(cpp[k].pct_peak if k in cpp else None),
                fmt(cpp[k].cv_pct if k in cpp else None), "–" if terr is None else f"{terr:.2g}"]
        rows.append(row)
    head = ["H", "batch", "PyTorch f32 µs/ped", "bboxpred f32 µs/ped", "PyTorch / bboxpred",
            "bboxpred BF16 µs/ped", "PyTorch / BF16", "bboxpred f32 / BF16"]
    if show_ort:
        head += ["ONNX Runtime µs/ped", "ONNX Runtime / bboxpred"]
    head += ["bboxpred GFLOP/s", "% of peak", "bboxpred cv %", "PyTorch f32 max box error (px)"]
    return markdown_table(head, rows)


def int8_text(context: dict[str, Any], torch_docs: list[dict[str, Any]], ort: dict[Key, dict[str, Any]]) -> list[str]:
    """The int8 table's description: how each side quantizes, and how it was checked."""
    bound = context.get("bboxpred_int8_box_tolerance")
    text = ("The float model with its LSTM recurrent weights (`weight_hh`) in int8, one scale per gate row "
            "(`LoadOptions::int8Weights`, `bboxpred --int8`), the hidden state quantized per step and per pedestrian; "
            f"the bboxpred rows {int8_products(context)}"
            + (f"; the library's int8 self-test bound (`PVLSTM::kInt8BoxTolerance`, 3D) is {float(bound):g} m" if bound
               else "") + ". ")
    doc = next((d for d in torch_docs if d.get("quantized_engine")), None)
    if doc is not None:
        tol = doc.get("int8_tolerance", {})
        text += (f"PyTorch int8: `torch.quantization.quantize_dynamic` on the `{doc['quantized_engine']}` quantized "
                 "engine over every `nn.LSTM`, `nn.LSTMCell` and `nn.Linear` (`torch.qint8`, the default dynamic "
                 "qconfig: one weight scale per tensor, input-to-hidden weights and heads too; each layer's input "
                 "quantized per call, one scale over the batch); every row's boxes matched PyTorch float64 within "
                 f"{tol.get('box_m', '?')} m ({tol.get('box_2d_px', '?')} px in 2D) before being timed, the measured "
                 "error is in the table. ")
    else:
        text += "PyTorch int8: not measured in this run. "
    if not ort:
        text += "ONNX Runtime: not measured in this run. "
    else:
        text += "ONNX Runtime f32: the float model of the ONNX Runtime section. "
    if any(k.dtype == "i8" for k in ort):
        text += ("ONNX Runtime int8: `tools/bench_onnx.py`'s `_i8` export, `weight_hh` int8 per gate row as "
                 "bboxpred's, `h` quantized at each step by `DynamicQuantizeLinear` (uint8, one scale over the "
                 "batch) into `MatMulInteger` (ONNX Runtime fuses the chain into its dynamic-quantization kernel), "
                 "checked against PyTorch float64 with PyTorch int8's bounds. ")
    return [text + "Ratios above 1: bboxpred int8 is faster. The int8 targets are judged under Targets; "
            "box errors are in metres (pixels for the 2D shape)."]


# Keys of bench_torch.py accuracy's results, in the table's column order.
ACCURACY_BOX_COLUMNS = ("box_bf16_vs_f32", "box_f32_vs_torch64", "box_bf16_vs_torch64")
ACCURACY_ATTR_COLUMNS = ("attr_bf16_vs_f32", "attr_f32_vs_torch64")


def accuracy_table(acc: list[dict[str, Any]], torch: dict[Key, dict[str, Any]]) -> list[str]:
    rows = []
    for r in acc:
        # The timed PyTorch float32 case holding every track (the largest batch) was
        # checked against the same float64 boxes.
        t32 = [v for k, v in torch.items() if k.dtype == "f32" and k.hidden == r["hidden"] and k.shape == r["shape"]
               and k.threads == 1 and k.batch == r["tracks"]]
        torch32 = t32[0].get("max_abs_error") if t32 else None
        rows.append([r["shape"], str(r["hidden"]), str(r["tracks"]), str(r["horizon"])]
                    + [f"{r[c]:.2g}" if c in r else "–" for c in ACCURACY_BOX_COLUMNS]
                    + ["–" if torch32 is None else f"{torch32:.2g}"]
                    + [f"{r[c]:.2g}" if c in r else "–" for c in ACCURACY_ATTR_COLUMNS])
    return markdown_table(["shape", "H", "tracks", "horizon", "boxes BF16 − float (m)",
                           "boxes float − PyTorch f64 (m)", "boxes BF16 − PyTorch f64 (m)",
                           "boxes PyTorch f32 − f64 (m)", "attributes BF16 − float",
                           "attributes float − PyTorch f64"], rows)


@dataclass
class Process:
    tracks: int
    median_s: float
    min_s: float
    max_s: float
    runs: int
    user_s: float
    system_s: float
    inference_s: float | None  # tracks x the batch-64 us/ped of the model the CLI runs

    @property
    def overhead(self) -> float | None:
        return ratio(self.median_s, self.inference_s)


def load_process(path: str, tracks_csv: str, cpp: dict[Key, CppRow]) -> Process:
    with open(path) as f:
        result = json.load(f)["results"][0]
    with open(tracks_csv, newline="") as f:
        tracks = sum(1 for _ in csv.reader(f)) - 1
    # The CLI runs PVLSTM<float> (hidden size known at run time), one thread, batch 64.
    inference = us(cpp, target_key("f32", 64, dynamic=True))
    t = result["times"]
    return Process(tracks, float(result.get("median", statistics.median(t))), min(t), max(t), len(t),
                   float(result["user"]), float(result["system"]),
                   None if inference is None else tracks * inference * 1e-6)


# Builds of --kernel-run, as the kernels table names them: bench.sh's build directory
# (-march=native) and DIR-generic, configured with -DBBOXPRED_NATIVE=OFF.
BUILDS = {"native": "native (`-march=native`)", "generic": "`BBOXPRED_NATIVE=OFF`"}
KERNEL_COLUMNS = (("f32", 1), ("f32", 64), ("bf16", 1), ("bf16", 64), ("i8", 1), ("i8", 64))
DTYPE_LABELS = {"f32": "float", "bf16": "BF16", "i8": "int8"}


@dataclass
class KernelRun:
    build: str  # a key of BUILDS
    requested: str  # BBOXPRED_KERNEL of the run
    kernel: str  # the kernel float models ran (the `bboxpred_kernel` context)
    rows: dict[Key, CppRow]
    context: dict[str, Any]


def load_kernel_runs(specs: list[list[str]]) -> list[KernelRun]:
    runs = []
    for build, requested, path in specs:
        rows, _, context = load_cpp(path)
        runs.append(KernelRun(build, requested, str(context.get("bboxpred_kernel", "?")), rows, context))
    return runs


def kernel_run(runs: list[KernelRun], build: str, requested: str = "automatic") -> KernelRun | None:
    return next((r for r in runs if r.build == build and r.requested == requested), None)


def kernel_table(runs: list[KernelRun]) -> list[str]:
    native = kernel_run(runs, "native")
    rows = []
    for r in runs:
        cells = [BUILDS.get(r.build, r.build), f"`{r.requested}`", f"`{r.kernel}`"]
        for dtype, batch in KERNEL_COLUMNS:
            v = us(r.rows, target_key(dtype, batch))
            cells += [fmt(v), times(ratio(v, us(native.rows, target_key(dtype, batch)) if native else None))]
        cvs = [c.cv_pct for c in r.rows.values() if c.cv_pct is not None]
        vnni = {"true": "yes", "false": "no"}.get(str(r.context.get("bboxpred_int8_products")), "–")
        rows.append(cells + [vnni, fmt(max(cvs) if cvs else None)])
    head = ["build", "`BBOXPRED_KERNEL`", "kernel"]
    for dtype, batch in KERNEL_COLUMNS:
        head += [f"{DTYPE_LABELS[dtype]} batch {batch} µs/ped", "/ native"]
    return markdown_table(head + ["int8 VNNI products", "max cv %"], rows)


@dataclass
class Target:
    what: str
    measured: str
    met: bool | None  # None: not measured by this run


def at_most(what: str, value: float | None, bound: float, unit: str = " µs") -> Target:
    return Target(f"{what} ≤ {bound:g}{unit}", "–" if value is None else f"{value:.1f}{unit}",
                  None if value is None else value <= bound)


def batch1_target(us_per_ped: float | None, context: dict[str, Any]) -> Target:
    """The batch-1 float target, with the bandwidth it implies: at batch 1 each weight
    is read once per use (2 FLOP), so the call streams flops / 2 floats."""
    t = at_most("float32, batch 1", us_per_ped, F32_BATCH1_US)
    stream = context.get("stream_read_gbs", {})
    if us_per_ped is None:
        return t
    mb = Case("f32", TARGET_HIDDEN, NUSCENES, 1).flops_per_pedestrian() / 2 * 4 * 1e-6
    gbs = mb / us_per_ped * 1e3
    t.measured += f" ({mb:.1f} MB of weights per call: {gbs:.0f} GB/s"
    if 16 in stream:
        t.measured += f", {100 * gbs / stream[16]:.0f} % of `stream_read` over 16 MiB ({stream[16]:.0f} GB/s)"
    t.measured += ")"
    return t


def native_off_targets(runs: list[KernelRun]) -> list[Target]:
    """The BBOXPRED_NATIVE=OFF build against the native one, both on their automatic
    kernel, run next to each other: float and BF16 at batches 1 and 64."""
    native, generic = kernel_run(runs, "native"), kernel_run(runs, "generic")
    out = []
    for dtype, label in (("f32", "float32"), ("bf16", "BF16 weights")):
        what = (f"{label}: `BBOXPRED_NATIVE=OFF` within {100 * (NATIVE_OFF_SLOWDOWN - 1):.0f} % of native at "
                "batches 1 and 64")
        pairs = [(b, us(generic.rows, target_key(dtype, b)) if generic else None,
                  us(native.rows, target_key(dtype, b)) if native else None) for b in (1, 64)]
        if any(g is None or n is None for _, g, n in pairs):
            out.append(Target(what, "–", None))
            continue
        # As a signed percentage: a ratio rounded to 1.10× could be either side of the bound.
        out.append(Target(what, "; ".join(f"batch {b} {fmt(g)} vs {fmt(n)} µs ({100 * (g / n - 1):+.1f} %)"
                                          for b, g, n in pairs),
                          all(g <= NATIVE_OFF_SLOWDOWN * n for _, g, n in pairs)))
    return out


def cliff_targets(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]]) -> list[Target]:
    """The issue's "no cliff" (time per pedestrian from one batch size to the next),
    and, stricter and ours, every 1-thread row faster than PyTorch."""
    series: dict[Key, list[Key]] = {}
    for k in sorted(cpp, key=lambda k: k.batch):
        if k.threads == 1 and k.ws == 1:
            series.setdefault(replace(k, batch=0), []).append(k)
    steps = [(cpp[b].us_per_ped / cpp[a].us_per_ped, b) for ks in series.values() for a, b in zip(ks, ks[1:])]
    # BF16 rows against PyTorch float32: PyTorch has no BF16 weights.
    vs_torch = [(ratio(us(torch, replace(k, dtype="f32" if k.dtype == "bf16" else k.dtype).torch_key),
                       cpp[k].us_per_ped), k) for k in cpp if k.threads == 1 and k.ws == 1]
    vs_torch = [(r, k) for r, k in vs_torch if r is not None]
    if not steps or not vs_torch:
        return [Target("no cliff", "–", None)]
    step, at = max(steps, key=lambda x: x[0])
    slowest, which = min(vs_torch, key=lambda x: x[0])
    return [Target(f"other shapes (H 64 to 512, observe 15 / predict 60, batch 1 to 256): no 1-thread series "
                   f"more than {CLIFF_STEP:g}× slower per pedestrian from one batch size to the next",
                   f"worst step {step:.2f}× (to {describe(at)})", step <= CLIFF_STEP),
            Target("(stricter, not a target) every 1-thread row faster than PyTorch on the same case",
                   f"slowest {slowest:.2f}× ({describe(which)})", slowest >= 1.0)]


# The product instruction of each reduced-precision form, whose peak kernel
# (bench_pvlstm's peak_vnni, peak_dpbf16) bounds its batch-64 rate.
DOT_INSTRUCTIONS = {"i8": "vpdpbusd", "bf16": "vdpbf16ps"}


def roofline(dtype: str, measured_us: float | None, needed_us: float | None, context: dict[str, Any]) -> str:
    """' (the model's operations at X GOP/s, P % of the <instruction> peak; the target
    needs Q %)': how far a batch-64 time is from its product instruction's peak, and
    how far the target asks it to be. Empty without the peak or the times."""
    peak = context.get("dot_peaks", {}).get(dtype)
    if not peak or measured_us is None or needed_us is None:
        return ""
    gops = Case("f32", TARGET_HIDDEN, NUSCENES, 64).flops_per_pedestrian() * 1e-3
    return (f" (the model's operations at {gops / measured_us:.0f} GOP/s, {100 * gops / measured_us / peak:.0f} % "
            f"of the `{DOT_INSTRUCTIONS[dtype]}` peak; the target needs {100 * gops / needed_us / peak:.0f} %)")


def int8_targets(cpp: dict[Key, CppRow], ort: dict[Key, dict[str, Any]], i8_acc: list[dict[str, str]] | None,
                 context: dict[str, Any]) -> list[Target]:
    i8_64, ort_64 = us(cpp, target_key("i8", 64)), us(ort, target_key("f32", 64))
    vs_ort = ratio(ort_64, i8_64)
    bound = at_most("int8 weights, batch 64", i8_64, I8_BATCH64_US)
    bound.measured += roofline("i8", i8_64, I8_BATCH64_US, context)
    return [bound,
            Target(f"int8 weights, batch 64: ≥ {I8_BATCH64_VS_ORT:g}× faster than ONNX Runtime float32",
                   times(vs_ort) + roofline("i8", i8_64, None if ort_64 is None else ort_64 / I8_BATCH64_VS_ORT,
                                            context),
                   None if vs_ort is None else vs_ort >= I8_BATCH64_VS_ORT),
            at_most("int8 weights, batch 1", us(cpp, target_key("i8", 1)), I8_BATCH1_US)] + int8_accuracy_targets(i8_acc)


def vs_ort_targets(cpp: dict[Key, CppRow], ort: dict[Key, dict[str, Any]], context: dict[str, Any]) -> list[Target]:
    """Float and BF16 weights against ONNX Runtime float32 at each of VS_ORT_BATCHES;
    BF16's batch 64 with its distance from the vdpbf16ps peak."""
    out = []
    for dtype, label, bound in (("f32", "float32", F32_VS_ORT), ("bf16", "BF16 weights", BF16_VS_ORT)):
        got = [(b, ratio(us(ort, target_key("f32", b)), us(cpp, target_key(dtype, b)))) for b in VS_ORT_BATCHES]
        ratios = [r for _, r in got if r is not None]
        measured = "; ".join(f"batch {b} {times(r)}" for b, r in got) if ratios else "–"
        if dtype == "bf16" and ratios:
            ort_64 = us(ort, target_key("f32", 64))
            measured += roofline("bf16", us(cpp, target_key("bf16", 64)), None if ort_64 is None else ort_64 / bound,
                                 context)
        out.append(Target(f"{label}: ≥ {bound:g}× faster than ONNX Runtime float32 at batches "
                          + ", ".join(map(str, VS_ORT_BATCHES)), measured,
                          all(r >= bound for r in ratios) if len(ratios) == len(got) else None))
    return out


def load_int8_accuracy(path: str) -> list[dict[str, str]]:
    """The rows of the int8 table of scripts/bf16_accuracy.sh's report, by column name."""
    lines = open(path, encoding="utf-8").read().splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith("## int8 weights"))
        head = next(i for i in range(start, len(lines)) if lines[i].startswith("| weights |"))
    except StopIteration:
        raise ValueError(f"{path}: no int8 table (## int8 weights, then | weights | ...)") from None
    cells = lambda line: [c.strip() for c in line.strip().strip("|").split("|")]  # noqa: E731
    names = cells(lines[head])
    rows = []
    for line in lines[head + 2:]:
        if not line.startswith("|"):
            break
        row = dict(zip(names, cells(line)))
        if len(row) != len(names):
            raise ValueError(f"{path}: int8 table row with {len(row)} of {len(names)} cells: {line}")
        rows.append(row)
    return rows


def int8_accuracy_targets(rows: list[dict[str, str]] | None) -> list[Target]:
    """The issue's int8 accuracy targets over the shipped models' test sets: boxes of the
    3D models (metres) within I8_BOX_ERROR_M of float, and every class head's accuracy
    (the action; the 2D model's crossing intention) within I8_ACCURACY_POINTS."""
    box_what = (f"int8 weights: boxes within {I8_BOX_ERROR_M * 100:g} cm of float on every shipped 3D model's "
                "test set (docs/bf16-accuracy.md)")
    acc_what = (f"int8 weights: action accuracy within {I8_ACCURACY_POINTS:g} points of float on every shipped "
                "model with a class head (2D: crossing intention; docs/bf16-accuracy.md)")
    if not rows:
        return [Target(box_what, "–", None), Target(acc_what, "–", None)]
    name = lambda r: r["weights"].strip("`").rsplit("/", 1)[-1].removesuffix(".safetensors")  # noqa: E731
    boxes = [(float(r["max box difference"].split()[0]), name(r)) for r in rows
             if r["max box difference"].endswith(" m")]
    points = [(abs(float(r["accuracy int8"].rstrip(" %")) - float(r["accuracy float"].rstrip(" %"))), name(r))
              for r in rows if r["accuracy int8"].endswith("%") and r["accuracy float"].endswith("%")]
    out = []
    for what, vals, bound, show in ((box_what, boxes, I8_BOX_ERROR_M, lambda v: f"{v * 100:.1f} cm"),
                                    (acc_what, points, I8_ACCURACY_POINTS, lambda v: f"{v:.2f} points")):
        if not vals:
            out.append(Target(what, "–", None))
            continue
        worst, at = max(vals)
        out.append(Target(what, f"worst {show(worst)} ({at}, {len(vals)} models)", worst <= bound))
    return out


def targets(cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], context: dict[str, Any],
            acc: list[dict[str, Any]] | None, process: Process | None, kernels: list[KernelRun],
            ort: dict[Key, dict[str, Any]] | None = None, i8_acc: list[dict[str, str]] | None = None) -> list[Target]:
    f32_64, f32_1 = us(cpp, target_key("f32", 64)), us(cpp, target_key("f32", 1))
    vs_torch = ratio(us(torch, target_key("f32", 64)), f32_64)
    out = [at_most("float32, batch 64", f32_64, F32_BATCH64_US),
           Target(f"float32, batch 64: ≥ {F32_BATCH64_VS_TORCH:g}× faster than PyTorch float32", times(vs_torch),
                  None if vs_torch is None else vs_torch >= F32_BATCH64_VS_TORCH),
           batch1_target(f32_1, context),
           at_most("BF16 weights, batch 1", us(cpp, target_key("bf16", 1)), BF16_BATCH1_US),
           at_most("BF16 weights, batch 64", us(cpp, target_key("bf16", 64)), BF16_BATCH64_US)]
    out += vs_ort_targets(cpp, ort or {}, context)
    out += int8_targets(cpp, ort or {}, i8_acc, context)
    out += native_off_targets(kernels)
    bound = float(context["bboxpred_bf16_box_tolerance"]) if "bboxpred_bf16_box_tolerance" in context else None
    if acc:
        worst = max(acc, key=lambda r: r["box_bf16_vs_f32"])
        out.append(Target("BF16 accuracy cost measured and documented (max box error against float, within "
                          f"the library's BF16 bound{f' of {bound:g} m' if bound else ''})",
                          f"{worst['box_bf16_vs_f32']:.2g} m (H{worst['hidden']} {worst['shape']})",
                          bound is None or worst["box_bf16_vs_f32"] <= bound))
    else:
        out.append(Target("BF16 accuracy cost measured and documented", "–", None))
    scaling = [r for r in scaling_rows(cpp) if replace(r[0], batch=1) == target_key("f32", 1)]
    for label, pick in (("one call on a 2-thread workspace (ws2)", lambda r: r[2]),
                        ("two batches on two threads", lambda r: r[1])):
        worst = min(((pick(r), r[0].batch) for r in scaling if pick(r) is not None), default=None)
        out.append(Target(f"2 threads, {label}: ≥ {TWO_THREAD_SCALING:g}× the 1-thread throughput at every "
                          f"batch ≥ {SCALING_MIN_BATCH}",
                          "–" if worst is None else f"{worst[0]:.2f}× at worst (batch {worst[1]})",
                          None if worst is None else worst[0] >= TWO_THREAD_SCALING))
    ws2_1 = us(cpp, target_key("f32", 1, ws=2))
    lat = ratio(ws2_1, f32_1)
    out.append(Target("2-thread workspace, batch 1: lower latency than 1 thread",
                      "–" if lat is None else f"{fmt(ws2_1)} µs ({lat:.2f}× of 1 thread)",
                      None if lat is None else lat < 1))
    out += cliff_targets(cpp, torch)
    over = process.overhead if process else None
    tracks = f"{process.tracks} tracks" if process else "its tracks"
    out.append(Target(f"whole `bboxpred predict` over {tracks} within {PROCESS_OVERHEAD:g}× its inference time "
                      "(`PVLSTM<float>`, batch 64)",
                      "–" if over is None else f"{over:.2f}×", None if over is None else over <= PROCESS_OVERHEAD))
    return out


def plot(path: str, cpp: dict[Key, CppRow], torch: dict[Key, dict[str, Any]], caveat: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def series(rows: dict[Key, Any], value: Any, **match: Any) -> tuple[list[int], list[float]]:
        pts = sorted((k.batch, value(v)) for k, v in rows.items()
                     if all(getattr(k, a) == b for a, b in match.items()))
        return [p[0] for p in pts], [p[1] for p in pts]

    cpp_us = lambda r: r.us_per_ped  # noqa: E731
    torch_us = lambda r: r["us_per_ped"]  # noqa: E731
    fig, axes = plt.subplots(1, 3, figsize=(17, 7.5))
    # (label, rows, value, match, line style, marker, colour)
    curves: list[tuple[str, dict[Key, Any], Callable[[Any], float], dict[str, Any], str, str, str]] = [
        ("bboxpred f32", cpp, cpp_us, dict(dtype="f32", dynamic=False, threads=1, ws=1), "-", "o", "C0"),
        ("bboxpred f32, run-time H", cpp, cpp_us, dict(dtype="f32", dynamic=True, threads=1, ws=1), "-", "o", "C2"),
        ("bboxpred f64", cpp, cpp_us, dict(dtype="f64", dynamic=False, threads=1, ws=1), "-", "s", "C0"),
        ("bboxpred BF16 weights", cpp, cpp_us, dict(dtype="bf16", dynamic=False, threads=1, ws=1), "-", "^", "C1"),
        ("bboxpred int8 weights", cpp, cpp_us, dict(dtype="i8", dynamic=False, threads=1, ws=1), "-", "v", "C5"),
        ("bboxpred f32, one call on 2 threads (ws2)", cpp, cpp_us, dict(dtype="f32", dynamic=False, threads=1, ws=2),
         "-.", "o", "C4"),
        ("bboxpred BF16, one call on 2 threads (ws2)", cpp, cpp_us,
         dict(dtype="bf16", dynamic=False, threads=1, ws=2), "-.", "^", "C1"),
        ("bboxpred f32, 2 batches on 2 threads", cpp, cpp_us, dict(dtype="f32", dynamic=False, threads=2, ws=1),
         ":", "o", "C0"),
        ("PyTorch f32, 1 thread", torch, torch_us, dict(dtype="f32", threads=1), "--", "o", "C3"),
        ("PyTorch f64, 1 thread", torch, torch_us, dict(dtype="f64", threads=1), "--", "s", "C3"),
        ("PyTorch dynamic int8, 1 thread", torch, torch_us, dict(dtype="i8", threads=1), "--", "v", "C5"),
        ("PyTorch f32, 2 threads", torch, torch_us, dict(dtype="f32", threads=2), ":", "o", "C3")]
    for ax, shape, title in ((axes[0], "o4p4_attr", "H = 512, observe 4 / predict 4 + attributes"),
                             (axes[1], "o15p60", "H = 512, observe 15 / predict 60")):
        for label, rows, value, match, style, marker, color in curves:
            x, y = series(rows, value, shape=shape, hidden=512, **match)
            if x:
                ax.plot(x, y, style, marker=marker, color=color, label=label)
        ax.set_title(title)
    ax = axes[2]
    for i, h in enumerate(sorted({k.hidden for k in cpp} | {k.hidden for k in torch})):
        for label, rows, value, style, extra in (
                ("bboxpred", cpp, cpp_us, "-", {"dynamic": False, "ws": 1, "dtype": "f32"}),
                ("bboxpred BF16", cpp, cpp_us, "-.", {"dynamic": False, "ws": 1, "dtype": "bf16"}),
                ("PyTorch", torch, torch_us, "--", {"dtype": "f32"})):
            x, y = series(rows, value, shape="o4p4_attr", hidden=h, threads=1, **extra)
            if x:
                ax.plot(x, y, style, marker="o", color=f"C{i}", label=f"{label} H = {h}")
    ax.set_title("1 thread, observe 4 / predict 4 + attributes")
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# Sections other scripts generate into the same file (scripts/bench_python.sh), each
# between its markers: carried over as they are, so that one run does not erase another's.
KEPT_SECTIONS = ("bench_python.py", "replay_report.py")


def kept_sections(path: str) -> str:
    if not os.path.exists(path):
        return ""
    with open(path) as f:
        text = f.read()
    out = []
    for name in KEPT_SECTIONS:
        m = re.search(rf"<!-- {re.escape(name)}: begin -->.*?<!-- {re.escape(name)}: end -->\n?", text, re.S)
        if m:
            out.append(m.group(0).rstrip("\n") + "\n")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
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
    p.add_argument("--int8-accuracy", help="scripts/bf16_accuracy.sh's report (docs/bf16-accuracy.md): "
                                           "the int8 accuracy targets")
    p.add_argument("--process", help="hyperfine --export-json output of the whole-process run")
    p.add_argument("--process-input", help="the tracks CSV that run predicted (for its track count)")
    p.add_argument("--kernel-run", nargs=3, action="append", default=[], metavar=("BUILD", "KERNEL", "JSON"),
                   help=f"bench_pvlstm JSON of the target rows on build BUILD ({', '.join(BUILDS)}) with "
                        "BBOXPRED_KERNEL=KERNEL (repeatable; ratios against native automatic)")
    args = p.parse_args(argv)

    cpp_all, peaks, context = load_cpp(args.cpp)
    torch_all, torch_docs = load_torch(args.torch)
    if not cpp_all:
        p.error(f"{args.cpp}: no pvlstm results")
    cpp, cpp2d = split_2d(cpp_all)
    torch, torch2d = split_2d(torch_all)
    acc: list[dict[str, Any]] | None = None
    if args.accuracy and os.path.exists(args.accuracy):
        with open(args.accuracy) as f:
            acc = json.load(f)["results"]
    process = None
    if args.process:
        if not args.process_input:
            p.error("--process needs --process-input")
        process = load_process(args.process, args.process_input, cpp)
    kernels = load_kernel_runs(args.kernel_run)
    ort_all: dict[Key, dict[str, Any]] = {}
    ort_doc: dict[str, Any] | None = None
    if args.ort and os.path.exists(args.ort):
        ort_all, ort_docs = load_torch([args.ort])
        ort_doc = ort_docs[0]
    ort, ort2d = split_2d(ort_all)
    i8_acc = load_int8_accuracy(args.int8_accuracy) if args.int8_accuracy and os.path.exists(args.int8_accuracy) else None
    load1 = float(args.loadavg_start.split()[0]) if args.loadavg_start else 0.0
    busy = load1 > BUSY_LOADAVG or (args.foreign_cores or 0.0) > BUSY_FOREIGN_CORES
    cpu = lscpu()
    flags = set(cpu.get("Flags", "").split())

    md: list[str] = ["# Benchmarks", "",
                     "Generated by `scripts/bench.sh` through `tools/bench_report.py`: do not edit by hand, rerun "
                     "the script.", ""]
    if busy:
        md += [f"> **Measured while the machine was busy** (one-minute load average {load1:.2f} before the run; "
               f"other processes used {fmt(args.foreign_cores, 2)} cores on average during it). The numbers "
               "are noisy and pessimistic; rerun `scripts/bench.sh` on a quiet machine.", ""]
    if args.quick:
        md += ["> **Quick run** (`--quick`): short repetitions, for checking the pipeline, not for quoting.", ""]

    status = {True: "met", False: "**not met**", None: "not measured"}
    md += ["## Targets", "",
           f"The project's performance targets, judged on this run (per pedestrian, one thread, H = {TARGET_HIDDEN}, "
           f"`{TARGET_SHAPE}`, `PVLSTM<float, {TARGET_HIDDEN}>` unless said otherwise; sections below give "
           "the numbers each is computed from).", ""]
    md += markdown_table(["target", "measured", "status"],
                         ([t.what, t.measured, status[t.met]]
                          for t in targets(cpp, torch, context, acc, process, kernels, ort, i8_acc)))
    md.append("")

    run = [f"- date: {args.started or dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}",
           f"- command: `{args.command or '(not given)'}`"]
    run += [f"  - `{d}`" for d in args.detail]
    if args.revision:
        run.append(f"- source: {args.revision}")
    run.append(f"- load: `/proc/loadavg` before the run `{args.loadavg_start or '?'}`; other processes' CPU "
               f"during the run {fmt(args.foreign_cores, 2)} cores (flagged busy above load {BUSY_LOADAVG} "
               f"or {BUSY_FOREIGN_CORES} cores)")
    machine = [f"- CPU: {cpu.get('Model name', '?')}, {cpu.get('CPU(s)', '?')} logical CPUs "
               f"({cpu.get('Socket(s)', '?')} socket × {cpu.get('Core(s) per socket', '?')} cores × "
               f"{cpu.get('Thread(s) per core', '?')} threads), {context.get('mhz_per_cpu', '?')} MHz nominal",
               "- flags: " + ", ".join(f"{f} {'yes' if f in flags else 'no'}" for f in FLAGS_OF_INTEREST)]
    if args.build:
        machine.append(f"- C++ build: {args.build}")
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
                       f"`torch.__config__.show()`, BLAS library loaded: `{doc['blas_loaded']}`; CPU capability "
                       f"{capability.group(1) if capability else '?'}; environment {env or '(none)'}"
                       + (f" ({', '.join(f'`{v}`' for v in unset)} unset)" if unset else ""))
        machine.append("- OpenBLAS kernels (`openblas_get_corename`): "
                       + (f"`{core}`" if core else "no OpenBLAS loaded") + "; "
                       "PyTorch's boxes matched each weights file's float64 self-test (max abs error "
                       + ", ".join(f"{k} {v:.2g}" for k, v in doc.get("selftest_max_abs_error", {}).items())
                       + " m) and every timed case matched PyTorch float64 before being timed")
    md += ["## Run", ""] + run + ["", "## Machine", ""] + machine
    md += ["", "## Peak", "",
           "`1 thread`, `2 threads`: throughput of the `peak_fma` kernel (16 independent FMA chains on "
           "Eigen packets) over its benchmark run. `peak used`: the per-core value `% of peak` divides by "
           "(times the threads), `BBOXPRED_PEAK_GFLOPS` when set, else the best sample of the same kernel "
           "at start-up (interference only slows it down, so the best sample is the closest to the "
           "hardware's).", "",
           "| kernel | 1 thread GFLOP/s | 2 threads GFLOP/s | peak used (per core) |", "|---|---|---|---|"]
    used = {k.dtype: v.peak for k, v in cpp.items()}
    for dtype in ("f32", "f64"):
        md.append(f"| {dtype} | {fmt(peaks.get((dtype, 1)))} | {fmt(peaks.get((dtype, 2)))} | "
                  f"{fmt(used.get(dtype))} |")
    dots = context.get("dot_peaks", {})
    if dots:
        md += ["", "Reduced precision, one thread: " + ", ".join(
            f"`{DOT_INSTRUCTIONS[d]}` {fmt(v)} GOP/s" for d, v in sorted(dots.items()))
            + " (the `peak_vnni` and `peak_dpbf16` kernels: 24 independent chains of the instruction, a "
            "multiply-add counted as 2 operations, as GFLOP/s counts the model's). The int8 and BF16 "
            "targets quote the share of it their batch-64 times reach."]
    stream = context.get("stream_read_gbs", {})
    if stream:
        md += ["", "Memory: `stream_read` sums a float buffer (huge-page offered, like the packed weights) "
               "over and over, one thread: " + ", ".join(f"{mib} MiB {fmt(v)} GB/s" for mib, v in sorted(stream.items()))
               + ". At batch 1 the forward pass reads every weight once per step, so this bounds it: "
               "16 MiB is about the float weights of the H = 512 model."]

    md += ["", "## Latency per pedestrian", "",
           "µs/ped is wall time divided by the pedestrians processed; `PyTorch / bboxpred` above 1 means "
           "bboxpred is faster. GFLOP/s counts the LSTM gate products (`PVLSTM::flopsPerPedestrian`: "
           f"{Case('f32', 512, NUSCENES, 1).flops_per_pedestrian() * 1e-6:.1f} MFLOP per pedestrian at H = 512, observe 4 / "
           "predict 4 + attributes). Both sides run "
           "the same weights file and the same input tracks; the C++ loader checks the file's PyTorch "
           "self-test. bboxpred: " + (f"median of {context['repetitions']} repetitions"
                                      if context["repetitions"] > 1 else "a single Google Benchmark run")
           + "; PyTorch: the median of repeated samples after a warm-up, under `torch.inference_mode()`.", ""]
    # PyTorch's GFLOP/s uses bench_torch.py's copy of the FLOP count: check it still
    # agrees with the C++ counters (GFLOP/s x us/ped = FLOP per pedestrian x 1e-3, for
    # one run: an odd number of repetitions, whose median is one of them).
    for k, c in cpp_all.items() if context["repetitions"] % 2 else ():
        want = Case(k.dtype, k.hidden, SHAPES_BY_NAME[k.shape], k.batch).flops_per_pedestrian()
        if abs(c.gflops * c.us_per_ped * 1e3 - want) > 1e-4 * want:
            md += [f"> **FLOP counts differ**: {k} has {c.gflops * c.us_per_ped * 1e3:.4g} FLOP per pedestrian "
                   f"in C++, {want:.4g} in tools/bench_torch.py; the PyTorch GFLOP/s column is off.", ""]
            break
    for name, message in context["errors"].items():
        md += [f"> **{name} failed**: {message}", ""]
    keys = sorted(set(cpp) | set(torch), key=sort_key)
    one = [k for k in keys if k.threads == 1 and k.ws == 1 and k.dtype not in ("bf16", "i8")]
    two = [k for k in keys if k.threads == 2]
    md += ["Shapes: " + "; ".join(f"`{k}` {v}" for k, v in SHAPES.items()) + ". `run-time`: "
           "`PVLSTM<float>` (hidden size known at run time), the other rows `PVLSTM<float, H>`.", ""]
    md += ["### 1 thread", ""] + table(one, cpp, torch)
    if any(k.dtype == "bf16" for k in cpp):
        md += ["", "### BF16 weights, 1 thread", "",
               "The float model with its LSTM weights held in BF16 (`LoadOptions::bf16Weights`); speed-ups "
               "against PyTorch float32 and against bboxpred float32 on the same shape and batch (above 1: "
               "BF16 is faster). Its accuracy cost is measured below.", ""]
        md += bf16_table(cpp, torch)
    if int8_keys(cpp_all, torch_all, ort_all):
        md += ["", "### int8 weights, 1 thread", ""] + int8_text(context, torch_docs, ort_all) + [""]
        md += int8_table(cpp_all, torch_all, ort_all)
    if any(k.ws == 2 for k in cpp):
        md += ["", "### 2 threads on one call (2-thread workspace)", "",
               "One `predict()` call on `makeWorkspace(batch, 2)`: the helper thread takes half of a batch, "
               "or, below 12 pedestrians, one encoder and one decoder; µs/ped is wall time per call / batch. "
               "Latency ratio against the 1-thread row of the same model (below 1: ws2 is faster).", ""]
        md += ws2_table(cpp, torch)
    if two:
        md += ["", "### 2 threads, two batches at once", "",
               "bboxpred: two threads each predicting their own batch at once (throughput of both cores); "
               "PyTorch: one batch with `torch.set_num_threads(2)` (intra-op parallelism).", ""]
        md += table(two, cpp, torch)
    if scaling_rows(cpp):
        md += ["", "### 2-thread throughput scaling", "",
               f"1-thread µs/ped over 2-thread µs/ped at batches ≥ {SCALING_MIN_BATCH} (2.00× is perfect "
               "scaling over two cores).", ""]
        md += scaling_table(cpp)
    if ort_doc is not None:
        md += ["", "### ONNX Runtime", "",
               f"ONNX Runtime {ort_doc['onnxruntime_version']} (npm's `onnxruntime-node`, CPU provider, under Node.js "
               f"{ort_doc['node_version']}), one thread (`intraOpNumThreads: 1`, all graph optimisations) on the same "
               "model exported by `torch.onnx.export` (opset 14, `tools/bench_onnx.py`), the same weights and tracks: "
               "the runtime a PyTorch model deployed in C++ is most often exported to. Timed as PyTorch is (the median "
               "of repeated samples after a warm-up); every row's boxes matched PyTorch float64 before being timed, "
               "and the weights file's self-test matched to "
               f"{ort_doc['selftest_max_abs_error']:.2g} m. `ONNX Runtime / bboxpred` above 1 means bboxpred is "
               "faster.", ""]
        md += ort_table(ort, cpp, torch)
    md += ["", f"### 2D task (`{SHAPE_2D}`), 1 thread", ""]
    if cpp2d or torch2d:
        doc2d = next((d for d in torch_docs if d.get("selftest_max_abs_error_2d_px")), None)
        checks = ("; PyTorch's boxes matched the file's float64 self-test (max abs error "
                  + ", ".join(f"{k} {v:.2g}" for k, v in doc2d["selftest_max_abs_error_2d_px"].items())
                  + " px) and its crossing probabilities within 1e-4" if doc2d else "")
        if ort_doc is not None and ort_doc.get("selftest_max_abs_error_2d_px") is not None:
            checks += f"; ONNX Runtime's self-test boxes to {ort_doc['selftest_max_abs_error_2d_px']:.2g} px"
        md += [f"The public code's 2D task on JAAD's shape (`2D_bounding_box-intention`): boxes (x, y, w, h) in "
               "pixels, observe 16 / predict 16, the speed decoder's hardtanh(±100) velocities fed back, the crossing "
               "decoder (softmax(relu(fc_crossing(h))), relu(pos_embedding(h)) fed back), x and y clamped to "
               "1920 × 1080. "
               f"{Case('f32', 512, JAAD, 1).flops_per_pedestrian() * 1e-6:.1f} MFLOP per pedestrian at H = 512 "
               f"(63 LSTM steps of 4-wide inputs). Weights: `{context.get('bboxpred_weights_2d', '?')}` (seeded "
               "PyTorch default initialisation, exported with its self-test, which the C++ loader checks), the "
               "same tracks for every side (`observed2d_o16` of the inputs file). PyTorch: the public module's 2D "
               "forward, eager, float32, one thread, timed as above; every row's boxes matched PyTorch float64 "
               "within 1e-2 px per predicted step and its crossing probabilities within 1e-4 before being timed"
               + checks + ". `PyTorch / bboxpred` above 1 means bboxpred is faster; BF16: "
               "`LoadOptions::bf16Weights`.", ""]
        md += table_2d(cpp2d, torch2d, ort2d)
    else:
        md += ["Not measured in this run (no `" + SHAPE_2D + "` rows)."]
    md += ["", "## Kernels and instruction sets", ""]
    if kernels:
        reps = max(r.context["repetitions"] for r in kernels)
        md += [f"The target rows (one thread, H = {TARGET_HIDDEN}, `{TARGET_SHAPE}`, `PVLSTM<float, "
               f"{TARGET_HIDDEN}>` with float, BF16 and int8 weights, batches 1 and 64) on each build and kernel: "
               "the native build of the tables above, and the same sources configured with "
               "`-DBBOXPRED_NATIVE=OFF` (same compiler and flags without `-march=native`: an SSE2 baseline, "
               "float models on the kernel chosen at run time, or the one `BBOXPRED_KERNEL` forces; "
               "`baseline` is the build's own SSE2 code through Eigen). `kernel`: the kernel float models ran "
               "(the benchmark's `bboxpred_kernel` context); in the native build `automatic` runs that build's "
               "own code, compiled for `-march=native` (named after its instruction set), not the run-time "
               "kernels. Each row is one `bench_pvlstm` process with the "
               "main run's Google Benchmark arguments (median of "
               f"{reps} repetitions), all run one after the other right after the main run, so that the ratios "
               "compare neighbouring runs (the native row repeats the main tables' rows). `/ native`: µs/ped "
               "over the native automatic row's (above 1: slower).", ""]
        for r in kernels:
            for name, message in r.context["errors"].items():
                md += [f"> **{name} failed** ({r.build}, `BBOXPRED_KERNEL={r.requested}`): {message}", ""]
        md += kernel_table(kernels)
    else:
        md += ["Not measured in this run (no `--kernel-run` files)."]
    md += ["", "## Accuracy of BF16 weights", ""]
    if acc:
        bound = context.get("bboxpred_bf16_box_tolerance")
        md += ["Max abs differences over every box coordinate (metres) and attribute probability of "
               "`bboxpred predict`, with and without `--bf16`, on the benchmark's tracks "
               "(`tracks_h<H>_<shape>.csv` of `tools/bench_torch.py make-data`, whose future_bounding_box is "
               "PyTorch float64's prediction from the same weights, so `bboxpred evaluate --predictions` "
               "reads them too). `PyTorch f32 − f64`: the timed PyTorch float32 run on the same tracks. "
               + (f"The library's BF16 self-test bound (`PVLSTM::kBf16BoxTolerance`) is {float(bound):g} m."
                  if bound else ""), ""]
        md += accuracy_table(acc, torch)
        md += ["", "Commands:", ""] + [f"- `{c}`" for r in acc for c in r["commands"]]
    else:
        md += ["Not measured in this run (no `--accuracy` file)."]
    md += ["", "## Whole process", ""]
    if process:
        md += [f"`bboxpred predict` over {process.tracks} tracks of 4 boxes, H = {TARGET_HIDDEN}, batch 64, "
               "one thread, as a whole process (hyperfine, after a warm-up run): loading with the self-test, "
               "reading the CSV, predicting, writing the CSV. Inference time: the tracks × the Google "
               f"Benchmark µs/ped of `pvlstm/f32/H{TARGET_HIDDEN}dyn/{TARGET_SHAPE}/batch:64` (the CLI runs "
               "`PVLSTM<float>`, the hidden size known at run time).", ""]
        md += markdown_table(["tracks", "runs", "median s", "min s", "max s", "user s", "system s",
                              "inference s", "whole / inference"],
                             [[str(process.tracks), str(process.runs), f"{process.median_s:.3f}",
                               f"{process.min_s:.3f}", f"{process.max_s:.3f}", f"{process.user_s:.3f}",
                               f"{process.system_s:.3f}",
                               "–" if process.inference_s is None else f"{process.inference_s:.3f}",
                               times(process.overhead)]])
    else:
        md += ["Not measured in this run (no hyperfine result)."]
    md += ["", f"![latency per pedestrian against batch size]({os.path.basename(args.plot)})", ""]

    os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
    kept = kept_sections(args.md)
    with open(args.md, "w") as f:
        f.write("\n".join(md) + "\n" + ("\n" + kept if kept else ""))
    caveats = (["measured on a BUSY machine, noisy"] if busy else []) + (["quick run"] if args.quick else [])
    plot(args.plot, cpp, torch, ", ".join(caveats))
    print(f"wrote {args.md} and {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
