#!/usr/bin/python3
"""Time the PyTorch reference PV-LSTM on the inputs bench/bench_pvlstm.cpp times
(scripts/bench.sh; docs/benchmarks.md has the results).

  make-data --out DIR   the benchmark's seeded weights files (with self-tests), inputs,
                        PyTorch float64 reference outputs and tracks CSVs for
                        `bboxpred predict` (file names: make_data below)
  run --data DIR        times the module on them (JSON); the i8 cases time a copy
                        quantized by torch.quantization.quantize_dynamic
  accuracy --data DIR --cli BIN
                        max abs errors of `BIN predict` with float and BF16 weights

Each case is named as its Google Benchmark counterpart (pvlstm/f32/H512/o4p4_attr/
batch:64) and times what PVLSTM::predict does, under inference_mode. Before timing,
every model must reproduce its file's self-test and every case the float64 reference
(the i8 ones within the INT8_* bounds), so a misbehaving BLAS fails the run instead of
being timed; the JSON names the BLAS loaded (Debian's python3-torch takes whatever
libblas.so.3 is first: put OpenBLAS first with
LD_LIBRARY_PATH=/usr/lib/x86_64-linux-gnu/openblas-pthread).

Example:
  /usr/bin/python3 tools/bench_torch.py make-data --out build-bench/bench-data
  /usr/bin/python3 tools/bench_torch.py run --data build-bench/bench-data --threads 1
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any, Callable

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import box_csv  # noqa: E402
import safetensors_io  # noqa: E402

HIDDEN_SIZES = (64, 128, 256, 512)
BATCHES = (1, 8, 32, 64, 256)
MAX_BATCH = max(BATCHES)
OBSERVES = (4, 15)
TASK_2D = "2D_bounding_box-intention"
HIDDEN_2D = 512  # the 2D shape is benchmarked at this hidden size only


@dataclass(frozen=True)
class Shape:
    name: str
    observe: int
    horizon: int
    attribute: bool
    crossing: bool = False  # the 2D task: 4-wide boxes in pixels, the crossing head

    @property
    def box_dim(self) -> int:
        return 4 if self.crossing else 6

    @property
    def class_head(self) -> bool:
        return self.attribute or self.crossing


# The same shapes as bench/bench_pvlstm.cpp's kShapes.
NUSCENES = Shape("o4p4_attr", 4, 4, True)
LONG = Shape("o15p60", 15, 60, False)
# The 2D paper's JAAD setting (that of the shipped weights/pvlstm_jaad_16x16.safetensors).
JAAD = Shape("o16p16_cross", 16, 16, False, crossing=True)
SHAPES = (NUSCENES, LONG, JAAD)
SHAPES_BY_NAME = {s.name: s for s in SHAPES}

# Float32 against the file's float64 self-test: PyTorch's own float32 error there is
# about 1e-5, a wrong GEMM is off by far more.
SELFTEST_TOLERANCE = 1e-4
# Per predicted step for the timed cases' whole outputs: positions integrate the
# per-step velocity errors, so the bound grows with the horizon.
REFERENCE_TOLERANCE_PER_STEP = 1e-4
# The same two bounds for the 2D task, in pixels: its inputs are about 1e3 times
# larger than the 3D ones in metres, and float32 rounds them (and the sums
# integrating them) at 1e-4 px, while a wrong GEMM is off by pixels.
SELFTEST_TOLERANCE_2D = 1e-2
REFERENCE_TOLERANCE_PER_STEP_2D = 1e-2
# Crossing probabilities, float32 against float64 (they are in [0, 1]).
CROSSING_TOLERANCE = 1e-4
# Sanity bounds of the dynamically quantized (i8) cases against float64, over the
# whole horizon: quantization noise is orders above float32 rounding, so the float
# bounds do not apply. They sit well below the motion the benchmark's random-weight
# model predicts from the last observed box, so that a broken int8 kernel (or a model
# predicting no motion at all) fails rather than being timed.
INT8_BOX_TOLERANCE = 0.1  # metres
INT8_BOX_TOLERANCE_2D = 0.5  # pixels
INT8_CROSSING_TOLERANCE = 0.05
# Quantized engines in order of preference: fbgemm and onednn are the x86 ones
# (VNNI where the CPU has it); qnnpack, written for ARM, runs on x86 too but slowly.
QUANTIZED_ENGINES = ("fbgemm", "onednn", "qnnpack")


def reference_tolerance(shape: Shape) -> float:
    per_step = REFERENCE_TOLERANCE_PER_STEP_2D if shape.crossing else REFERENCE_TOLERANCE_PER_STEP
    return per_step * shape.horizon


def int8_tolerance(shape: Shape) -> float:
    return INT8_BOX_TOLERANCE_2D if shape.crossing else INT8_BOX_TOLERANCE


# (hidden, shape) of the BF16 benchmark rows, whose accuracy cost `accuracy` measures.
ACCURACY_CASES = ((512, NUSCENES), (512, LONG), (256, NUSCENES))


@dataclass(frozen=True)
class Case:
    dtype: str  # f32, f64 or i8 (float32 module, dynamically quantized)
    hidden: int
    shape: Shape
    batch: int

    @property
    def name(self) -> str:
        return f"pvlstm/{self.dtype}/H{self.hidden}/{self.shape.name}/batch:{self.batch}"

    def flops_per_pedestrian(self) -> float:
        """PVLSTM::flopsPerPedestrian: 2 x 4H x (D + H) per LSTM step, D the box dimension."""
        s = self.shape
        steps = (s.observe - 1) + s.observe + s.horizon * (2 if s.class_head else 1)
        return steps * 2.0 * 4 * self.hidden * (s.box_dim + self.hidden)


def all_cases() -> list[Case]:
    """The C++ benchmark's cases, H = 512 dyn aside (the same PyTorch model)."""
    cases = [Case("f32", h, NUSCENES, b) for h in HIDDEN_SIZES for b in BATCHES]
    cases += [Case("f64", 512, NUSCENES, b) for b in (1, 64)]
    cases += [Case("f32", 512, LONG, b) for b in BATCHES]
    cases += [Case("f32", HIDDEN_2D, JAAD, b) for b in BATCHES]
    # bench_pvlstm.cpp's int8-weights rows (ws2 aside: PyTorch has no such call).
    cases += [Case("i8", 512, s, b) for s in SHAPES for b in BATCHES]
    return cases


def reference_cases() -> list[tuple[int, Shape]]:
    """(hidden, shape) of every PyTorch case, each needing a float64 reference."""
    return sorted({(c.hidden, c.shape) for c in all_cases()}, key=lambda k: (k[0], k[1].name))


def weights_path(data: str, hidden: int, shape: Shape | None = None) -> str:
    """The weights file of a shape's task: the 3D tasks share one per hidden size."""
    prefix = "pvlstm2d" if shape is not None and shape.crossing else "pvlstm"
    return os.path.join(data, f"{prefix}_h{hidden}.safetensors")


def inputs_name(shape: Shape) -> str:
    """The shape's tracks in inputs.safetensors ([256 * T, D])."""
    return f"observed{'2d' if shape.crossing else ''}_o{shape.observe}"


def tracks_csv_path(data: str, hidden: int, shape: Shape) -> str:
    return os.path.join(data, f"tracks_h{hidden}_{shape.name}.csv")


def process_csv_path(data: str) -> str:
    return os.path.join(data, "process_tracks.csv")


def reference_name(kind: str, hidden: int, shape: Shape) -> str:
    return f"{kind}_h{hidden}_{shape.name}"


def write_tracks_csv(path: str, observed: Any, future: Any | None) -> None:
    """observed [N, T, 6] (and future [N, horizon, 6]) as the public repository's list
    cells (float(): Python reprs, which round-trip the float32 inputs exactly)."""
    def cell(boxes: Any) -> str:
        return str([[float(v) for v in b] for b in boxes])

    box_csv.write_csv(path, ["ID", "bounding_box"] + ([] if future is None else ["future_bounding_box"]),
                      ([str(i), cell(obs)] + ([] if future is None else [cell(future[i])])
                       for i, obs in enumerate(observed)))


def make_data(out: str, seed: int, hidden_sizes: tuple[int, ...], process_tracks: int) -> None:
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
    if HIDDEN_2D in hidden_sizes:
        torch.manual_seed(seed)
        state = pvlstm_torch.PVLSTM(HIDDEN_2D, box_dim=JAAD.box_dim).state_dict()
        # The public 2D branch's defaults: feedback decoder, hardtanh 100, 1920 x 1080.
        export_weights.export(state, weights_path(out, HIDDEN_2D, JAAD), TASK_2D, observe=JAAD.observe,
                              predict=JAAD.horizon, seed=seed,
                              extra_metadata={"source": f"torch.manual_seed({seed}) default init",
                                              "producer": "tools/bench_torch.py make-data"})
        print(f"wrote {weights_path(out, HIDDEN_2D, JAAD)}")
    tracks = {f"observed_o{t}": export_weights.synthetic_tracks(MAX_BATCH, t, seed + t).reshape(MAX_BATCH * t, 6)
              for t in OBSERVES}
    tracks[inputs_name(JAAD)] = export_weights.synthetic_tracks_2d(MAX_BATCH, JAAD.observe, seed + JAAD.observe
                                                                   ).reshape(MAX_BATCH * JAAD.observe, 4)
    path = os.path.join(out, "inputs.safetensors")
    safetensors_io.save_file(tracks, path, {"producer": "tools/bench_torch.py make-data", "seed": str(seed),
                                            "layout": "[N * T, 6] (3D, metres) or [N * T, 4] (observed2d_*, "
                                                      "pixels), row n * T + t = pedestrian n, step t"},
                             dtype="F32")
    print(f"wrote {path}")

    # Tracks are independent in the model, so the reference for all MAX_BATCH tracks
    # holds every batch's (its first rows).
    reference: dict[str, Any] = {}
    for h, s in reference_cases():
        if h not in hidden_sizes:
            continue
        observed = tracks[inputs_name(s)].reshape(MAX_BATCH, s.observe, s.box_dim).astype("float64")
        tensors, meta = safetensors_io.load_file(weights_path(out, h, s))
        if s.crossing:
            model = pvlstm_torch.model_from_tensors(tensors, torch.float64, crossing=True)
            boxes, probs = pvlstm_torch.predict_2d(model, observed, s.horizon, **options_2d(meta))
            reference[reference_name("crossing", h, s)] = probs.numpy().reshape(-1, 2)
        else:
            model = pvlstm_torch.model_from_tensors(tensors, torch.float64, attribute=True)
            boxes, attrs = pvlstm_torch.predict_boxes(model, observed, s.horizon, attribute=s.attribute)
            if attrs is not None:
                reference[reference_name("attributes", h, s)] = attrs.numpy().reshape(-1, 3)
        reference[reference_name("boxes", h, s)] = boxes.numpy().reshape(-1, s.box_dim)
        if (h, s) in ACCURACY_CASES:
            write_tracks_csv(tracks_csv_path(out, h, s), observed, boxes.numpy())
            print(f"wrote {tracks_csv_path(out, h, s)}")
    path = os.path.join(out, "reference.safetensors")
    safetensors_io.save_file(reference, path, {"producer": "tools/bench_torch.py make-data",
                                               "source": "PyTorch float64 on inputs.safetensors",
                                               "layout": "[N * horizon, 6, 4, 3 or 2], pedestrian-major"},
                            dtype="F64")
    print(f"wrote {path}")
    process = export_weights.synthetic_tracks(process_tracks, NUSCENES.observe, seed + process_tracks)
    write_tracks_csv(process_csv_path(out), process, None)
    print(f"wrote {process_csv_path(out)}")


def forward_options(meta: dict[str, str], shape: Shape) -> dict[str, Any]:
    """forward()'s decoder, hardtanh limit and image size for a shape's weights file."""
    import pvlstm_torch

    return options_2d(meta) if shape.crossing else {"decoder": "last_velocity", "hardtanh_limit": None,
                                                    "image_size": pvlstm_torch.IMAGE_SIZE}


def forward(model: Any, obs: Any, shape: Shape, opts: dict[str, Any]) -> tuple[Any, Any]:
    """What PVLSTM::predict computes, the call the benchmark times and bench_onnx.py
    exports: integrated, clamped boxes and the class head's probabilities (None without
    one); the 2D shape runs the public 2D forward: hardtanh velocities fed back, the
    crossing decoder, x and y clamped to the image after the unclamped sum."""
    import pvlstm_torch

    speed, pos = pvlstm_torch.boxes_to_inputs(obs)
    vel, probs = model(speed, pos, shape.horizon, opts["decoder"], shape.attribute, shape.crossing,
                       opts["hardtanh_limit"])
    return pvlstm_torch.speed2pos(vel, obs[:, -1], True, opts["image_size"]), probs


def options_2d(meta: dict[str, str]) -> dict[str, Any]:
    """predict_2d's decoder, hardtanh limit and image size from a 2D file's metadata."""
    width, height = (float(v) for v in meta["image_size"].split("x"))
    return {"decoder": meta.get("decoder", "feedback"), "hardtanh_limit": float(meta["hardtanh_limit"]),
            "image_size": (width, height)}


def loaded_blas() -> str:
    """Paths of the BLAS/LAPACK libraries mapped into this process."""
    with open("/proc/self/maps") as f:
        libs = {line.split()[-1] for line in f if re.search(r"blas|lapack|mkl", line.split()[-1], re.I)}
    return ", ".join(sorted(libs)) or "none found"


def openblas_core() -> str | None:
    """The kernel set a DYNAMIC_ARCH OpenBLAS chose (openblas_get_corename) and its
    build configuration, or None when no OpenBLAS is loaded. OPENBLAS_CORETYPE
    overrides the choice, which is why it is recorded."""
    with open("/proc/self/maps") as f:
        paths = sorted({line.split()[-1] for line in f if re.search(r"/libopenblas[^/]*\.so", line)})
    for path in paths:
        lib = ctypes.CDLL(path)
        lib.openblas_get_corename.restype = ctypes.c_char_p
        lib.openblas_get_config.restype = ctypes.c_char_p
        return f"{lib.openblas_get_corename().decode()} ({lib.openblas_get_config().decode().strip()})"
    return None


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
    max_abs_error: float  # boxes against PyTorch float64 (reference.safetensors)
    crossing: bool = False  # the 2D task (boxes in pixels, crossing probabilities)
    crossing_max_abs_error: float | None = None  # crossing probabilities against float64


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


class WrongResults(RuntimeError):
    pass


def check_selftest(model: Any, meta: dict[str, str], where: str) -> float:
    """Max abs box error of `model` (as configured for timing: dtype, threads, BLAS)
    on the weights file's self-test; raises WrongResults above SELFTEST_TOLERANCE (in
    metres; for a 2D file SELFTEST_TOLERANCE_2D in pixels, and its crossing
    probabilities within CROSSING_TOLERANCE)."""
    import numpy as np

    import pvlstm_torch

    test = json.loads(meta["selftest"])
    is_2d = meta.get("task") == TASK_2D
    if is_2d:
        boxes, probs = pvlstm_torch.predict_2d(model, np.asarray(test["observed"]), int(meta["predict"]),
                                               **options_2d(meta))
        crossing_error = float(np.max(np.abs(probs.double().numpy() - np.asarray(test["crossing"]))))
        if not crossing_error < CROSSING_TOLERANCE:
            raise WrongResults(f"{where}: PyTorch's crossing probabilities differ from the file's self-test by "
                               f"{crossing_error:.3g} (> {CROSSING_TOLERANCE}): the BLAS ({loaded_blas()}, core "
                               f"{openblas_core()}) computes wrong results; not timing it")
    else:
        boxes, _ = pvlstm_torch.predict_boxes(model, np.asarray(test["observed"]), int(meta["predict"]),
                                              attribute=False)
    tolerance = SELFTEST_TOLERANCE_2D if is_2d else SELFTEST_TOLERANCE
    error = float(np.max(np.abs(boxes.double().numpy() - np.asarray(test["predicted"]))))
    if not error < tolerance:
        raise WrongResults(f"{where}: PyTorch's boxes differ from the file's self-test by {error:.3g} "
                           f"(> {tolerance}): the BLAS ({loaded_blas()}, core {openblas_core()}) "
                           "computes wrong results; not timing it")
    return error


def choose_quantized_engine(requested: str | None) -> str:
    """The quantized engine to time the i8 cases on: `requested`, or the first of
    QUANTIZED_ENGINES this torch build supports. ValueError when there is none."""
    import torch

    supported = torch.backends.quantized.supported_engines
    if requested is not None:
        if requested not in supported:
            raise ValueError(f"quantized engine {requested!r} is not in this torch's {supported}")
        return requested
    for engine in QUANTIZED_ENGINES:
        if engine in supported:
            return engine
    raise ValueError(f"this torch supports no quantized engine of {QUANTIZED_ENGINES} (it has {supported})")


def quantize(model: Any) -> Any:
    """A dynamically quantized copy of a float32 PVLSTM, on the engine already set.
    quantize_dynamic handles every layer with weights (nn.LSTM, nn.LSTMCell, nn.Linear,
    the latter inside the nn.Sequential heads); what stays float is elementwise: the
    ReLUs, hardtanh, softmax and the box sums."""
    import torch
    from torch import nn

    return torch.quantization.quantize_dynamic(model, {nn.LSTM, nn.LSTMCell, nn.Linear}, dtype=torch.qint8)


def run(data: str, threads: int, quick: bool, pattern: str | None,
        engine_request: str | None = None) -> dict[str, Any]:
    # Before torch (and its BLAS) starts any thread pool.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    import torch

    import pvlstm_torch

    torch.set_num_threads(threads)
    tracks, _ = safetensors_io.load_file(os.path.join(data, "inputs.safetensors"))
    reference, _ = safetensors_io.load_file(os.path.join(data, "reference.safetensors"))
    cases = [c for c in all_cases() if pattern is None or re.search(pattern, c.name)]
    engine = None
    if any(c.dtype == "i8" for c in cases):
        try:
            engine = choose_quantized_engine(engine_request)
        except ValueError as e:
            raise WrongResults(f"the i8 cases: {e}") from None
        # Before quantizing: the weights are packed for this engine.
        torch.backends.quantized.engine = engine
    models: dict[tuple[int, str, bool], Any] = {}
    metas: dict[tuple[int, str, bool], dict[str, str]] = {}
    selftest_errors: dict[str, float] = {}
    selftest_errors_2d: dict[str, float] = {}
    # i8: the float32 module, quantized; its inputs and outputs stay float32.
    dtypes = {"f32": torch.float32, "f64": torch.float64, "i8": torch.float32}
    warmup_s, sample_s, samples, budget_s = (0.05, 0.01, 5, 0.5) if quick else (0.3, 0.05, 15, 4.0)
    results: list[Timing] = []
    for case in cases:
        s = case.shape
        key = (case.hidden, case.dtype, s.crossing)
        quantized = case.dtype == "i8"
        if key not in models:
            path = weights_path(data, case.hidden, s)
            tensors, meta = safetensors_io.load_file(path)
            model = pvlstm_torch.model_from_tensors(tensors, dtypes[case.dtype], attribute=not s.crossing,
                                                    crossing=s.crossing)
            metas[key] = meta
            # Metres and pixels apart: the 2D file's error (px) has its own entry. An
            # i8 model's self-test is that of the float32 module it is quantized from:
            # the file's bound is float32's, the quantized copy is checked below.
            errors = selftest_errors_2d if s.crossing else selftest_errors
            float_dtype = "f32" if quantized else case.dtype
            errors[f"{float_dtype}/H{case.hidden}"] = check_selftest(
                model, meta, f"{path} in {float_dtype}, {threads} thread(s)")
            models[key] = quantize(model) if quantized else model
        model = models[key]
        obs = torch.from_numpy(tracks[inputs_name(s)][:case.batch * s.observe].reshape(
            case.batch, s.observe, s.box_dim)).to(dtypes[case.dtype]).contiguous()

        opts = forward_options(metas[key], s)

        def predict() -> Any:
            with torch.inference_mode():
                return forward(model, obs, s, opts)

        # The timed call's own output, at this batch size: BLAS kernels differ by size,
        # and dynamic quantization's input scales by batch.
        want = reference[reference_name("boxes", case.hidden, s)][:case.batch * s.horizon]
        got = predict()
        error = float(abs(got[0].double().numpy().reshape(-1, s.box_dim) - want).max())
        if quantized:
            bound, crossing_bound = int8_tolerance(s), INT8_CROSSING_TOLERANCE
            culprit = f"the quantized engine ({engine})"
        else:
            bound, crossing_bound = reference_tolerance(s), CROSSING_TOLERANCE
            culprit = f"the BLAS ({loaded_blas()}, core {openblas_core()})"
        if not error < bound:
            raise WrongResults(f"{case.name}, {threads} thread(s): boxes differ from PyTorch float64's by "
                               f"{error:.3g} (> {bound:g} over {s.horizon} steps): {culprit} computes wrong "
                               "results; not timing it")
        crossing_error = None
        if s.crossing:
            want_p = reference[reference_name("crossing", case.hidden, s)][:case.batch * s.horizon]
            crossing_error = float(abs(got[1].double().numpy().reshape(-1, 2) - want_p).max())
            if not crossing_error < crossing_bound:
                raise WrongResults(f"{case.name}, {threads} thread(s): crossing probabilities differ from PyTorch "
                                   f"float64's by {crossing_error:.3g} (> {crossing_bound}); not timing it")
        med, best, n, calls = time_call(predict, warmup_s, sample_s, samples, budget_s)
        t = Timing(case.name, case.dtype, case.hidden, s.name, s.observe, s.horizon, s.attribute, case.batch,
                   threads, med, best, n, calls, 1e6 * med / case.batch,
                   case.flops_per_pedestrian() * case.batch / med * 1e-9, error, s.crossing, crossing_error)
        results.append(t)
        print(f"{t.name}  threads {threads}  {t.us_per_ped:10.1f} us/ped  {t.gflops:6.1f} GFLOP/s", file=sys.stderr)
    return {
        "implementation": "pytorch",
        "torch_version": torch.__version__,
        "torch_config": torch.__config__.show(),
        "torch_parallel_info": torch.__config__.parallel_info(),
        "blas_loaded": loaded_blas(),
        "openblas_core": openblas_core(),
        "selftest_max_abs_error": selftest_errors,
        "selftest_max_abs_error_2d_px": selftest_errors_2d,
        # The i8 cases' quantization (None: no i8 case ran).
        "quantized_engine": engine,
        "quantized_engines_supported": list(torch.backends.quantized.supported_engines),
        "int8_scheme": None if engine is None else (
            "torch.quantization.quantize_dynamic({nn.LSTM, nn.LSTMCell, nn.Linear}, dtype=torch.qint8), default "
            "dynamic qconfig: int8 weights with one scale per tensor, each layer's input quantized to uint8 per "
            "call (one scale over the batch)"),
        "int8_tolerance": {"box_m": INT8_BOX_TOLERANCE, "box_2d_px": INT8_BOX_TOLERANCE_2D,
                           "crossing": INT8_CROSSING_TOLERANCE},
        "env": {k: os.environ[k] for k in sorted(os.environ) if re.match(r"(OPENBLAS|OMP|MKL)_|LD_LIBRARY_PATH$", k)},
        "threads": threads,
        "quick": quick,
        "results": [asdict(r) for r in results],
    }


def max_abs(a: Any, b: Any) -> float:
    import numpy as np

    return float(np.max(np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))))


def accuracy(data: str, cli: str, out: str) -> dict[str, Any]:
    """`cli predict` with float and BF16 weights on each ACCURACY_CASES tracks CSV,
    against each other and against PyTorch float64 (the CSV's future_bounding_box)."""
    reference, _ = safetensors_io.load_file(os.path.join(data, "reference.safetensors"))
    os.makedirs(out, exist_ok=True)
    results = []
    for h, s in ACCURACY_CASES:
        tracks = tracks_csv_path(data, h, s)
        task = "3D_bounding_box-attribute" if s.attribute else "3D_bounding_box"
        columns = ["predicted_bounding_box"] + (["predicted_attribute"] if s.attribute else [])
        predicted: dict[str, dict[str, list[object]]] = {}
        commands = []
        for weights in ("f32", "bf16"):
            path = os.path.join(out, f"predict_h{h}_{s.name}_{weights}.csv")
            cmd = [cli, "predict", "--weights", weights_path(data, h), "--input", tracks, "--output", path,
                   "--task", task, "--horizon", str(s.horizon)] + (["--bf16"] if weights == "bf16" else [])
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"{' '.join(cmd)} exited with {done.returncode}: {done.stderr.strip()}")
            commands.append(" ".join(cmd))
            predicted[weights] = box_csv.read_columns(path, columns)
        torch64 = box_csv.read_columns(tracks, ["future_bounding_box"])["future_bounding_box"]
        f32, bf16 = predicted["f32"], predicted["bf16"]
        r: dict[str, Any] = {
            "hidden": h, "shape": s.name, "tracks": len(torch64), "horizon": s.horizon, "commands": commands,
            "box_bf16_vs_f32": max_abs(bf16["predicted_bounding_box"], f32["predicted_bounding_box"]),
            "box_f32_vs_torch64": max_abs(f32["predicted_bounding_box"], torch64),
            "box_bf16_vs_torch64": max_abs(bf16["predicted_bounding_box"], torch64),
        }
        if s.attribute:
            attrs64 = reference[reference_name("attributes", h, s)].reshape(len(torch64), s.horizon, 3)
            r["attr_bf16_vs_f32"] = max_abs(bf16["predicted_attribute"], f32["predicted_attribute"])
            r["attr_f32_vs_torch64"] = max_abs(f32["predicted_attribute"], attrs64)
            r["attr_bf16_vs_torch64"] = max_abs(bf16["predicted_attribute"], attrs64)
        results.append(r)
        print(f"H{h}/{s.name}: boxes BF16 vs float {r['box_bf16_vs_f32']:.3g} m, float vs PyTorch float64 "
              f"{r['box_f32_vs_torch64']:.3g} m", file=sys.stderr)
    return {"cli": cli, "results": results}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("make-data", help="write the weights and inputs files")
    m.add_argument("--out", required=True, help="directory (BBOXPRED_BENCH_DATA of the C++ benchmark)")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--hidden", type=int, nargs="+", default=list(HIDDEN_SIZES), help="hidden sizes")
    m.add_argument("--process-tracks", type=int, default=4096, help="tracks of process_tracks.csv (default 4096)")
    r = sub.add_parser("run", help="time PyTorch; JSON on stdout or -o")
    r.add_argument("--data", required=True, help="directory written by make-data")
    r.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    r.add_argument("--quick", action="store_true", help="short warm-up and few samples (while developing)")
    r.add_argument("--filter", help="regex over case names, as --benchmark_filter")
    r.add_argument("--quantized-engine", help="torch.backends.quantized.engine of the i8 cases (default: the "
                                              f"first supported of {', '.join(QUANTIZED_ENGINES)})")
    r.add_argument("-o", "--output", help="write the JSON here instead of stdout")
    a = sub.add_parser("accuracy", help="BF16 and float errors of `bboxpred predict`; JSON on stdout or -o")
    a.add_argument("--data", required=True, help="directory written by make-data")
    a.add_argument("--cli", required=True, help="the bboxpred program")
    a.add_argument("--out", help="directory for the predictions (default: --data)")
    a.add_argument("-o", "--output", help="write the JSON here instead of stdout")
    args = p.parse_args(argv)
    if args.command == "make-data":
        if args.process_tracks < 1:
            p.error("--process-tracks must be positive")
        make_data(args.out, args.seed, tuple(args.hidden), args.process_tracks)
        return 0
    if args.command == "accuracy":
        try:
            report = accuracy(args.data, args.cli, args.out or args.data)
        except RuntimeError as e:
            print(f"bench_torch.py: {e}", file=sys.stderr)
            return 1
    else:
        if args.threads < 1:
            p.error("--threads must be positive")
        try:
            report = run(args.data, args.threads, args.quick, args.filter, args.quantized_engine)
        except WrongResults as e:
            print(f"bench_torch.py: {e}", file=sys.stderr)
            return 1
    text = json.dumps(report, indent=2)
    if args.output:
        with open(args.output, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
