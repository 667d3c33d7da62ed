#!/usr/bin/python3
"""Time the PyTorch reference PV-LSTM on the inputs bench/bench_pvlstm.cpp times.

Two commands:

  make-data --out DIR   writes pvlstm_h<H>.safetensors (seeded PyTorch default
                        initialisation, exported by export_weights.export with a
                        self-test, so the C++ loader checks it computes what PyTorch
                        computes) and inputs.safetensors (observed_o4, observed_o15:
                        [256 * T, 6] float32 tracks, pedestrian-major).
  run --data DIR        times the module on those files and prints JSON.

Each case is named as its Google Benchmark counterpart (pvlstm/f32/H512/o4p4_attr/
batch:64) and times what PVLSTM::predict does: observed boxes in, integrated and
clamped future boxes (and attribute probabilities) out, under inference_mode.

BLAS: Debian's python3-torch calls whatever libblas.so.3 the alternatives system
points at, possibly the slow reference BLAS; put OpenBLAS first with
LD_LIBRARY_PATH=/usr/lib/x86_64-linux-gnu/openblas-pthread. The library actually
loaded is reported in the JSON.

Example:
  /usr/bin/python3 tools/bench_torch.py make-data --out build-bench/bench-data
  LD_LIBRARY_PATH=/usr/lib/x86_64-linux-gnu/openblas-pthread \\
      /usr/bin/python3 tools/bench_torch.py run --data build-bench/bench-data --threads 1
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any, Callable

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402

HIDDEN_SIZES = (64, 128, 256, 512)
BATCHES = (1, 8, 32, 64, 256)
MAX_BATCH = max(BATCHES)
OBSERVES = (4, 15)


@dataclass(frozen=True)
class Shape:
    name: str
    observe: int
    horizon: int
    attribute: bool


# The same shapes as bench/bench_pvlstm.cpp's kShapes.
NUSCENES = Shape("o4p4_attr", 4, 4, True)
LONG = Shape("o15p60", 15, 60, False)


@dataclass(frozen=True)
class Case:
    dtype: str  # f32 or f64
    hidden: int
    shape: Shape
    batch: int

    @property
    def name(self) -> str:
        return f"pvlstm/{self.dtype}/H{self.hidden}/{self.shape.name}/batch:{self.batch}"

    def flops_per_pedestrian(self) -> float:
        """PVLSTM::flopsPerPedestrian: 2 x 4H x (6 + H) per LSTM step."""
        s = self.shape
        steps = (s.observe - 1) + s.observe + s.horizon * (2 if s.attribute else 1)
        return steps * 2.0 * 4 * self.hidden * (6 + self.hidden)


def all_cases() -> list[Case]:
    """The C++ benchmark's cases, H = 512 dyn aside (the same PyTorch model)."""
    cases = [Case("f32", h, NUSCENES, b) for h in HIDDEN_SIZES for b in BATCHES]
    cases += [Case("f64", 512, NUSCENES, b) for b in (1, 64)]
    cases += [Case("f32", 512, LONG, b) for b in BATCHES]
    return cases


def weights_path(data: str, hidden: int) -> str:
    return os.path.join(data, f"pvlstm_h{hidden}.safetensors")


def make_data(out: str, seed: int, hidden_sizes: tuple[int, ...]) -> None:
    import torch

    import export_weights
    import pvlstm_torch

    os.makedirs(out, exist_ok=True)
    torch.set_num_threads(1)
    for h in hidden_sizes:
        torch.manual_seed(seed)
        state = pvlstm_torch.PVLSTM(h).state_dict()
        # observe/predict are the nuScenes defaults; the benchmarks override the horizon.
        export_weights.export(state, weights_path(out, h), "3D_bounding_box-attribute", observe=4, predict=4,
                              seed=seed, extra_metadata={"source": f"torch.manual_seed({seed}) default init",
                                                         "producer": "tools/bench_torch.py make-data"})
        print(f"wrote {weights_path(out, h)}")
    tracks = {f"observed_o{t}": export_weights.synthetic_tracks(MAX_BATCH, t, seed + t).reshape(MAX_BATCH * t, 6)
              for t in OBSERVES}
    path = os.path.join(out, "inputs.safetensors")
    safetensors_io.save_file(tracks, path, {"producer": "tools/bench_torch.py make-data", "seed": str(seed),
                                            "layout": "[N * T, 6], row n * T + t = pedestrian n, step t"},
                             dtype="F32")
    print(f"wrote {path}")


def loaded_blas() -> str:
    """Paths of the BLAS/LAPACK libraries mapped into this process."""
    with open("/proc/self/maps") as f:
        libs = {line.split()[-1] for line in f if re.search(r"blas|lapack|mkl", line.split()[-1], re.I)}
    return ", ".join(sorted(libs)) or "none found"


@dataclass
class Timing:
    name: str
    dtype: str
    hidden: int
    shape: str
    observe: int
    horizon: int
    attribute: bool
    batch: int
    threads: int
    median_s: float
    min_s: float
    samples: int
    calls_per_sample: int
    us_per_ped: float
    gflops: float


def time_call(fn: Callable[[], Any], warmup_s: float, sample_s: float, samples: int,
              budget_s: float) -> tuple[float, float, int, int]:
    """(median, min seconds per call, samples taken, calls per sample)."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    warm_end = time.perf_counter() + warmup_s
    while time.perf_counter() < warm_end:
        fn()
    # Calls per sample: enough for sample_s, so that timer and Python loop overhead
    # are negligible even at batch 1.
    calls = max(1, int(sample_s / max(first, 1e-7)))
    times: list[float] = []
    end = time.perf_counter() + budget_s
    while len(times) < samples and (len(times) < 3 or time.perf_counter() < end):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return statistics.median(times), min(times), len(times), calls


def run(data: str, threads: int, quick: bool, pattern: str | None) -> dict[str, Any]:
    # Before torch (and its BLAS) starts any thread pool.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    import torch

    import pvlstm_torch

    torch.set_num_threads(threads)
    tracks, _ = safetensors_io.load_file(os.path.join(data, "inputs.safetensors"))
    cases = [c for c in all_cases() if pattern is None or re.search(pattern, c.name)]
    models: dict[tuple[int, str], pvlstm_torch.PVLSTM] = {}
    dtypes = {"f32": torch.float32, "f64": torch.float64}
    warmup_s, sample_s, samples, budget_s = (0.05, 0.01, 5, 0.5) if quick else (0.3, 0.05, 15, 4.0)
    results: list[Timing] = []
    for case in cases:
        key = (case.hidden, case.dtype)
        if key not in models:
            tensors, _ = safetensors_io.load_file(weights_path(data, case.hidden))
            models[key] = pvlstm_torch.model_from_tensors(tensors, dtypes[case.dtype], attribute=True)
        model, s = models[key], case.shape
        obs = torch.from_numpy(tracks[f"observed_o{s.observe}"][:case.batch * s.observe].reshape(
            case.batch, s.observe, 6)).to(dtypes[case.dtype]).contiguous()

        def predict() -> Any:
            with torch.inference_mode():
                speed, pos = pvlstm_torch.boxes_to_inputs(obs)
                vel, attrs = model(speed, pos, s.horizon, "last_velocity", s.attribute)
                return pvlstm_torch.speed2pos(vel, obs[:, -1], clamp=True), attrs

        med, best, n, calls = time_call(predict, warmup_s, sample_s, samples, budget_s)
        t = Timing(case.name, case.dtype, case.hidden, s.name, s.observe, s.horizon, s.attribute, case.batch,
                   threads, med, best, n, calls, 1e6 * med / case.batch,
                   case.flops_per_pedestrian() * case.batch / med * 1e-9)
        results.append(t)
        print(f"{t.name}  threads {threads}  {t.us_per_ped:10.1f} us/ped  {t.gflops:6.1f} GFLOP/s", file=sys.stderr)
    return {
        "implementation": "pytorch",
        "torch_version": torch.__version__,
        "torch_config": torch.__config__.show(),
        "torch_parallel_info": torch.__config__.parallel_info(),
        "blas_loaded": loaded_blas(),
        "env": {k: os.environ[k] for k in sorted(os.environ) if re.match(r"(OPENBLAS|OMP|MKL)_|LD_LIBRARY_PATH$", k)},
        "threads": threads,
        "quick": quick,
        "results": [asdict(r) for r in results],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("make-data", help="write the weights and inputs files")
    m.add_argument("--out", required=True, help="directory (BBOXPRED_BENCH_DATA of the C++ benchmark)")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--hidden", type=int, nargs="+", default=list(HIDDEN_SIZES), help="hidden sizes")
    r = sub.add_parser("run", help="time PyTorch; JSON on stdout or -o")
    r.add_argument("--data", required=True, help="directory written by make-data")
    r.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    r.add_argument("--quick", action="store_true", help="short warm-up and few samples (while developing)")
    r.add_argument("--filter", help="regex over case names, as --benchmark_filter")
    r.add_argument("-o", "--output", help="write the JSON here instead of stdout")
    args = p.parse_args(argv)
    if args.command == "make-data":
        make_data(args.out, args.seed, tuple(args.hidden))
        return 0
    if args.threads < 1:
        p.error("--threads must be positive")
    report = run(args.data, args.threads, args.quick, args.filter)
    text = json.dumps(report, indent=2)
    if args.output:
        with open(args.output, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
