#!/usr/bin/python3
"""Merge bench/bench_pvlstm.cpp's Google Benchmark JSON and tools/bench_torch.py's
JSON into docs/benchmarks.md and its latency plot. Run by scripts/bench.sh, which
passes the machine-load readings and the command it ran.

Example:
  /usr/bin/python3 tools/bench_report.py --cpp cpp.json --torch torch1.json --torch torch2.json \\
      --command "scripts/bench.sh" --md docs/benchmarks.md --plot docs/benchmarks_latency.png
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_torch import LONG, NUSCENES, Case  # noqa: E402

# Above these the run is flagged as made on a busy machine: the one-minute load
# average before the run, and the CPU (in cores) that other processes used during it.
BUSY_LOADAVG = 0.5
BUSY_FOREIGN_CORES = 0.1
FLAGS_OF_INTEREST = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_tile")
NAME = re.compile(r"^pvlstm/(?P<dtype>f32|f64)/H(?P<hidden>\d+)(?P<dyn>dyn)?/(?P<shape>\w+)/batch:(?P<batch>\d+)")
SHAPES = {"o4p4_attr": "observe 4, predict 4, attribute head (the paper's nuScenes setting)",
          "o15p60": "observe 15, predict 60, no attribute head"}


@dataclass(frozen=True)
class Key:
    dtype: str
    hidden: int
    dynamic: bool
    shape: str
    batch: int
    threads: int

    @property
    def torch_key(self) -> Key:
        """PyTorch has no compile-time sizes: the run-time-size row compares with the same model."""
        return Key(self.dtype, self.hidden, False, self.shape, self.batch, self.threads)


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
        peak = re.match(r"^peak_fma/(f32|f64)/", run_name)
        if peak:
            peaks[(peak.group(1), int(b["threads"]))] = float(b["GFLOP/s"])
            continue
        m = NAME.match(run_name)
        if not m:
            continue
        key = Key(m["dtype"], int(m["hidden"]), bool(m["dyn"]), m["shape"], int(m["batch"]), int(b["threads"]))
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


def sort_key(k: Key) -> tuple[Any, ...]:
    return (k.threads, list(SHAPES).index(k.shape) if k.shape in SHAPES else 9, k.dtype, k.hidden, k.dynamic,
            k.batch)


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
    fig, axes = plt.subplots(1, 3, figsize=(16, 6.5))
    for ax, shape, title in ((axes[0], "o4p4_attr", "H = 512, observe 4 / predict 4 + attributes"),
                             (axes[1], "o15p60", "H = 512, observe 15 / predict 60")):
        for threads, style in ((1, "-"), (2, ":")):
            for label, rows, value, extra, color in (
                    ("bboxpred", cpp, cpp_us, {"dynamic": False}, "C0"),
                    ("bboxpred, run-time H", cpp, cpp_us, {"dynamic": True}, "C2"),
                    ("PyTorch", torch, torch_us, {}, "C3")):
                for dtype, marker in (("f32", "o"), ("f64", "s")):
                    x, y = series(rows, value, shape=shape, hidden=512, threads=threads, dtype=dtype, **extra)
                    if x:
                        ax.plot(x, y, style, marker=marker, color=color,
                                label=f"{label} {dtype}, {threads} thread{'s' if threads > 1 else ''}")
        ax.set_title(title)
    ax = axes[2]
    for i, h in enumerate(sorted({k.hidden for k in cpp} | {k.hidden for k in torch})):
        for label, rows, value, style, extra in (("bboxpred", cpp, cpp_us, "-", {"dynamic": False}),
                                                 ("PyTorch", torch, torch_us, "--", {})):
            x, y = series(rows, value, shape="o4p4_attr", hidden=h, threads=1, dtype="f32", **extra)
            if x:
                ax.plot(x, y, style, marker="o", color=f"C{i}", label=f"{label} H = {h}")
    ax.set_title("f32, 1 thread, observe 4 / predict 4 + attributes")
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
    args = p.parse_args(argv)

    cpp, peaks, context = load_cpp(args.cpp)
    torch, torch_docs = load_torch(args.torch)
    if not cpp:
        p.error(f"{args.cpp}: no pvlstm results")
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
        machine.append(f"- PyTorch {doc['torch_version']}: `BLAS_INFO={blas.group(1) if blas else '?'}` in "
                       f"`torch.__config__.show()`, BLAS library loaded: `{doc['blas_loaded']}`; CPU capability "
                       f"{capability.group(1) if capability else '?'}; environment {env or '(none)'}")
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
    for k, c in cpp.items() if context["repetitions"] % 2 else ():
        want = Case(k.dtype, k.hidden, NUSCENES if k.shape == NUSCENES.name else LONG, k.batch).flops_per_pedestrian()
        if abs(c.gflops * c.us_per_ped * 1e3 - want) > 1e-4 * want:
            md += [f"> **FLOP counts differ**: {k} has {c.gflops * c.us_per_ped * 1e3:.4g} FLOP per pedestrian "
                   f"in C++, {want:.4g} in tools/bench_torch.py; the PyTorch GFLOP/s column is off.", ""]
            break
    for name, message in context["errors"].items():
        md += [f"> **{name} failed**: {message}", ""]
    keys = sorted(set(cpp) | set(torch), key=sort_key)
    one = [k for k in keys if k.threads == 1]
    two = [k for k in keys if k.threads == 2]
    md += ["Shapes: " + "; ".join(f"`{k}` {v}" for k, v in SHAPES.items()) + ". `run-time`: "
           "`PVLSTM<float>` (hidden size known at run time), the other rows `PVLSTM<float, H>`.", ""]
    md += ["### 1 thread", ""] + table(one, cpp, torch)
    if two:
        md += ["", "### 2 threads", "",
               "bboxpred: two threads each predicting their own batch at once (throughput of both cores); "
               "PyTorch: one batch with `torch.set_num_threads(2)` (intra-op parallelism).", ""]
        md += table(two, cpp, torch)
    md += ["", f"![latency per pedestrian against batch size]({os.path.basename(args.plot)})", ""]

    os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
    with open(args.md, "w") as f:
        f.write("\n".join(md) + "\n")
    caveats = (["measured on a BUSY machine, noisy"] if busy else []) + (["quick run"] if args.quick else [])
    plot(args.plot, cpp, torch, ", ".join(caveats))
    print(f"wrote {args.md} and {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
