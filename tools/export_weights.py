#!/usr/bin/python3
"""Convert a PV-LSTM checkpoint into a bboxpred weights file (docs/weights-format.md).

The input is what the public training code saves (model_1e-05_<hidden>.pkl:
docs/from-pytorch.md), the same under DataParallel (the `module.` prefix is stripped,
with a note), or a .safetensors file, whose metadata supplies the options not given
(fps included) and whose crossing_threshold and uncertainty are kept unless an option
changes the model they were fitted to (a note says they were dropped; --dtype does not
count: rounding the weights moves predictions far less than the residuals they describe,
and the self-test bounds it); a whole pickled
module (torch.save(net)) only with --trust-pickle, as unpickling runs code from the file.
The output holds every tensor converted to --dtype, the metadata the C++ loader reads and
a self-test: synthetic tracks and PyTorch's boxes for them from the weights as stored.
The box dimension comes from the tensors (4 wide: the 2D task); a contradicting --task is
refused, and so is what the loader's default limits would refuse (steps, hidden size,
self-test size) and an output naming the input.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
from typing import Any, Mapping

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402
from report_md import same_file  # noqa: E402
from pvlstm_torch import (BOX_DIMS, DECODERS, HARDTANH_LIMIT, IMAGE_SIZE, INPUT_FRAMES, TASK_2D,  # noqa: E402
                          TASKS, TASKS_3D)

FORMAT = "bboxpred-pvlstm/1"
CLAMPS = ("reference", "none")
PRODUCER = "bboxpred tools/export_weights.py"
# Keys computed here; extra metadata may not contradict them.
_COMPUTED = ("format", "task", "box_dim", "hidden_size", "observe", "predict", "decoder", "clamp",
             "input_frame", "hardtanh_limit", "image_size", "fps", "selftest")
# The loader's defaults (include/bboxpred/limits.hpp): a file past them would be refused.
MAX_STEPS = 1000            # Limits::maxSteps, observe and predict
MAX_HIDDEN = 4096           # Limits::maxHiddenSize
MAX_SELFTEST_FLOPS = 2e10   # Limits::maxSelfTestFlops, tracks x PVLSTM::flopsPerPedestrian
# Free-text keys a .safetensors input carries over when the model's shape is unchanged:
# they were fitted to its network (tools/train.py, tools/calibrate_uncertainty.py).
CARRIED = ("crossing_threshold", "uncertainty")
# Default frame rate of the self-test tracks per box dimension (3D: nuScenes-like, 2D: JAAD).
DEFAULT_FPS = {6: 2.0, 4: 30.0}
# Tensor name prefixes every model needs, and those of its encoder and head.
_ALWAYS = ("speed_encoder.", "speed_decoder.", "fc_speed.")
_ATTRIBUTE = ("attrib_decoder.", "pos_embedding.", "fc_attrib.")
_CROSSING = ("crossing_decoder.", "pos_embedding.", "fc_crossing.")


class ExportError(ValueError):
    pass


def check_task(task: str) -> bool:
    """Whether the task has the attribute head; refuses unknown tasks."""
    if task not in TASKS:
        hint = f" (the 2D task is {TASK_2D})" if "2D" in task else ""
        raise ExportError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}{hint}")
    return task == "3D_bounding_box-attribute"


def format_number(x: float) -> str:
    """A metadata decimal: 100 for 100.0, the shortest round-tripping form otherwise."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 2**53 else repr(x)


def parse_hardtanh_limit(text: Any) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ExportError(f"hardtanh limit must be a number, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ExportError(f"hardtanh limit must be a finite number > 0, got {text!r}")
    return value


def parse_image_size(text: Any) -> tuple[float, float]:
    """'<W>x<H>' (or a pair) -> (W, H), both finite and > 0."""
    parts = [str(v) for v in text] if isinstance(text, (tuple, list)) else str(text).lower().split("x")
    try:
        w, h = (float(v) for v in parts)
    except ValueError:  # not two numbers
        raise ExportError(f"image size must be WxH (e.g. 1920x1080), got {text!r}") from None
    if not all(np.isfinite(v) and v > 0 for v in (w, h)):
        raise ExportError(f"image size must be positive, got {text!r}")
    return w, h


def checkpoint_box_dim(tensors: Mapping[str, Any]) -> int | None:
    """4 or 6 from the input width of speed_encoder.weight_ih_l0 (None when absent)."""
    try:
        return pvlstm_torch.box_dim_of(tensors)
    except KeyError:
        return None
    except ValueError as e:
        raise ExportError(str(e)) from None


def _to_float64(name: str, value: Any) -> np.ndarray:
    if not isinstance(value, (torch.Tensor, np.ndarray)):
        raise ExportError(f"entry {name!r} is a {type(value).__name__}, not a tensor")
    if not (value.is_floating_point() if isinstance(value, torch.Tensor) else value.dtype.kind == "f"):
        raise ExportError(f"tensor {name!r} has dtype {value.dtype}, expected a floating-point type")
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().to(torch.float64).numpy()
    return value.astype(np.float64)


def validate_checkpoint(state: Mapping[str, Any], task: str) -> tuple[int, bool, dict[str, np.ndarray]]:
    """(hidden size, is P-LSTM, tensors as float64) of a PV-LSTM state_dict, or
    an ExportError naming the first offending key."""
    attribute = check_task(task)
    if not isinstance(state, Mapping):
        raise ExportError(f"expected a state_dict (names to tensors), got {type(state).__name__}")
    tensors = {str(k): _to_float64(str(k), v) for k, v in state.items()}

    anchor = "speed_encoder.weight_hh_l0"
    if anchor not in tensors:
        near = [k for k in tensors if k.endswith("." + anchor)]
        if near:
            raise ExportError(f"missing tensor {anchor!r}; the checkpoint has {near[0]!r}: its keys carry "
                              f"the prefix {near[0][:-len(anchor)]!r}, which only 'module.' (DataParallel) "
                              "is stripped of")
        raise ExportError(f"missing tensor {anchor!r}: not a PV-LSTM checkpoint")
    shape = tensors[anchor].shape
    if len(shape) != 2 or shape[1] < 1 or shape[0] != 4 * shape[1]:
        raise ExportError(f"tensor {anchor!r} has shape {list(shape)}, expected [4H, H]")
    hidden = int(shape[1])
    box_dim = checkpoint_box_dim(tensors)
    if box_dim is None:
        raise ExportError("missing tensor 'speed_encoder.weight_ih_l0' (needed by every task)")
    if BOX_DIMS[task] != box_dim:
        kind = {4: "2D model (boxes x, y, w, h)", 6: "3D model (boxes x, y, z, w, h, d)"}[box_dim]
        hint = TASK_2D if box_dim == 4 else " or ".join(TASKS_3D)
        raise ExportError(f"the checkpoint holds a {kind}: speed_encoder.weight_ih_l0 is {box_dim} wide, but "
                          f"--task {task} needs {BOX_DIMS[task]}; give --task {hint}")

    expected = pvlstm_torch.required_keys(hidden, box_dim)
    for name in tensors:
        if name not in expected:
            raise ExportError(f"unexpected tensor {name!r}: not a parameter of the PV-LSTM module")
    plstm = not any(k.startswith("pos_encoder.") for k in tensors)
    needed = (_ALWAYS + (() if plstm else ("pos_encoder.",)) + (_ATTRIBUTE if attribute else ())
              + (_CROSSING if task == TASK_2D else ()))
    for name in expected:
        if name.startswith(needed) and name not in tensors:
            raise ExportError(f"missing tensor {name!r} (needed by task {task})")
    for name, value in tensors.items():
        if tuple(value.shape) != expected[name]:
            raise ExportError(f"tensor {name!r} has shape {list(value.shape)}, expected "
                              f"{list(expected[name])} for hidden size {hidden}")
        bad = ~np.isfinite(value)
        if bad.any():
            where = tuple(int(i[0]) for i in np.nonzero(bad))
            raise ExportError(f"tensor {name!r} holds a non-finite value ({value[where]} at {list(where)})")
    return hidden, plstm, tensors


def synthetic_tracks(count: int, observe: int, seed: int, fps: float = 2.0) -> np.ndarray:
    """[count, observe, 6] plausible pedestrian boxes (camera frame, metres). The last track
    walks outward at x = 99.5 (from 4 tracks on, the one before it at x = -99.5), to reach
    the [-100, 100] clamp. Values are multiples of 2^-12, exact in float32 as are their
    differences, so a float32 run sees exactly the double inputs."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / fps
    tracks = np.empty((count, observe, 6))
    back = np.arange(observe - 1, -1, -1, dtype=np.float64)[:, None]  # frames before the last
    for i in range(count):
        speed = float(np.clip(rng.normal(1.3, 0.2), 0.5, 2.0))
        side = 1.0 if count >= 2 and i == count - 1 else -1.0 if count >= 4 and i == count - 2 else 0.0
        if side:
            heading = rng.uniform(-0.35, 0.35) + (0.0 if side > 0 else np.pi)
            last = np.array([side * (99.5 + rng.uniform(-0.4, 0.4)), rng.uniform(0, 2), rng.uniform(15, 40)])
        else:
            heading = rng.uniform(0, 2 * np.pi)
            last = np.array([rng.uniform(-8, 8), rng.uniform(0, 2), rng.uniform(4, 40)])
        step = speed * dt * np.array([np.cos(heading), 0.0, np.sin(heading)])
        if last[2] - (observe - 1) * step[2] < 3.0:
            step[2] = -step[2]  # keep the whole track in front of the camera
        centres = last - back * step + rng.normal(0, [0.02, 0.01, 0.02], (observe, 3))
        size = np.array([0.6, 1.7, 0.7]) * (1 + rng.normal(0, 0.05, 3))
        sizes = size * (1 + rng.normal(0, 0.01, (observe, 3)))
        tracks[i] = np.concatenate([centres, sizes], axis=1)
    return np.round(tracks * 4096) / 4096


def synthetic_tracks_2d(count: int, observe: int, seed: int, fps: float = 30.0,
                        image_size: tuple[float, float] = IMAGE_SIZE, speed_scale: float = 1.0) -> np.ndarray:
    """[count, observe, 4] plausible pedestrian boxes (x, y, w, h) in pixels of a W x H
    frame, walking about 1.3 m/s (times speed_scale) seen at 10-40 m. The last track walks
    out of the right edge (last centre 0.5-3 px inside it), from 3 tracks on the one before
    it out of the left edge, from 4 on the one before that out of the bottom, to reach the
    image clamp. Values are multiples of 2^-12 (exact in float32 up to 4096 px)."""
    rng = np.random.default_rng(seed)
    width, height = image_size
    back = np.arange(observe - 1, -1, -1, dtype=np.float64)[:, None]
    tracks = np.empty((count, observe, 4))
    for i in range(count):
        edge = count - 1 - i  # 0: right, 1: left, 2: bottom
        h = rng.uniform(0.08, 0.35) * height
        w = h * rng.uniform(0.35, 0.45)
        # 1.3 m/s of a 1.7 m tall person: 1.3 / 1.7 heights per second.
        px = speed_scale * float(np.clip(rng.normal(1.3, 0.2), 0.5, 2.0)) / 1.7 * h / fps
        heading = rng.uniform(-0.5, 0.5) + (np.pi if rng.random() < 0.5 else 0.0)
        last = np.array([rng.uniform(0.2, 0.8) * width, rng.uniform(0.4, 0.7) * height])
        if count >= 2 and edge == 0:
            heading, last[0] = rng.uniform(-0.3, 0.3), width - rng.uniform(0.5, 3.0)
        elif count >= 3 and edge == 1:
            heading, last[0] = np.pi + rng.uniform(-0.3, 0.3), rng.uniform(0.5, 3.0)
        elif count >= 4 and edge == 2:
            heading, last[1] = np.pi / 2 + rng.uniform(-0.3, 0.3), height - rng.uniform(0.5, 3.0)
        step = px * np.array([np.cos(heading), 0.3 * np.sin(heading) if edge != 2 else np.sin(heading)])
        centres = last - back * step + rng.normal(0, 0.3, (observe, 2))
        # Growing or shrinking boxes as the person nears or leaves the camera.
        growth = 1 + rng.uniform(-0.004, 0.004) * (-back)
        sizes = np.array([w, h]) * growth * (1 + rng.normal(0, 0.005, (observe, 2)))
        tracks[i] = np.concatenate([centres, sizes], axis=1)
    return np.round(tracks * 4096) / 4096


def selftest(tensors64: dict[str, np.ndarray], tensors32: dict[str, np.ndarray], observed: np.ndarray,
             predict: int, decoder: str, attribute: bool, clamp: bool, input_frame: str = "absolute",
             crossing: bool = False, hardtanh_limit: float | None = None,
             image_size: tuple[float, float] = IMAGE_SIZE) -> dict[str, Any]:
    """The `selftest` value of docs/weights-format.md for `observed`."""
    runs = []
    for tensors, dtype in ((tensors64, torch.float64), (tensors32, torch.float32)):
        model = pvlstm_torch.model_from_tensors(tensors, dtype, attribute, crossing)
        boxes, probs = pvlstm_torch.predict_boxes(model, observed, predict, decoder, attribute, clamp,
                                                  input_frame, crossing, hardtanh_limit, image_size)
        runs.append((boxes.double().numpy(), None if probs is None else probs.double().numpy()))
    (boxes64, probs64), (boxes32, probs32) = runs
    if not np.isfinite(boxes64).all() or (probs64 is not None and not np.isfinite(probs64).all()):
        raise ExportError("the self-test prediction is not finite: the weights are unusable")
    if not np.isfinite(boxes32).all() or (probs32 is not None and not np.isfinite(probs32).all()):
        raise ExportError("the self-test prediction overflows float32: the weights are unusable")
    head = "crossing" if crossing else "attributes" if attribute else None
    out: dict[str, Any] = {"observed": observed.tolist(), "predicted": boxes64.tolist()}
    if head:
        out[head] = probs64.tolist()
    out["f32_error"] = float(np.max(np.abs(boxes32 - boxes64)))
    if head:
        out["f32_crossing_error" if crossing else "f32_attr_error"] = float(np.max(np.abs(probs32 - probs64)))
    return out


def task_options(task: str, decoder: str | None, input_frame: str, hardtanh_limit: float | None,
                 image_size: Any) -> tuple[str, float | None, tuple[float, float] | None]:
    """(decoder, hardtanh limit, image size) of `task`, the defaults filled in and the 2D
    ones parsed; refuses the 2D options on a 3D task and the 3D input frames on the 2D one."""
    is_2d = task == TASK_2D
    if decoder is None:
        decoder = "feedback" if is_2d else "last_velocity"
    if is_2d:
        hardtanh_limit = parse_hardtanh_limit(HARDTANH_LIMIT if hardtanh_limit is None else hardtanh_limit)
        image_size = parse_image_size(IMAGE_SIZE if image_size is None else image_size)
        if input_frame != "absolute":
            raise ExportError(f"the 2D task has no input frame {input_frame!r} (absolute only)")
    elif hardtanh_limit is not None or image_size is not None:
        raise ExportError(f"--hardtanh-limit and --image-size apply to the 2D task only, not {task}")
    return decoder, hardtanh_limit, image_size


def check_options(observe: int, predict: int, decoder: str, clamp: str, dtype: str, input_frame: str,
                  selftest_count: int) -> None:
    """Refuses short lengths and unknown choices (export()'s callers have no argparse choices)."""
    if observe < 2:
        raise ExportError(f"--observe must be at least 2 (one velocity), got {observe}")
    if predict < 1:
        raise ExportError(f"--predict must be at least 1, got {predict}")
    if max(observe, predict) > MAX_STEPS:
        raise ExportError(f"--observe {observe} / --predict {predict}: at most {MAX_STEPS} steps each, "
                          "the loader's limit (Limits::maxSteps)")
    for name, value, allowed in (("decoder", decoder, DECODERS), ("clamp", clamp, CLAMPS), ("dtype", dtype,
                                  safetensors_io.DTYPES), ("input_frame", input_frame, INPUT_FRAMES)):
        if value not in allowed:
            raise ExportError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
    if selftest_count < 0:
        raise ExportError(f"the self-test count cannot be negative, got {selftest_count}")


def check_selftest_size(hidden: int, plstm: bool, task: str, observe: int, predict: int, count: int) -> None:
    """Refuses, before the tracks are made, a model or self-test the loader would refuse."""
    if hidden > MAX_HIDDEN:
        raise ExportError(f"hidden size {hidden}: at most {MAX_HIDDEN}, the loader's limit (Limits::maxHiddenSize)")
    # As PVLSTM::flopsPerPedestrian: the gate products of every encoder and decoder step.
    head = task != TASKS[0]  # the attribute or crossing decoder runs beside the speed decoder
    steps = observe - 1 + (0 if plstm else observe) + predict * (2 if head else 1)
    flops = count * steps * 2 * 4 * hidden * (BOX_DIMS[task] + hidden)
    if flops > MAX_SELFTEST_FLOPS:
        raise ExportError(f"--selftest-count {count}: the self-test would take {flops:.3g} floating-point "
                          f"operations, over the loader's limit of {MAX_SELFTEST_FLOPS:.3g} "
                          "(Limits::maxSelfTestFlops)")


def stored_tensors(tensors: dict[str, np.ndarray], dtype: str) -> dict[str, np.ndarray]:
    """The tensors as `dtype` will store them, as float64; refuses one that overflows."""
    stored = {k: safetensors_io.round_trip(v, dtype) for k, v in tensors.items()}
    for name, value in stored.items():
        if not np.isfinite(value).all():
            raise ExportError(f"tensor {name!r} does not fit in {dtype} (it overflows to infinity)")
    return stored


def file_metadata(task: str, hidden: int, observe: int, predict: int, decoder: str, clamp: str,
                  input_frame: str, fps: float | None, hardtanh_limit: float | None,
                  image_size: tuple[float, float] | None, extra: Mapping[str, str] | None) -> dict[str, str]:
    """The metadata of docs/weights-format.md but the self-test, with the free-text `extra`."""
    metadata = {"format": FORMAT, "task": task, "box_dim": str(BOX_DIMS[task]),
                "hidden_size": str(hidden), "observe": str(observe), "predict": str(predict),
                "decoder": decoder, "clamp": clamp, "producer": PRODUCER}
    if task == TASK_2D:
        metadata["hardtanh_limit"] = format_number(hardtanh_limit)
        metadata["image_size"] = f"{format_number(image_size[0])}x{format_number(image_size[1])}"
    if input_frame != "absolute":
        metadata["input_frame"] = input_frame
    if fps is not None:
        metadata["fps"] = format_number(fps)
    for k, v in (extra or {}).items():
        if k in _COMPUTED:
            raise ExportError(f"metadata key {k!r} is computed by the exporter and cannot be given")
        if not isinstance(v, str):
            raise ExportError(f"metadata value of {k!r} must be a string")
        metadata[k] = v
    return metadata


def export(state_dict: Mapping[str, Any], path: str | os.PathLike, task: str, observe: int, predict: int,
           decoder: str | None = None, clamp: str = "reference", dtype: str = "F32",
           selftest_count: int = 4, seed: int = 0, extra_metadata: Mapping[str, str] | None = None,
           fps: float | None = None, input_frame: str = "absolute", hardtanh_limit: float | None = None,
           image_size: Any = None, selftest_speed: float = 1.0) -> dict[str, str]:
    """Write `state_dict` as a bboxpred weights file; returns the metadata written.

    decoder: by default the public code's, last_velocity for 3D, feedback for 2D. fps, the
    training data's rate, is written as 'fps' when given and sets the rate of the self-test
    tracks (else DEFAULT_FPS). The 2D task writes hardtanh_limit and image_size (default
    100 and 1920x1080; selftest_speed scales its self-test tracks' walk); an input_frame
    other than absolute is written as 'input_frame'. extra_metadata adds free-text keys
    (`producer`, `source`, `training`, ...), never computed ones.
    """
    attribute = check_task(task)
    is_2d = task == TASK_2D
    decoder, hardtanh_limit, image_size = task_options(task, decoder, input_frame, hardtanh_limit, image_size)
    check_options(observe, predict, decoder, clamp, dtype, input_frame, selftest_count)
    rate = DEFAULT_FPS[BOX_DIMS[task]] if fps is None else fps  # of the self-test tracks
    if not (rate > 0 and np.isfinite(rate)):
        raise ExportError(f"fps must be a finite number > 0, got {fps}")
    hidden, plstm, tensors = validate_checkpoint(state_dict, task)
    check_selftest_size(hidden, plstm, task, observe, predict, selftest_count)
    # The self-test must describe the file, so it runs on the weights as stored.
    stored = stored_tensors(tensors, dtype)
    metadata = file_metadata(task, hidden, observe, predict, decoder, clamp, input_frame, fps, hardtanh_limit,
                             image_size, extra_metadata)
    if selftest_count:
        observed = (synthetic_tracks_2d(selftest_count, observe, seed, rate, image_size, selftest_speed)
                    if is_2d else synthetic_tracks(selftest_count, observe, seed, rate))
        as_f32 = {k: v.astype(np.float32) for k, v in stored.items()}
        test = selftest(stored, as_f32, observed, predict, decoder, attribute, clamp == "reference",
                        input_frame, is_2d, hardtanh_limit, image_size or IMAGE_SIZE)
        metadata["selftest"] = json.dumps(test, separators=(",", ":"), allow_nan=False)
    try:
        safetensors_io.save_file(stored, path, metadata, dtype=dtype)
    except OSError as e:
        raise ExportError(f"cannot write {os.fspath(path)}: {e.strerror or e}") from None
    return metadata


def strip_dataparallel(state: Mapping[str, Any]) -> tuple[Mapping[str, Any], bool]:
    """The state_dict without the `module.` prefix nn.DataParallel (and
    DistributedDataParallel) puts on every key, and whether it had one. Only a prefix on
    every key is stripped: a mixed state_dict is left for the validation to name."""
    if state and all(isinstance(k, str) and k.startswith("module.") for k in state):
        return {k[len("module."):]: v for k, v in state.items()}, True
    return state, False


def _unpickle_trusted(path: str) -> Any:
    # The module's class must be importable to rebuild it; the user's current directory
    # (where the training code usually lives) is searched after everything else.
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except (ModuleNotFoundError, AttributeError) as e:
        raise ExportError(f"{path}: cannot unpickle the module: {e}; run from the directory holding the code "
                          "that defined it (or add it to PYTHONPATH)") from None
    except Exception as e:
        raise ExportError(f"{path}: cannot read the checkpoint ({type(e).__name__}: {e})") from None


def _load_torch(path: str, trust_pickle: bool) -> Any:
    """The state_dict of a torch.save checkpoint."""
    if not os.path.isfile(path):
        raise ExportError(f"{path}: no such file" if not os.path.exists(path) else f"{path}: not a file")
    try:
        # weights_only: a state_dict needs no arbitrary unpickling.
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        # The safe unpickler met a class: most often a whole module, torch.save(net).
        # Other unpickling errors are damaged or foreign files.
        what = str(e).split("error:")[-1].strip()
        if not any(w in str(e) for w in ("Unsupported class", "Unsupported global", "GLOBAL")):
            raise ExportError(f"{path}: cannot read the checkpoint (not a torch.save file, or a damaged "
                              f"one: {what})") from None
        if not trust_pickle:
            raise ExportError(
                f"{path} holds pickled Python objects, not just tensors ({what}): a whole module saved "
                "with torch.save(net)? Unpickling it would run code from the file. Re-save its weights "
                "where it was made with torch.save(net.state_dict(), 'model.pkl'), or pass --trust-pickle "
                "if you trust the file") from None
        obj = _unpickle_trusted(path)
    except Exception as e:  # torch raises pickle, zip and runtime errors alike
        raise ExportError(f"{path}: cannot read the checkpoint ({type(e).__name__}: {e})") from None
    if isinstance(obj, torch.nn.Module):
        obj = obj.state_dict()
    if isinstance(obj, Mapping) and isinstance(obj.get("state_dict"), Mapping):
        obj = obj["state_dict"]
    if not isinstance(obj, Mapping):
        raise ExportError(f"{path}: expected a state_dict or a module, got {type(obj).__name__}")
    return obj


def _load_input(path: str, trust_pickle: bool = False) -> tuple[Mapping[str, Any], dict[str, str]]:
    """(state_dict, metadata) of a .safetensors file or a torch.save checkpoint."""
    meta: dict[str, str] = {}
    if not path.endswith(".safetensors"):
        state = _load_torch(path, trust_pickle)
    else:
        try:
            state, meta = safetensors_io.load_file(path)
        except (safetensors_io.SafetensorsError, OSError) as e:
            raise ExportError(f"{path}: {getattr(e, 'strerror', None) or e}") from None
    state, stripped = strip_dataparallel(state)
    if stripped:
        print(f"{os.path.basename(sys.argv[0])}: note: {path}: stripped the 'module.' prefix of every key "
              "(a DataParallel state_dict)", file=sys.stderr)
    return state, meta


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="model_<lr>_<hidden>.pkl saved by the public code, or a .safetensors")
    p.add_argument("-o", "--output", required=True, help="output .safetensors file")
    p.add_argument("--task", help=f"one of {', '.join(TASKS)} (4-wide tensors: {TASK_2D})")
    p.add_argument("--observe", type=int, help="T_obs the model was trained with")
    p.add_argument("--predict", type=int, help="T_pred, the default horizon")
    p.add_argument("--decoder", choices=DECODERS, help="default last_velocity for 3D, feedback for 2D")
    p.add_argument("--clamp", choices=CLAMPS, help="reference (the task's clamp, default) or none")
    p.add_argument("--input-frame", choices=INPUT_FRAMES, help="the model's input frame (default absolute)")
    p.add_argument("--hardtanh-limit", metavar="L", help="2D: the velocity bound +-L, px (default 100)")
    p.add_argument("--image-size", metavar="WxH", help="2D: the frame of the clamp, px (default 1920x1080)")
    p.add_argument("--trust-pickle", action="store_true", help="unpickle a whole module (runs its code)")
    p.add_argument("--dtype", choices=safetensors_io.DTYPES, default="F32", help="stored dtype (default F32)")
    p.add_argument("--selftest-count", type=int, default=4, metavar="N", help="self-test tracks (default 4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the self-test tracks (default 0)")
    p.add_argument("--fps", type=float, help="the training data's frame rate, written as 'fps'")
    p.add_argument("--training", help="free text for the 'training' metadata key")
    return p


def required_options(task: str | None, observe: Any, predict: Any, state: Mapping[str, Any], checkpoint: str,
                     prog: str) -> tuple[str, int, int]:
    """(task, observe, predict), each given or recorded by the input; refuses a missing one."""
    if task is None and checkpoint_box_dim(state) == 4:
        task = TASK_2D  # the only task of 4-wide boxes
        print(f"{prog}: note: {checkpoint}: 4-wide inputs: task {TASK_2D}", file=sys.stderr)
    for name, value in (("--task", task), ("--observe", observe), ("--predict", predict)):
        if value is None:
            raise ExportError(f"{name} is required (the checkpoint does not record it)")
    check_task(task)
    try:
        return task, int(observe), int(predict)
    except ValueError:
        raise ExportError(f"observe and predict must be integers, got {observe!r} and {predict!r}") from None


def source_metadata(args: argparse.Namespace, meta: Mapping[str, str], prog: str) -> dict[str, str]:
    """The free-text keys: the input's name (or the source a bboxpred input records), the
    training (--training replacing the recorded one), and CARRIED while no option changes
    the model the input describes."""
    extra = {"source": os.path.basename(args.checkpoint)}
    extra.update({k: meta[k] for k in ("source", "training") if k in meta})
    if args.training is not None:
        extra["training"] = args.training
    changed = [n for n in ("task", "observe", "predict", "decoder", "clamp", "input_frame", "hardtanh_limit",
                           "image_size") if getattr(args, n) is not None and str(getattr(args, n)) != meta.get(n)]
    for key in (k for k in CARRIED if k in meta):
        if changed:
            print(f"{prog}: note: {args.checkpoint}: '{key}' dropped: it was fitted to the input's "
                  f"{', '.join(changed)}", file=sys.stderr)
        else:
            extra[key] = meta[key]
    return extra


def check_output(args: argparse.Namespace) -> None:
    """Refuses -o naming the input (a link to it included): the input would be lost."""
    if same_file(args.checkpoint, args.output):
        raise ExportError(f"-o {args.output} is the input {args.checkpoint}: write to another path")


def convert(args: argparse.Namespace, prog: str) -> dict[str, str]:
    """export() of args.checkpoint, the options not given taken from its metadata; returns
    the metadata written."""
    if args.task is not None:
        check_task(args.task)  # refuse an unknown task before reading anything
    check_output(args)
    state, meta = _load_input(args.checkpoint, args.trust_pickle)

    def option(name: str, default: str | None = None) -> Any:  # given, else the input's metadata
        return meta.get(name, default) if getattr(args, name) is None else getattr(args, name)
    task, observe, predict = required_options(option("task"), option("observe"), option("predict"), state,
                                              args.checkpoint, prog)
    # A 3D file's stale 2D keys are dropped; given ones are refused by export().
    limit, size = ((option("hardtanh_limit"), option("image_size")) if task == TASK_2D
                   else (args.hardtanh_limit, args.image_size))
    return export(state, args.output, task, observe, predict, decoder=option("decoder"),
                  clamp=option("clamp", "reference"), dtype=args.dtype,
                  input_frame=option("input_frame", "absolute"), selftest_count=args.selftest_count,
                  seed=args.seed, extra_metadata=source_metadata(args, meta, prog),
                  fps=recorded_fps(option("fps"), args), hardtanh_limit=limit, image_size=size)


def recorded_fps(fps: Any, args: argparse.Namespace) -> float | None:
    """--fps, else the input's 'fps' metadata (a string), as a number."""
    try:
        return None if fps is None else float(fps)
    except ValueError:
        raise ExportError(f"{args.checkpoint}: metadata 'fps' = {fps!r} is not a number") from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    torch.set_num_threads(1)
    prog = os.path.basename(sys.argv[0])
    try:
        written = convert(args, prog)
    except (ExportError, safetensors_io.SafetensorsError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"{prog}: error: {e.filename or args.output}: {e.strerror or e}", file=sys.stderr)
        return 1
    test = json.loads(written.get("selftest", "{}"))
    print(f"wrote {args.output}: hidden size {written['hidden_size']}, {written['task']}, {args.dtype}"
          + "".join(f", {k} {test[k]:.3g}" for k in ("f32_error", "f32_attr_error", "f32_crossing_error")
                    if k in test))
    return 0


if __name__ == "__main__":
    sys.exit(main())
