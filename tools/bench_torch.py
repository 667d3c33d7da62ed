#!/usr/bin/python3
"""Time the PyTorch reference PV-LSTM on the inputs bench/bench_pvlstm.cpp times
(scripts/bench.sh; docs/benchmarks.md has the results).

  make-data --out DIR   the benchmark's seeded weights files (with self-tests), inputs,
                        PyTorch float64 reference outputs and tracks CSVs for
                        `bboxpred predict`
  run --data DIR        times the module on them (JSON); the i8 cases time a copy
                        quantized by torch.quantization.quantize_dynamic
  accuracy --data DIR --cli BIN
                        max abs errors of `BIN predict` with float and BF16 weights

Each case is named as its Google Benchmark counterpart (pvlstm/f32/H512/o4p4_attr/
batch:64) and times what PVLSTM::predict does, under inference_mode. Before timing,
every model must reproduce its file's self-test and every case the float64 reference
(the i8 ones within the INT8_* bounds), so that a misbehaving BLAS fails the run instead
of being timed; the JSON names the BLAS loaded (scripts/bench.sh puts OpenBLAS first).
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
from dataclasses import dataclass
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
PRODUCER = "tools/bench_torch.py make-data"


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


# The same shapes as bench/bench_pvlstm.cpp's kShapes; JAAD's is the 2D paper's setting
# (that of the shipped weights/pvlstm_jaad_16x16.safetensors).
NUSCENES = Shape("o4p4_attr", 4, 4, True)
LONG = Shape("o15p60", 15, 60, False)
JAAD = Shape("o16p16_cross", 16, 16, False, crossing=True)
SHAPES = (NUSCENES, LONG, JAAD)
SHAPES_BY_NAME = {s.name: s for s in SHAPES}

# Float32 against float64: PyTorch's own float32 error on the self-test is about 1e-5, a
# wrong GEMM is off by far more. The timed cases' bound is per predicted step, as
# positions integrate the per-step velocity errors. The 2D task's pixels are about 1e3
# times the 3D metres, and float32 rounds them (and their sums) at 1e-4 px.
SELFTEST_TOLERANCE = 1e-4
REFERENCE_TOLERANCE_PER_STEP = 1e-4
SELFTEST_TOLERANCE_2D = 1e-2
REFERENCE_TOLERANCE_PER_STEP_2D = 1e-2
CROSSING_TOLERANCE = 1e-4  # crossing probabilities, in [0, 1]
# The dynamically quantized (i8) cases against float64, over the whole horizon: far above
# quantization noise, well below the motion the random-weight model predicts from the last
# observed box, so that a broken int8 kernel (or a model predicting no motion) fails.
INT8_BOX_TOLERANCE = 0.1  # metres
INT8_BOX_TOLERANCE_2D = 0.5  # pixels
INT8_CROSSING_TOLERANCE = 0.05
# In order of preference: fbgemm and onednn are the x86 engines (VNNI where the CPU has
# it); qnnpack, written for ARM, runs on x86 too but slowly.
QUANTIZED_ENGINES = ("fbgemm", "onednn", "qnnpack")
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
        steps = (s.observe - 1) + s.observe + s.horizon * (2 if s.attribute or s.crossing else 1)
        return steps * 2.0 * 4 * self.hidden * (s.box_dim + self.hidden)


def all_cases() -> list[Case]:
    """The C++ benchmark's cases, H = 512 dyn and ws2 aside (PyTorch has no such models)."""
    cases = [Case("f32", h, NUSCENES, b) for h in HIDDEN_SIZES for b in BATCHES]
    cases += [Case("f64", 512, NUSCENES, b) for b in (1, 64)]
    cases += [Case("f32", 512, s, b) for s in (LONG, JAAD) for b in BATCHES]
    return cases + [Case("i8", 512, s, b) for s in SHAPES for b in BATCHES]


def weights_path(data: str, hidden: int, shape: Shape | None = None) -> str:
    """The weights file of a shape's task: the 3D tasks share one per hidden size."""
    prefix = "pvlstm2d" if shape is not None and shape.crossing else "pvlstm"
    return os.path.join(data, f"{prefix}_h{hidden}.safetensors")


def inputs_name(shape: Shape) -> str:
    """The shape's tracks in inputs.safetensors ([256 * T, D])."""
    return f"observed{'2d' if shape.crossing else ''}_o{shape.observe}"


def tracks_csv_path(data: str, hidden: int, shape: Shape) -> str:
    return os.path.join(data, f"tracks_h{hidden}_{shape.name}.csv")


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
    print(f"wrote {path}")


def write_weights(out: str, hidden_sizes: tuple[int, ...], seed: int) -> None:
    """The seeded weights files: 3D at each hidden size, with the nuScenes observe/predict
    (the benchmarks override the horizon), and 2D at HIDDEN_2D, with the public 2D
    branch's defaults (feedback decoder, hardtanh 100, 1920 x 1080)."""
    import torch

    import export_weights
    import pvlstm_torch

    models = [(h, NUSCENES, "3D_bounding_box-attribute") for h in hidden_sizes]
    models += [(HIDDEN_2D, JAAD, TASK_2D)] if HIDDEN_2D in hidden_sizes else []
    for h, s, task in models:
        torch.manual_seed(seed)
        state = pvlstm_torch.PVLSTM(h, box_dim=s.box_dim).state_dict()
        export_weights.export(state, weights_path(out, h, s), task, observe=s.observe, predict=s.horizon,
                              seed=seed, extra_metadata={"source": f"torch.manual_seed({seed}) default init",
                                                         "producer": PRODUCER})
        print(f"wrote {weights_path(out, h, s)}")


def write_inputs(out: str, seed: int) -> dict[str, Any]:
    """inputs.safetensors: MAX_BATCH tracks of each observe length; returns its tensors."""
    import export_weights

    tracks = {f"observed_o{t}": export_weights.synthetic_tracks(MAX_BATCH, t, seed + t).reshape(MAX_BATCH * t, 6)
              for t in OBSERVES}
    tracks[inputs_name(JAAD)] = export_weights.synthetic_tracks_2d(MAX_BATCH, JAAD.observe, seed + JAAD.observe
                                                                   ).reshape(MAX_BATCH * JAAD.observe, 4)
    path = os.path.join(out, "inputs.safetensors")
    safetensors_io.save_file(tracks, path, {"producer": PRODUCER, "seed": str(seed),
                                            "layout": "[N * T, 6] (3D, metres) or [N * T, 4] (observed2d_*, "
                                                      "pixels), row n * T + t = pedestrian n, step t"},
                             dtype="F32")
    print(f"wrote {path}")
    return tracks


def write_reference(out: str, hidden_sizes: tuple[int, ...], tracks: dict[str, Any]) -> None:
    """reference.safetensors: PyTorch float64's outputs for every case's model and shape
    on all of `tracks`, and the tracks CSVs of the ACCURACY_CASES with them."""
    import torch

    import pvlstm_torch

    # Tracks are independent in the model, so the reference for all MAX_BATCH tracks
    # holds every batch's (its first rows).
    reference: dict[str, Any] = {}
    for h, s in sorted({(c.hidden, c.shape) for c in all_cases()}, key=lambda k: (k[0], k[1].name)):
        if h not in hidden_sizes:
            continue
        observed = tracks[inputs_name(s)].reshape(MAX_BATCH, s.observe, s.box_dim).astype("float64")
        tensors, meta = safetensors_io.load_file(weights_path(out, h, s))
        model = pvlstm_torch.model_from_tensors(tensors, torch.float64, attribute=not s.crossing,
                                                crossing=s.crossing)
        if s.crossing:
            boxes, probs = pvlstm_torch.predict_2d(model, observed, s.horizon, **options_2d(meta))
            reference[reference_name("crossing", h, s)] = probs.numpy().reshape(-1, 2)
        else:
            boxes, attrs = pvlstm_torch.predict_boxes(model, observed, s.horizon, attribute=s.attribute)
            if attrs is not None:
                reference[reference_name("attributes", h, s)] = attrs.numpy().reshape(-1, 3)
        reference[reference_name("boxes", h, s)] = boxes.numpy().reshape(-1, s.box_dim)
        if (h, s) in ACCURACY_CASES:
            write_tracks_csv(tracks_csv_path(out, h, s), observed, boxes.numpy())
    path = os.path.join(out, "reference.safetensors")
    safetensors_io.save_file(reference, path, {"producer": PRODUCER,
                                               "source": "PyTorch float64 on inputs.safetensors",
                                               "layout": "[N * horizon, 6, 4, 3 or 2], pedestrian-major"},
                             dtype="F64")
    print(f"wrote {path}")


def make_data(out: str, hidden_sizes: tuple[int, ...], seed: int = 0, process_tracks: int = 4096) -> None:
    import torch

    import export_weights

    os.makedirs(out, exist_ok=True)
    torch.set_num_threads(1)
    write_weights(out, hidden_sizes, seed)
    write_reference(out, hidden_sizes, write_inputs(out, seed))
    process = export_weights.synthetic_tracks(process_tracks, NUSCENES.observe, seed + process_tracks)
    write_tracks_csv(os.path.join(out, "process_tracks.csv"), process, None)


def options_2d(meta: dict[str, str]) -> dict[str, Any]:
    """predict_2d's decoder, hardtanh limit and image size from a 2D file's metadata."""
    width, height = (float(v) for v in meta["image_size"].split("x"))
    return {"decoder": meta.get("decoder", "feedback"), "hardtanh_limit": float(meta["hardtanh_limit"]),
            "image_size": (width, height)}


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


def mapped_libraries(pattern: str) -> list[str]:
    """Paths of the libraries mapped into this process whose path matches pattern."""
    with open("/proc/self/maps") as f:
        return sorted({line.split()[-1] for line in f if re.search(pattern, line.split()[-1])})


def loaded_blas() -> str:
    return ", ".join(mapped_libraries(r"(?i)blas|lapack|mkl")) or "none found"


def openblas_core() -> str | None:
    """The kernel set a DYNAMIC_ARCH OpenBLAS chose (openblas_get_corename, which
    OPENBLAS_CORETYPE overrides) and its build configuration; None without OpenBLAS."""
    for path in mapped_libraries(r"/libopenblas[^/]*\.so"):
        lib = ctypes.CDLL(path)
        lib.openblas_get_corename.restype = ctypes.c_char_p
        lib.openblas_get_config.restype = ctypes.c_char_p
        return f"{lib.openblas_get_corename().decode()} ({lib.openblas_get_config().decode().strip()})"
    return None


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


def max_abs(a: Any, b: Any) -> float:
    import numpy as np

    return float(np.max(np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))))


def blas_culprit() -> str:
    return f"the BLAS ({loaded_blas()}, core {openblas_core()})"


def check(what: str, error: float, bound: float, culprit: Callable[[], str]) -> float:
    """error, or WrongResults naming culprit() (asked only then) when it is not below bound."""
    if not error < bound:
        raise WrongResults(f"{what} by {error:.3g} (> {bound:g}): {culprit()} computes wrong results; "
                           "not timing it")
    return error


def check_selftest(model: Any, meta: dict[str, str], where: str) -> float:
    """Max abs box error of `model` (as configured for timing: dtype, threads, BLAS) on
    the weights file's self-test, below SELFTEST_TOLERANCE (metres), or for a 2D file
    SELFTEST_TOLERANCE_2D (pixels) with its crossing probabilities within CROSSING_TOLERANCE."""
    import numpy as np

    import pvlstm_torch

    test = json.loads(meta["selftest"])
    observed, horizon = np.asarray(test["observed"]), int(meta["predict"])
    if meta.get("task") != TASK_2D:
        boxes, _ = pvlstm_torch.predict_boxes(model, observed, horizon, attribute=False)
        tolerance = SELFTEST_TOLERANCE
    else:
        boxes, probs = pvlstm_torch.predict_2d(model, observed, horizon, **options_2d(meta))
        check(f"{where}: PyTorch's crossing probabilities differ from the file's self-test",
              max_abs(probs, test["crossing"]), CROSSING_TOLERANCE, blas_culprit)
        tolerance = SELFTEST_TOLERANCE_2D
    return check(f"{where}: PyTorch's boxes differ from the file's self-test",
                 max_abs(boxes, test["predicted"]), tolerance, blas_culprit)


def choose_quantized_engine(requested: str | None) -> str:
    """`requested`, or the first of QUANTIZED_ENGINES this torch build supports;
    ValueError when there is none."""
    import torch

    supported = torch.backends.quantized.supported_engines
    if requested is not None and requested not in supported:
        raise ValueError(f"quantized engine {requested!r} is not in this torch's {supported}")
    engine = requested or next((e for e in QUANTIZED_ENGINES if e in supported), None)
    if engine is None:
        raise ValueError(f"this torch supports no quantized engine of {QUANTIZED_ENGINES} "
                         f"(it has {supported})")
    return engine


def quantize(model: Any) -> Any:
    """A dynamically quantized copy of a float32 PVLSTM, on the engine already set: every
    layer with weights (nn.LSTM, nn.LSTMCell, nn.Linear, also inside the nn.Sequential
    heads); the ReLUs, hardtanh, softmax and box sums stay float."""
    import torch
    from torch import nn

    return torch.quantization.quantize_dynamic(model, {nn.LSTM, nn.LSTMCell, nn.Linear}, dtype=torch.qint8)


def set_quantized_engine(cases: list[Case], requested: str | None) -> str | None:
    """The quantized engine of the i8 cases, set in torch; None when no case is i8."""
    import torch

    if not any(c.dtype == "i8" for c in cases):
        return None
    try:
        engine = choose_quantized_engine(requested)
    except ValueError as e:
        raise WrongResults(f"the i8 cases: {e}") from None
    torch.backends.quantized.engine = engine  # before quantizing: the weights are packed for it
    return engine


def module_dtype(dtype: str) -> Any:
    """The torch dtype of a case's module: i8 is the float32 module, quantized, whose
    inputs and outputs stay float32."""
    import torch

    return torch.float64 if dtype == "f64" else torch.float32


def load_model(data: str, case: Case, threads: int, selftest_errors: dict[str, float],
               selftest_errors_2d: dict[str, float]) -> tuple[Any, dict[str, str]]:
    """(model, metadata) of the case's weights file, once the model reproduced the file's
    self-test, whose error goes into selftest_errors (metres) or selftest_errors_2d (pixels)."""
    import pvlstm_torch

    s, quantized = case.shape, case.dtype == "i8"
    path = weights_path(data, case.hidden, s)
    tensors, meta = safetensors_io.load_file(path)
    model = pvlstm_torch.model_from_tensors(tensors, module_dtype(case.dtype), attribute=not s.crossing,
                                            crossing=s.crossing)
    # An i8 model's self-test is that of the float32 module it is quantized from (the
    # file's bound is float32's); the quantized copy is checked by check_case.
    float_dtype = "f32" if quantized else case.dtype
    errors = selftest_errors_2d if s.crossing else selftest_errors
    errors[f"{float_dtype}/H{case.hidden}"] = check_selftest(
        model, meta, f"{path} in {float_dtype}, {threads} thread(s)")
    return (quantize(model) if quantized else model), meta


def check_case(case: Case, got: tuple[Any, Any], reference: dict[str, Any], threads: int,
               engine: str | None) -> tuple[float, float | None]:
    """(max box error, max crossing probability error or None) of a case's output against
    PyTorch float64's; WrongResults past the case's bounds."""
    s = case.shape
    if case.dtype == "i8":
        bound = INT8_BOX_TOLERANCE_2D if s.crossing else INT8_BOX_TOLERANCE
        crossing_bound, culprit = INT8_CROSSING_TOLERANCE, lambda: f"the quantized engine ({engine})"
    else:
        per_step = REFERENCE_TOLERANCE_PER_STEP_2D if s.crossing else REFERENCE_TOLERANCE_PER_STEP
        bound, crossing_bound = per_step * s.horizon, CROSSING_TOLERANCE
        culprit = blas_culprit
    where = f"{case.name}, {threads} thread(s):"
    error = check(f"{where} boxes differ from PyTorch float64's over {s.horizon} steps",
                  max_abs(got[0].reshape(-1, s.box_dim),
                          reference[reference_name("boxes", case.hidden, s)][:case.batch * s.horizon]),
                  bound, culprit)
    crossing_error = None
    if s.crossing:
        want = reference[reference_name("crossing", case.hidden, s)][:case.batch * s.horizon]
        crossing_error = check(f"{where} crossing probabilities differ from PyTorch float64's",
                               max_abs(got[1].reshape(-1, 2), want), crossing_bound, culprit)
    return error, crossing_error


def result_row(case: Case, threads: int, timing: tuple[float, float, int, int], error: float,
               crossing_error: float | None) -> dict[str, Any]:
    """A case's entry in the JSON's results; timing as time_call returns it."""
    med, best, n, calls = timing
    s = case.shape
    return {"name": case.name, "dtype": case.dtype, "hidden": case.hidden, "shape": s.name,
            "observe": s.observe, "horizon": s.horizon, "attribute": s.attribute, "batch": case.batch,
            "threads": threads, "median_s": med, "min_s": best, "samples": n, "calls_per_sample": calls,
            "us_per_ped": 1e6 * med / case.batch,
            "gflops": case.flops_per_pedestrian() * case.batch / med * 1e-9, "max_abs_error": error,
            "crossing": s.crossing, "crossing_max_abs_error": crossing_error}


def run_document(results: list[dict[str, Any]], threads: int, quick: bool, engine: str | None,
                 selftest_errors: dict[str, float], selftest_errors_2d: dict[str, float]) -> dict[str, Any]:
    """The run's JSON: the results with the library, BLAS and environment they ran on."""
    import torch

    return {
        "implementation": "pytorch", "torch_version": torch.__version__,
        "torch_config": torch.__config__.show(), "torch_parallel_info": torch.__config__.parallel_info(),
        "blas_loaded": loaded_blas(), "openblas_core": openblas_core(),
        "selftest_max_abs_error": selftest_errors, "selftest_max_abs_error_2d_px": selftest_errors_2d,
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
        "threads": threads, "quick": quick, "results": results}


def run(data: str, threads: int, quick: bool, pattern: str | None,
        engine_request: str | None = None) -> dict[str, Any]:
    # Before torch (and its BLAS) starts any thread pool.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    import torch

    torch.set_num_threads(threads)
    tracks, _ = safetensors_io.load_file(os.path.join(data, "inputs.safetensors"))
    reference, _ = safetensors_io.load_file(os.path.join(data, "reference.safetensors"))
    cases = [c for c in all_cases() if pattern is None or re.search(pattern, c.name)]
    engine = set_quantized_engine(cases, engine_request)
    # Metres and pixels apart.
    selftest_errors: dict[str, float] = {}
    selftest_errors_2d: dict[str, float] = {}
    models: dict[tuple[int, str, bool], tuple[Any, dict[str, str]]] = {}
    warmup_s, sample_s, samples, budget_s = (0.05, 0.01, 5, 0.5) if quick else (0.3, 0.05, 15, 4.0)
    results = []
    for case in cases:
        s = case.shape
        key = (case.hidden, case.dtype, s.crossing)
        if key not in models:
            models[key] = load_model(data, case, threads, selftest_errors, selftest_errors_2d)
        model, meta = models[key]
        obs = torch.from_numpy(tracks[inputs_name(s)][:case.batch * s.observe].reshape(
            case.batch, s.observe, s.box_dim)).to(module_dtype(case.dtype)).contiguous()
        opts = forward_options(meta, s)

        def predict() -> Any:
            with torch.inference_mode():
                return forward(model, obs, s, opts)

        # The timed call's own output, at this batch size: BLAS kernels differ by size,
        # and dynamic quantization's input scales by batch.
        error, crossing_error = check_case(case, predict(), reference, threads, engine)
        t = result_row(case, threads, time_call(predict, warmup_s, sample_s, samples, budget_s), error,
                       crossing_error)
        results.append(t)
        print(f"{case.name}  threads {threads}  {t['us_per_ped']:10.1f} us/ped  {t['gflops']:6.1f} GFLOP/s",
              file=sys.stderr)
    return run_document(results, threads, quick, engine, selftest_errors, selftest_errors_2d)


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
    m.add_argument("--hidden", type=int, nargs="+", default=list(HIDDEN_SIZES), help="hidden sizes")
    r = sub.add_parser("run", help="time PyTorch; JSON on stdout or -o")
    r.add_argument("--data", required=True, help="directory written by make-data")
    r.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    r.add_argument("--quick", action="store_true", help="short warm-up and few samples (while developing)")
    r.add_argument("--filter", help="regex over case names, as --benchmark_filter")
    r.add_argument("--quantized-engine", help="torch.backends.quantized.engine of the i8 cases (default: the "
                                              f"first supported of {', '.join(QUANTIZED_ENGINES)})")
    a = sub.add_parser("accuracy", help="BF16 and float errors of `bboxpred predict`; JSON on stdout or -o")
    a.add_argument("--data", required=True, help="directory written by make-data")
    a.add_argument("--cli", required=True, help="the bboxpred program")
    a.add_argument("--out", help="directory for the predictions (default: --data)")
    for q in (r, a):
        q.add_argument("-o", "--output", help="write the JSON here instead of stdout")
    args = p.parse_args(argv)
    if args.command == "make-data":
        make_data(args.out, tuple(args.hidden))
        return 0
    if args.command == "run" and args.threads < 1:
        p.error("--threads must be positive")
    try:
        report = (accuracy(args.data, args.cli, args.out or args.data) if args.command == "accuracy"
                  else run(args.data, args.threads, args.quick, args.filter, args.quantized_engine))
    except RuntimeError as e:  # WrongResults too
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
