#!/usr/bin/python3
"""Convert a PV-LSTM checkpoint into a bboxpred weights file (docs/weights-format.md).

The input is what the public training code saves (model_1e-05_<hidden>.pkl:
docs/from-pytorch.md), the same under DataParallel (the `module.` prefix is stripped,
with a note), or a .safetensors file; a whole pickled module (torch.save(net)) only with
--trust-pickle, as unpickling runs code from the file. The output holds every tensor
under its own key, converted to --dtype, and the metadata the C++ loader reads, with a
self-test: synthetic tracks and PyTorch's boxes for them from the weights as stored. The
box dimension comes from the tensors (4 wide: the 2D task); a contradicting --task is
refused.

Examples:
  /usr/bin/python3 tools/export_weights.py model_1e-05_512.pkl --task 3D_bounding_box \\
      --observe 4 --predict 4 -o weights/nuscenes.safetensors
  /usr/bin/python3 tools/export_weights.py model_1e-05_512.pkl --task 2D_bounding_box-intention \\
      --observe 16 --predict 16 -o weights/jaad.safetensors   # feedback, hardtanh 100, 1920x1080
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

FORMAT = "bboxpred-pvlstm/1"
TASKS = pvlstm_torch.TASKS
TASK_2D = pvlstm_torch.TASK_2D
CLAMPS = ("reference", "none")
PRODUCER = "bboxpred tools/export_weights.py"
# Keys computed here; extra metadata may not contradict them.
_COMPUTED = ("format", "task", "box_dim", "hidden_size", "observe", "predict", "decoder", "clamp",
             "input_frame", "hardtanh_limit", "image_size", "fps", "selftest")
# Default frame rate of the self-test tracks per box dimension (3D: nuScenes-like, 2D: JAAD).
DEFAULT_FPS = {6: 2.0, 4: 30.0}

_ALWAYS = ("speed_encoder.", "speed_decoder.", "fc_speed.")
_POS_ENCODER = "pos_encoder."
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
    if isinstance(text, (tuple, list)) and len(text) == 2:
        parts = [str(v) for v in text]
    else:
        parts = str(text).lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        w, h = float(parts[0]), float(parts[1])
    except ValueError:
        raise ExportError(f"image size must be WxH (e.g. 1920x1080), got {text!r}") from None
    if not all(np.isfinite(v) and v > 0 for v in (w, h)):
        raise ExportError(f"image size must be positive, got {text!r}")
    return w, h


def checkpoint_box_dim(tensors: Mapping[str, Any]) -> int | None:
    """4 or 6 from the input width of speed_encoder.weight_ih_l0 (None when absent)."""
    if "speed_encoder.weight_ih_l0" not in tensors:
        return None
    try:
        return pvlstm_torch.box_dim_of(tensors)
    except ValueError as e:
        raise ExportError(str(e)) from None


def check_task_matches(task: str, box_dim: int) -> None:
    """Refuse a task whose box dimension contradicts the tensors'."""
    want = pvlstm_torch.BOX_DIMS[task]
    if want != box_dim:
        kind = {4: "2D model (boxes x, y, w, h)", 6: "3D model (boxes x, y, z, w, h, d)"}[box_dim]
        hint = TASK_2D if box_dim == 4 else " or ".join(pvlstm_torch.TASKS_3D)
        raise ExportError(f"the checkpoint holds a {kind}: speed_encoder.weight_ih_l0 is {box_dim} wide, but "
                          f"--task {task} needs {want}; give --task {hint}")


def _to_float64(name: str, value: Any) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        if not value.is_floating_point():
            raise ExportError(f"tensor {name!r} has dtype {value.dtype}, expected a floating-point type")
        return value.detach().cpu().to(torch.float64).numpy()
    if isinstance(value, np.ndarray):
        if value.dtype.kind != "f":
            raise ExportError(f"tensor {name!r} has dtype {value.dtype}, expected a floating-point type")
        return value.astype(np.float64)
    raise ExportError(f"entry {name!r} is a {type(value).__name__}, not a tensor")


def validate_checkpoint(state: Mapping[str, Any], task: str) -> tuple[int, bool, dict[str, np.ndarray]]:
    """(hidden size, is P-LSTM, tensors as float64) of a PV-LSTM state_dict, or
    an ExportError naming the first offending key."""
    attribute = check_task(task)
    if not isinstance(state, Mapping):
        raise ExportError(f"expected a state_dict (a mapping of names to tensors), got {type(state).__name__}")
    tensors = {str(k): _to_float64(str(k), v) for k, v in state.items()}

    anchor = "speed_encoder.weight_hh_l0"
    if anchor not in tensors:
        near = [k for k in tensors if k.endswith("." + anchor)]
        if near:
            prefix = near[0][:-len(anchor)]
            raise ExportError(f"missing tensor {anchor!r}; the checkpoint has {near[0]!r}: its keys carry the "
                              f"prefix {prefix!r}, which only 'module.' (DataParallel) is stripped of")
        raise ExportError(f"missing tensor {anchor!r}: not a PV-LSTM checkpoint")
    shape = tensors[anchor].shape
    if len(shape) != 2 or shape[1] < 1 or shape[0] != 4 * shape[1]:
        raise ExportError(f"tensor {anchor!r} has shape {list(shape)}, expected [4H, H]")
    hidden = int(shape[1])
    box_dim = checkpoint_box_dim(tensors)
    if box_dim is None:
        raise ExportError("missing tensor 'speed_encoder.weight_ih_l0' (needed by every task)")
    check_task_matches(task, box_dim)

    expected = pvlstm_torch.required_keys(hidden, box_dim)
    for name in tensors:
        if name not in expected:
            raise ExportError(f"unexpected tensor {name!r}: not a parameter of the PV-LSTM module")
    pos_keys = [k for k in expected if k.startswith(_POS_ENCODER)]
    plstm = not any(k in tensors for k in pos_keys)
    needed = [k for k in expected if k.startswith(_ALWAYS)]
    if not plstm:
        needed += pos_keys
    if attribute:
        needed += [k for k in expected if k.startswith(_ATTRIBUTE)]
    if task == TASK_2D:
        needed += [k for k in expected if k.startswith(_CROSSING) and k not in needed]
    for name in needed:
        if name not in tensors:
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
    """[count, observe, 6] plausible pedestrian boxes (camera frame, metres).

    The last track walks outward at x = 99.5 (and, from 4 tracks on, the one
    before it at x = -99.5) so that the [-100, 100] clamp is exercised. Values
    are multiples of 2^-12: exact in float32, and so are their differences, so
    a float32 run sees exactly the double inputs.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / fps
    tracks = np.empty((count, observe, 6))
    back = np.arange(observe - 1, -1, -1, dtype=np.float64)[:, None]  # frames before the last
    for i in range(count):
        speed = float(np.clip(rng.normal(1.3, 0.2), 0.5, 2.0))
        if count >= 2 and i == count - 1:
            side = 1.0
        elif count >= 4 and i == count - 2:
            side = -1.0
        else:
            side = 0.0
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
                        image_size: tuple[float, float] = pvlstm_torch.IMAGE_SIZE,
                        speed_scale: float = 1.0) -> np.ndarray:
    """[count, observe, 4] plausible pedestrian boxes (x, y, w, h) in pixels of a
    W x H frame, walking about 1.3 m/s seen at 10-40 m (speed_scale multiplies it).

    The last track walks out of the right edge (last centre 0.5-3 px inside it), and
    from 3 tracks on the one before it out of the left edge, from 4 on the one before
    that out of the bottom, so that the image clamp of the predictions is exercised.
    Values are multiples of 2^-12 (exact in float32 up to 4096 px, as are their
    differences)."""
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
             image_size: tuple[float, float] = pvlstm_torch.IMAGE_SIZE) -> dict[str, Any]:
    """The `selftest` value of docs/weights-format.md for `observed`."""
    runs = []
    for tensors, dtype in ((tensors64, torch.float64), (tensors32, torch.float32)):
        model = pvlstm_torch.model_from_tensors(tensors, dtype, attribute, crossing)
        boxes, probs = pvlstm_torch.predict_boxes(model, observed, predict, decoder, attribute, clamp, input_frame,
                                                  crossing, hardtanh_limit, image_size)
        runs.append((boxes.double().numpy(), None if probs is None else probs.double().numpy()))
    (boxes64, probs64), (boxes32, probs32) = runs
    if not np.isfinite(boxes64).all() or (probs64 is not None and not np.isfinite(probs64).all()):
        raise ExportError("the self-test prediction is not finite: the weights are unusable")
    head = "crossing" if crossing else "attributes" if attribute else None
    out: dict[str, Any] = {"observed": observed.tolist(), "predicted": boxes64.tolist()}
    if head:
        out[head] = probs64.tolist()
    out["f32_error"] = float(np.max(np.abs(boxes32 - boxes64)))
    if head:
        out["f32_crossing_error" if crossing else "f32_attr_error"] = float(np.max(np.abs(probs32 - probs64)))
    return out


def selftest_2d(tensors64: dict[str, np.ndarray], tensors32: dict[str, np.ndarray], observed: np.ndarray,
                predict: int, decoder: str, clamp: bool, hardtanh_limit: float,
                image_size: tuple[float, float]) -> dict[str, Any]:
    return selftest(tensors64, tensors32, observed, predict, decoder, False, clamp, crossing=True,
                    hardtanh_limit=hardtanh_limit, image_size=image_size)


def export(state_dict: Mapping[str, Any], path: str | os.PathLike, task: str, observe: int, predict: int,
           decoder: str | None = None, clamp: str = "reference", dtype: str = "F32",
           selftest_count: int = 4, seed: int = 0, extra_metadata: Mapping[str, str] | None = None,
           fps: float | None = None, input_frame: str = "absolute", hardtanh_limit: float | None = None,
           image_size: Any = None, selftest_speed: float = 1.0) -> dict[str, str]:
    """Write `state_dict` as a bboxpred weights file; returns the metadata written.

    decoder defaults to last_velocity for the 3D tasks (the public code), feedback for the
    2D one (its public code feeds the velocities back). fps, the training data's rate, is
    written as the 'fps' key (the time base of bboxpred's Tracker) when given, and sets
    the rate of the self-test tracks (default 2 for 3D, 30 for 2D, unrecorded). The 2D task also writes hardtanh_limit (default 100)
    and image_size (default 1920x1080); giving either for a 3D task is an error, as is an
    input_frame other than absolute for the 2D task. selftest_speed scales the walking
    speed of the 2D self-test tracks.

    input_frame other than absolute is written as the 'input_frame' key (absolute files
    carry none, as before the key existed).

    selftest_count 0 writes no self-test. extra_metadata adds free-text keys
    (`producer`, `source`, `training`, ...); it may not override computed ones.
    """
    attribute = check_task(task)
    is_2d = task == TASK_2D
    if decoder is None:
        decoder = "feedback" if is_2d else "last_velocity"
    if is_2d:
        hardtanh_limit = parse_hardtanh_limit(pvlstm_torch.HARDTANH_LIMIT if hardtanh_limit is None
                                              else hardtanh_limit)
        image_size = parse_image_size(pvlstm_torch.IMAGE_SIZE if image_size is None else image_size)
        if input_frame != "absolute":
            raise ExportError(f"the 2D task has no input frame {input_frame!r} (absolute only)")
    elif hardtanh_limit is not None or image_size is not None:
        raise ExportError(f"--hardtanh-limit and --image-size apply to the 2D task only, not {task}")
    recorded_fps = fps
    if fps is None:
        fps = DEFAULT_FPS[4 if is_2d else 6]
    if observe < 2:
        raise ExportError(f"--observe must be at least 2 (one velocity), got {observe}")
    if predict < 1:
        raise ExportError(f"--predict must be at least 1, got {predict}")
    if decoder not in pvlstm_torch.DECODERS:
        raise ExportError(f"decoder must be one of {', '.join(pvlstm_torch.DECODERS)}, got {decoder!r}")
    if clamp not in CLAMPS:
        raise ExportError(f"clamp must be one of {', '.join(CLAMPS)}, got {clamp!r}")
    if input_frame not in pvlstm_torch.INPUT_FRAMES:
        raise ExportError(f"input_frame must be one of {', '.join(pvlstm_torch.INPUT_FRAMES)}, got {input_frame!r}")
    if dtype not in safetensors_io.DTYPES:
        raise ExportError(f"dtype must be one of {', '.join(safetensors_io.DTYPES)}, got {dtype!r}")
    if selftest_count < 0:
        raise ExportError(f"the self-test count cannot be negative, got {selftest_count}")
    if not fps > 0:
        raise ExportError(f"fps must be positive, got {fps}")
    hidden, plstm, tensors = validate_checkpoint(state_dict, task)

    # The self-test must describe the file, so it runs on the weights as stored.
    stored = {k: safetensors_io.round_trip(v, dtype) for k, v in tensors.items()}
    for name, value in stored.items():
        if not np.isfinite(value).all():
            raise ExportError(f"tensor {name!r} does not fit in {dtype} (it overflows to infinity)")

    metadata = {"format": FORMAT, "task": task, "box_dim": str(pvlstm_torch.BOX_DIMS[task]),
                "hidden_size": str(hidden), "observe": str(observe), "predict": str(predict),
                "decoder": decoder, "clamp": clamp, "producer": PRODUCER}
    if is_2d:
        metadata["hardtanh_limit"] = format_number(hardtanh_limit)
        metadata["image_size"] = f"{format_number(image_size[0])}x{format_number(image_size[1])}"
    if input_frame != "absolute":
        metadata["input_frame"] = input_frame
    if recorded_fps is not None:
        metadata["fps"] = format_number(recorded_fps)
    for k, v in (extra_metadata or {}).items():
        if k in _COMPUTED:
            raise ExportError(f"metadata key {k!r} is computed by the exporter and cannot be given")
        if not isinstance(v, str):
            raise ExportError(f"metadata value of {k!r} must be a string")
        metadata[k] = v
    if selftest_count:
        as_f32 = {k: v.astype(np.float32) for k, v in stored.items()}
        observed = (synthetic_tracks_2d(selftest_count, observe, seed, fps, image_size, selftest_speed) if is_2d
                    else synthetic_tracks(selftest_count, observe, seed, fps))
        test = selftest(stored, as_f32, observed, predict, decoder, attribute, clamp == "reference", input_frame,
                        is_2d, hardtanh_limit, image_size or pvlstm_torch.IMAGE_SIZE)
        metadata["selftest"] = json.dumps(test, separators=(",", ":"), allow_nan=False)

    try:
        safetensors_io.save_file(stored, path, metadata, dtype=dtype)
    except OSError as e:
        raise ExportError(f"cannot write {os.fspath(path)}: {e.strerror or e}") from None
    # Re-read what was written: the file's tensors must be the ones the self-test used.
    written, _ = safetensors_io.load_file(path)
    for name, value in stored.items():
        if not np.array_equal(written[name].astype(np.float64), value):
            raise ExportError(f"internal error: tensor {name!r} changed when written")
    return metadata


def strip_dataparallel(state: Mapping[str, Any]) -> tuple[Mapping[str, Any], bool]:
    """The state_dict without the `module.` prefix nn.DataParallel (and
    DistributedDataParallel) puts on every key, and whether it had one. Only a prefix on
    every key is stripped: a mixed state_dict is left for the validation to name."""
    keys = list(state.keys())
    if not keys or not all(isinstance(k, str) and k.startswith("module.") for k in keys):
        return state, False
    stripped = {k[len("module."):]: v for k, v in state.items()}
    return stripped, True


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


def _load_input(path: str, trust_pickle: bool = False) -> tuple[Mapping[str, Any], dict[str, str]]:
    """(state_dict, metadata) of a .safetensors file or a torch.save checkpoint."""
    if path.endswith(".safetensors"):
        try:
            state, meta = safetensors_io.load_file(path)
        except safetensors_io.SafetensorsError as e:
            raise ExportError(f"{path}: {e}") from None
        except OSError as e:
            raise ExportError(f"{path}: {e.strerror or e}") from None
    else:
        if not os.path.isfile(path):
            raise ExportError(f"{path}: no such file" if not os.path.exists(path) else f"{path}: not a file")
        meta = {}
        try:
            # weights_only: a state_dict needs no arbitrary unpickling.
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as e:
            # The safe unpickler met a class: most often a whole module, torch.save(net).
            # Other unpickling errors are damaged or foreign files.
            if not any(w in str(e) for w in ("Unsupported class", "Unsupported global", "GLOBAL")):
                raise ExportError(f"{path}: cannot read the checkpoint (not a torch.save file, or a damaged "
                                  f"one: {str(e).split('error:')[-1].strip()})") from None
            if not trust_pickle:
                what = str(e).split("error:")[-1].strip()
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
        if isinstance(obj, Mapping) and "state_dict" in obj and isinstance(obj["state_dict"], Mapping):
            obj = obj["state_dict"]
        if not isinstance(obj, Mapping):
            raise ExportError(f"{path}: expected a state_dict or a module, got {type(obj).__name__}")
        state = obj
    state, stripped = strip_dataparallel(state)
    if stripped:
        print(f"{os.path.basename(sys.argv[0])}: note: {path}: stripped the 'module.' prefix of every key "
              "(a DataParallel state_dict)", file=sys.stderr)
    return state, meta


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="model_<lr>_<hidden>.pkl saved by the public code, or a .safetensors")
    p.add_argument("-o", "--output", required=True, help="output .safetensors file")
    p.add_argument("--task", help=f"one of {', '.join(TASKS)} (a 4-wide checkpoint without it is {TASK_2D}; "
                                  "the 3D tensors cannot tell their task)")
    p.add_argument("--observe", type=int, help="T_obs the model was trained with")
    p.add_argument("--predict", type=int, help="T_pred, the default horizon")
    p.add_argument("--decoder", choices=pvlstm_torch.DECODERS,
                   help="last_velocity (the 3D public code, default for 3D) or feedback (the 2D public code, "
                        "default for 2D; the 3D paper's text)")
    p.add_argument("--clamp", choices=CLAMPS,
                   help="reference (the task's clamp, default: 3D x, y to [-100, 100] m; 2D x to [0, W], "
                        "y to [0, H] px) or none")
    p.add_argument("--input-frame", choices=pvlstm_torch.INPUT_FRAMES,
                   help="the frame the model was trained to see its input in: absolute (the public code, default) "
                        "or last_observed (each track relative to its last observed centre; 3D only)")
    p.add_argument("--hardtanh-limit", metavar="L",
                   help="2D task: the velocity bound +-L of the public --hardtanh_limit, px (default 100)")
    p.add_argument("--image-size", metavar="WxH", help="2D task: the frame of the clamp, px (default 1920x1080)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="load a whole pickled module (torch.save(net)) with full unpickling, which runs code "
                        "from the file, and export its state_dict()")
    p.add_argument("--dtype", choices=safetensors_io.DTYPES, default="F32", help="stored dtype (default F32)")
    p.add_argument("--selftest-count", type=int, default=4, metavar="N",
                   help="tracks in the self-test batch (default 4, 0 for none)")
    p.add_argument("--seed", type=int, default=0, help="seed of the self-test tracks (default 0)")
    p.add_argument("--fps", type=float,
                   help="the training data's frame rate, recorded as the 'fps' metadata (the time base of "
                        "bboxpred replay and the Tracker), also the rate of the self-test tracks, which walk about "
                        "1.3 m/s (default: not recorded, self-test at 2 for 3D, 30 for 2D)")
    p.add_argument("--training", help="free text for the 'training' metadata key")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    try:
        if args.task is not None:
            check_task(args.task)  # refuse an unknown task before reading anything
        state, meta = _load_input(args.checkpoint, args.trust_pickle)
        task = args.task or meta.get("task")
        if task is None and checkpoint_box_dim(state) == 4:
            task = TASK_2D  # the only task of 4-wide boxes
            print(f"{os.path.basename(sys.argv[0])}: note: {args.checkpoint}: 4-wide inputs: task {TASK_2D}",
                  file=sys.stderr)
        observe = args.observe if args.observe is not None else meta.get("observe")
        predict = args.predict if args.predict is not None else meta.get("predict")
        for name, value in (("--task", task), ("--observe", observe), ("--predict", predict)):
            if value is None:
                raise ExportError(f"{name} is required (the checkpoint does not record it)")
        check_task(task)
        is_2d = task == TASK_2D
        extra = {"source": os.path.basename(args.checkpoint)}
        for k in ("source", "training"):
            if k in meta:
                extra[k] = meta[k]
        if args.training is not None:
            extra["training"] = args.training
        try:
            observe, predict = int(observe), int(predict)
        except ValueError:
            raise ExportError(f"observe and predict must be integers, got {observe!r} and {predict!r}") from None
        limit = args.hardtanh_limit if args.hardtanh_limit is not None else meta.get("hardtanh_limit")
        size = args.image_size if args.image_size is not None else meta.get("image_size")
        if not is_2d:
            if args.hardtanh_limit is not None or args.image_size is not None:
                raise ExportError(f"--hardtanh-limit and --image-size apply to the 2D task only, not {task}")
            limit = size = None  # stale keys of another task's file
        default_decoder = "feedback" if is_2d else "last_velocity"
        written = export(state, args.output, task, observe, predict,
                         decoder=args.decoder or meta.get("decoder", default_decoder),
                         clamp=args.clamp or meta.get("clamp", "reference"), dtype=args.dtype,
                         input_frame=args.input_frame or meta.get("input_frame", "absolute"),
                         selftest_count=args.selftest_count, seed=args.seed, extra_metadata=extra, fps=args.fps,
                         hardtanh_limit=limit, image_size=size)
    except (ExportError, safetensors_io.SafetensorsError) as e:
        print(f"{os.path.basename(sys.argv[0])}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"{os.path.basename(sys.argv[0])}: error: {e.filename or args.output}: {e.strerror or e}",
              file=sys.stderr)
        return 1
    summary = f"wrote {args.output}: hidden size {written['hidden_size']}, {task}, {args.dtype}"
    if "selftest" in written:
        test = json.loads(written["selftest"])
        summary += f", f32_error {test['f32_error']:.3g}"
        for key in ("f32_attr_error", "f32_crossing_error"):
            if key in test:
                summary += f", {key} {test[key]:.3g}"
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
