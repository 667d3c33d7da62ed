"""The performance targets of docs/benchmarks.md judged on a run: the thresholds are
targets.toml's [bench] table, the rows and loaders bench_report.py's; bench_report
formats what this returns (Target: what, measured, met)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import report_md
from bench_report import (TARGET_HIDDEN, CppRow, Key, KernelRun, Process, describe, fmt, kernel_rows,
                          scaling_rows, target_key, us)
from bench_torch import NUSCENES, Case
from report_md import ratio, times


def goal(name: str) -> Any:
    """A [bench] target; read at each use so that BBOXPRED_TARGETS can name another file."""
    return report_md.targets("bench")[name]


@dataclass
class Target:
    what: str
    measured: str
    met: bool | None  # None: not measured by this run


def at_most(what: str, value: float | None, bound: float, unit: str = " µs") -> Target:
    return Target(f"{what} ≤ {bound:g}{unit}", "–" if value is None else f"{value:.1f}{unit}",
                  None if value is None else value <= bound)


def faster(what: str, than: str, r: float | None, bound: float, roof: str = "") -> Target:
    """Speed-up r of at least bound over `than`."""
    return Target(f"{what}: ≥ {bound:g}× faster than {than}", times(r) + roof,
                  None if r is None else r >= bound)


def batch1_target(us_per_ped: float | None, context: dict[str, Any]) -> Target:
    """The batch-1 float target, with the bandwidth it implies: at batch 1 each weight
    is read once per use (2 FLOP), so the call streams flops / 2 floats."""
    t = at_most("float32, batch 1", us_per_ped, goal('f32_batch1_us'))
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
    native, generic = kernel_rows(runs, "native"), kernel_rows(runs, "generic")
    out = []
    for dtype, label in (("f32", "float32"), ("bf16", "BF16 weights")):
        what = (f"{label}: `BBOXPRED_NATIVE=OFF` within {100 * (goal('native_off_slowdown') - 1):.0f} % of native at "
                "batches 1 and 64")
        pairs = [(b, us(generic, target_key(dtype, b)), us(native, target_key(dtype, b))) for b in (1, 64)]
        if any(g is None or n is None for _, g, n in pairs):
            out.append(Target(what, "–", None))
            continue
        # As a signed percentage: a ratio rounded to 1.10× could be either side of the bound.
        out.append(Target(what, "; ".join(f"batch {b} {fmt(g)} vs {fmt(n)} µs ({100 * (g / n - 1):+.1f} %)"
                                          for b, g, n in pairs),
                          all(g <= goal('native_off_slowdown') * n for _, g, n in pairs)))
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
                   f"more than {goal('cliff_step'):g}× slower per pedestrian from one batch size to the next",
                   f"worst step {step:.2f}× (to {describe(at)})", step <= goal('cliff_step')),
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
    bound = at_most("int8 weights, batch 64", i8_64, goal('i8_batch64_us'))
    bound.measured += roofline("i8", i8_64, goal('i8_batch64_us'), context)
    return [bound,
            faster("int8 weights, batch 64", "ONNX Runtime float32", vs_ort, goal('i8_batch64_vs_ort'),
                   roofline("i8", i8_64, ratio(ort_64, goal('i8_batch64_vs_ort')), context)),
            at_most("int8 weights, batch 1", us(cpp, target_key("i8", 1)), goal('i8_batch1_us'))
            ] + int8_accuracy_targets(i8_acc)


def vs_ort_targets(cpp: dict[Key, CppRow], ort: dict[Key, dict[str, Any]], context: dict[str, Any]) -> list[Target]:
    """Float and BF16 weights against ONNX Runtime float32 at each of targets.toml's vs_ort_batches;
    BF16's batch 64 with its distance from the vdpbf16ps peak."""
    out = []
    for dtype, label, bound in (("f32", "float32", goal('f32_vs_ort')), ("bf16", "BF16 weights", goal('bf16_vs_ort'))):
        got = [(b, ratio(us(ort, target_key("f32", b)), us(cpp, target_key(dtype, b)))) for b in goal('vs_ort_batches')]
        ratios = [r for _, r in got if r is not None]
        measured = "; ".join(f"batch {b} {times(r)}" for b, r in got) if ratios else "–"
        if dtype == "bf16" and ratios:
            measured += roofline("bf16", us(cpp, target_key("bf16", 64)),
                                 ratio(us(ort, target_key("f32", 64)), bound), context)
        out.append(Target(f"{label}: ≥ {bound:g}× faster than ONNX Runtime float32 at batches "
                          + ", ".join(map(str, goal('vs_ort_batches'))), measured,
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
    3D models (metres) within i8_box_error_m of float, and every class head's accuracy
    (the action; the 2D model's crossing intention) within i8_accuracy_points (targets.toml)."""
    box_what = (f"int8 weights: boxes within {goal('i8_box_error_m') * 100:g} cm of float on every shipped 3D model's "
                "test set (docs/bf16-accuracy.md)")
    acc_what = (f"int8 weights: action accuracy within {goal('i8_accuracy_points'):g} points of float on every shipped "
                "model with a class head (2D: crossing intention; docs/bf16-accuracy.md)")
    if not rows:
        return [Target(box_what, "–", None), Target(acc_what, "–", None)]
    name = lambda r: r["weights"].strip("`").rsplit("/", 1)[-1].removesuffix(".safetensors")  # noqa: E731
    boxes = [(float(r["max box difference"].split()[0]), name(r)) for r in rows
             if r["max box difference"].endswith(" m")]
    points = [(abs(float(r["accuracy int8"].rstrip(" %")) - float(r["accuracy float"].rstrip(" %"))), name(r))
              for r in rows if r["accuracy int8"].endswith("%") and r["accuracy float"].endswith("%")]
    out = []
    for what, vals, bound, show in ((box_what, boxes, goal('i8_box_error_m'), lambda v: f"{v * 100:.1f} cm"),
                                    (acc_what, points, goal('i8_accuracy_points'), lambda v: f"{v:.2f} points")):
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
    out = [at_most("float32, batch 64", f32_64, goal('f32_batch64_us')),
           faster("float32, batch 64", "PyTorch float32", vs_torch, goal('f32_batch64_vs_torch')),
           batch1_target(f32_1, context),
           at_most("BF16 weights, batch 1", us(cpp, target_key("bf16", 1)), goal('bf16_batch1_us')),
           at_most("BF16 weights, batch 64", us(cpp, target_key("bf16", 64)), goal('bf16_batch64_us'))]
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
        out.append(Target(f"2 threads, {label}: ≥ {goal('two_thread_scaling'):g}× the 1-thread throughput at every "
                          f"batch ≥ {goal('scaling_min_batch')}",
                          "–" if worst is None else f"{worst[0]:.2f}× at worst (batch {worst[1]})",
                          None if worst is None else worst[0] >= goal('two_thread_scaling')))
    ws2_1 = us(cpp, target_key("f32", 1, ws=2))
    lat = ratio(ws2_1, f32_1)
    out.append(Target("2-thread workspace, batch 1: lower latency than 1 thread",
                      "–" if lat is None else f"{fmt(ws2_1)} µs ({lat:.2f}× of 1 thread)",
                      None if lat is None else lat < 1))
    out += cliff_targets(cpp, torch)
    over = process.overhead if process else None
    tracks = f"{process.tracks} tracks" if process else "its tracks"
    out.append(Target(f"whole `bboxpred predict` over {tracks} within {goal('process_overhead'):g}× its inference time "
                      "(`PVLSTM<float>`, batch 64)",
                      "–" if over is None else f"{over:.2f}×", None if over is None else over <= goal('process_overhead')))
    return out

