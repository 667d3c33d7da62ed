#!/usr/bin/python3
"""Times the Python module bboxpred against the NumPy metrics reference, the C++
program and PyTorch, in one run, and writes the "From Python" section of
docs/benchmarks.md (between its markers): bboxpred.metrics on 10^6 box pairs against
tools/metrics_ref.py (pooled and batch_mean=100), multimodal_metrics against
tools/multimodal_ref.py, and PVLSTM.predict (float32, H = 512, o4p4 with attributes,
bench_torch.py's weights) at batches 1 and 64 against `bboxpred bench` (each --cli) and
tools/bench_torch.py run, median of ~0.2 s samples of repeated calls. Run by
scripts/bench_python.sh, which builds what it needs.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from typing import Any, Callable

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import metrics_ref  # noqa: E402
import multimodal_ref  # noqa: E402
import report_md  # noqa: E402
from report_md import table  # noqa: E402

import bboxpred  # noqa: E402

BEGIN, END = "<!-- bench_python.py: begin -->", "<!-- bench_python.py: end -->"
OPENBLAS = "/usr/lib/x86_64-linux-gnu/openblas-pthread"
TORCH_FILTER = "^pvlstm/f32/H512/o4p4_attr/batch:(1|64)$"
ROUNDS = 3  # alternations of Python and --cli (medians)


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return f.read().strip()


def median_time(f: Callable[[], Any], seconds: float, sample: float = 0.2) -> float:
    """Median over samples of ~`sample` s of the seconds per call of f (after a warm-up)."""
    f()
    samples = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(samples) < 3:
        calls, t0 = 0, time.perf_counter()
        while True:
            f()
            calls += 1
            if time.perf_counter() - t0 >= sample:
                break
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def compare(what: str, ours: Callable[[], Any], ref: Callable[[], Any], keys: tuple[str, ...], bound: float,
            seconds: float) -> dict[str, Any]:
    """Both timed, once their `keys` agree within `bound` relative."""
    a, b = ours(), ref()
    worst = max(abs(a[k] - b[k]) / abs(b[k]) for k in keys)
    if not worst <= bound:
        raise SystemExit(f"{what}: bboxpred and the reference differ by {worst:.3g} relative")
    return {"bboxpred_s": median_time(ours, seconds), "numpy_s": median_time(ref, seconds),
            "max_rel_difference": worst}


def bench_metrics(pairs: int, horizon: int, seconds: float) -> dict[str, Any]:
    data = metrics_ref.random_data(np.random.default_rng(0), pairs // horizon, horizon, 4)
    pred, true = data["predicted_bounding_box"], data["future_bounding_box"]
    keys = ("ade", "fde", "aiou", "fiou")
    return {"pairs": pred.shape[0] * horizon, "tracks": pred.shape[0], "horizon": horizon,
            "pooled": compare("metrics pooled", lambda: bboxpred.metrics(pred, true),
                              lambda: metrics_ref.metrics(pred, true), keys, 1e-12, seconds),
            "batch_mean=100": compare("metrics batch_mean=100",
                                      lambda: bboxpred.metrics(pred, true, batch_mean=100),
                                      lambda: metrics_ref.batch_mean(pred, true, 100), keys, 1e-12, seconds)}


def bench_multimodal(seconds: float, tracks: int = 20000, modes: int = 6, horizon: int = 12) -> dict[str, Any]:
    """bboxpred.multimodal_metrics against tools/multimodal_ref.py on K-mode predictions with probabilities."""
    rng = np.random.default_rng(1)
    true = rng.normal(0, 3, (tracks, horizon, 6))
    pred = true[:, None] + rng.normal(0, 1, (tracks, modes, horizon, 6))
    probs = rng.dirichlet(np.ones(modes), tracks)
    return {"tracks": tracks, "modes": modes, "horizon": horizon,
            **compare("multimodal", lambda: bboxpred.multimodal_metrics(pred, true, probs),
                      lambda: multimodal_ref.multimodal_metrics(pred, true, probs),
                      ("min_ade", "min_fde", "ade_of_min_fde", "brier_min_fde"), 1e-9, seconds)}


def bench_inputs(batch: int, observe: int) -> np.ndarray:
    """`bboxpred bench`'s tracks, [batch, observe, 6] float32."""
    n = np.arange(batch, dtype=np.float32)[:, None]
    t = np.arange(observe, dtype=np.float32)[None, :]
    obs = np.empty((batch, observe, 6), dtype=np.float32)
    obs[..., 0] = np.float32(0.1) * (n % 7) + np.float32(0.3) * t
    obs[..., 1] = 1.5
    obs[..., 2] = np.float32(10) + np.float32(0.05) * t
    obs[..., 3:] = (0.6, 1.7, 0.7)
    return obs


def bench_predict(weights: str, batches: list[int], seconds: float) -> dict[str, Any]:
    model = bboxpred.PVLSTM.load(weights)
    cfg = model.config
    out: dict[str, Any] = {"kernel": model.kernel, "hidden_size": cfg["hidden_size"], "observe": cfg["observe"],
                           "horizon": cfg["horizon"], "results": []}
    for b in batches:
        obs = bench_inputs(b, cfg["observe"])
        ws = model.make_workspace(capacity=b)
        explicit = median_time(lambda: model.predict(obs, workspace=ws), seconds)
        pooled = median_time(lambda: model.predict(obs), seconds)
        out["results"].append({"batch": b, "us_per_pedestrian": 1e6 * explicit / b,
                               "us_per_pedestrian_pooled_workspace": 1e6 * pooled / b})
    return out


def bench_cli(cli: str, weights: str, batches: list[int], seconds: float) -> dict[str, Any]:
    res: dict[str, Any] = {"cli": cli, "results": []}
    for b in batches:
        cmd = [cli, "bench", "--weights", weights, "--batch", str(b), "--json", "--seconds", str(int(seconds))]
        j = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        res["kernel"] = j["kernel"]
        res["results"].append({"batch": b, "us_per_pedestrian": j["results"][0]["us_per_pedestrian"]})
        res.setdefault("commands", []).append(shlex.join(cmd))
    return res


def bench_torch(data: str) -> dict[str, Any]:
    env = dict(os.environ)
    if os.path.isdir(OPENBLAS):
        env["LD_LIBRARY_PATH"] = OPENBLAS
    cmd = [sys.executable, os.path.relpath(os.path.join(HERE, "bench_torch.py")), "run", "--data", data, "--threads", "1",
           "--filter", TORCH_FILTER]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    j = json.loads(done.stdout)
    return {"command": shlex.join(cmd), "blas": j.get("blas_loaded"), "torch": j.get("torch_version"),
            "results": [{"batch": r["batch"], "us_per_pedestrian": r["us_per_ped"]} for r in j["results"]]}


def median_of(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The first run with every per-batch figure replaced by the median over the runs."""
    out = dict(runs[0], rounds=len(runs), results=[])
    for i, first in enumerate(runs[0]["results"]):
        out["results"].append({k: v if k == "batch" else statistics.median(run["results"][i][k] for run in runs)
                               for k, v in first.items()})
    return out


def by_batch(d: dict[str, Any] | None, b: int, key: str = "us_per_pedestrian") -> float | None:
    return next((r[key] for r in d["results"] if r["batch"] == b), None) if d else None


def fmt(x: float | None, spec: str = ".1f") -> str:
    return "–" if x is None else format(x, spec)


def markdown(r: dict[str, Any]) -> str:
    busy = float(r["load_before"].split()[0]) > 0.5 or float(r["load_after"].split()[0]) > 0.5
    m, p, mm = r["metrics"], r["predict"], r.get("multimodal")
    ms = lambda s: f"{1e3 * s:.1f} ms"  # noqa: E731
    lines = [BEGIN, "", "## From Python", "",
             "Generated by `scripts/bench_python.sh` through `tools/bench_python.py`: do not edit by hand, "
             "rerun the script. The Python module is built without `-march` (as `pip install .` builds it); "
             "`bboxpred bench (generic)` is the command line built the same way (`BBOXPRED_NATIVE=OFF`), the "
             "fair measure of what the binding adds; `(native)` the `-march=native` build.", ""]
    if busy:
        lines += [f"> **Measured while the machine was busy** (`/proc/loadavg` before `{r['load_before']}`, after "
                  f"`{r['load_after']}`; other jobs were running). The figures are noisy; rerun on a quiet "
                  "machine.", ""]
    lines += [f"- date: {r['date']}, source: {r['source']}, Python {r['python']}, NumPy {r['numpy']}",
              f"- `/proc/loadavg` before `{r['load_before']}`, after `{r['load_after']}`", "",
              "### Metrics", "",
              f"{m['pairs']:,} box pairs ({m['tracks']:,} tracks of {m['horizon']} steps, float64): ADE, FDE, "
              "AIOU, FIOU. `bboxpred.metrics` also computes the per-step curves, size errors and degenerate "
              "counts; the reference the four means only. Both agree to "
              f"{max(m['pooled']['max_rel_difference'], m['batch_mean=100']['max_rel_difference']):.1e} relative.",
              ""]
    lines += table(["aggregation", "bboxpred.metrics", "tools/metrics_ref.py (NumPy)", "NumPy / bboxpred"],
                   [[k, ms(m[k]["bboxpred_s"]), ms(m[k]["numpy_s"]),
                     f"{m[k]['numpy_s'] / m[k]['bboxpred_s']:.2f}×"] for k in ("pooled", "batch_mean=100")])
    if mm:
        ratio = mm["numpy_s"] / mm["bboxpred_s"]
        lines += ["", "### Multimodal metrics", "",
                  f"{mm['tracks']:,} tracks × {mm['modes']} modes × {mm['horizon']} steps with probabilities "
                  "(float64): `bboxpred.multimodal_metrics` against its NumPy port `tools/multimodal_ref.py`, "
                  f"agreeing to {mm['max_rel_difference']:.1e} relative.", ""]
        lines += table(["bboxpred.multimodal_metrics", "tools/multimodal_ref.py (NumPy)", "NumPy / bboxpred"],
                       [[ms(mm["bboxpred_s"]), ms(mm["numpy_s"]), f"{ratio:.2f}×"]])
        lines += ["", f"Target: at least 3× the NumPy reference: {ratio:.2f}×, **{status(ratio >= 3)}**."]
    lines += ["", "### PVLSTM.predict", "",
              f"float32, H = {p['hidden_size']}, observe {p['observe']}, predict {p['horizon']}, attribute head, "
              f"one thread, kernel `{p['kernel']}`; µs per pedestrian. Python: `predict(obs, workspace=ws)` with "
              "a workspace of the batch's capacity (as `bboxpred bench`), and without one (the model's pool, "
              "capacity 64); each call converts nothing (C-ordered float32 input) and returns new arrays. "
              f"Python and the generic program ran alternately, {p.get('rounds', 1)} rounds, medians.", ""]
    rows = []
    for b in r["batches"]:
        py, gen, tor = by_batch(p, b), by_batch(r.get("cli_generic"), b), by_batch(r.get("torch"), b)
        over = None if gen is None or py is None else 100 * (py / gen - 1)
        rows.append([b, fmt(py), fmt(by_batch(p, b, "us_per_pedestrian_pooled_workspace")), fmt(gen),
                     f"{fmt(over, '+.1f')} %", fmt(by_batch(r.get("cli_native"), b)), fmt(tor),
                     "–" if tor is None else format(tor / py, ".2f") + "×"])
    lines += table(["batch", "PVLSTM.predict", "without workspace", "bboxpred bench (generic)",
                    "binding overhead", "bboxpred bench (native)", "PyTorch", "PyTorch / PVLSTM.predict"],
                   rows)
    if 64 in r["batches"] and r.get("cli_generic"):
        over = 100 * (by_batch(p, 64) / by_batch(r["cli_generic"], 64) - 1)
        lines += ["", f"Target: the binding adds at most 5 % to the C++ time at batch 64: "
                      f"{over:+.1f} %, **{status(over <= 5)}**."]
    lines += ["", "Commands:", ""] + [f"- `{c}`" for c in r["commands"]] + ["", END]
    return "\n".join(lines) + "\n"


def status(met: bool) -> str:
    return "met" if met else "not met"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="bench_torch.py make-data's directory (pvlstm_h512.safetensors)")
    ap.add_argument("--cli", help="bboxpred built with BBOXPRED_NATIVE=OFF (the generic build)")
    ap.add_argument("--cli-native", help="bboxpred built with -march=native")
    ap.add_argument("--seconds", type=float, default=2.0, help="budget of each predict timing")
    ap.add_argument("--md", help="splice the section into this Markdown file")
    ap.add_argument("--command", default="tools/bench_python.py", help="the command line to record")
    ap.add_argument("-o", "--output", help="write the JSON results here")
    args = ap.parse_args(argv)
    weights = os.path.join(args.data, "pvlstm_h512.safetensors")
    batches = [1, 64]
    r: dict[str, Any] = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "source": subprocess.run(["git", "-C", HERE, "rev-parse", "--short", "HEAD"], capture_output=True,
                                 text=True).stdout.strip() or "unknown",
        "python": platform.python_version(), "numpy": np.__version__, "batches": batches,
        "load_before": loadavg(), "commands": [args.command],
    }
    r["metrics"] = bench_metrics(1_000_000, 10, max(1.0, args.seconds / 2))
    r["multimodal"] = bench_multimodal(max(1.0, args.seconds / 2))
    # Python and the generic program alternate, so that a load change hits both alike.
    rounds: dict[str, list[dict[str, Any]]] = {"predict": [], "cli_generic": []}
    for _ in range(ROUNDS):
        rounds["predict"].append(bench_predict(weights, batches, args.seconds))
        if args.cli:
            rounds["cli_generic"].append(bench_cli(args.cli, weights, batches, args.seconds))
    r["predict"] = median_of(rounds["predict"])
    if args.cli:
        r["cli_generic"] = median_of(rounds["cli_generic"])
        r["commands"] += r["cli_generic"]["commands"]
    if args.cli_native:
        r["cli_native"] = bench_cli(args.cli_native, weights, batches, args.seconds)
        r["commands"] += r["cli_native"]["commands"]
    r["torch"] = bench_torch(args.data)
    r["commands"].append(r["torch"]["command"])
    r["load_after"] = loadavg()
    if args.output:
        with open(args.output, "w") as f:
            json.dump(r, f, indent=1)
    section = markdown(r)
    if args.md:
        report_md.splice(args.md, section, BEGIN, END)
    sys.stdout.write(section)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
