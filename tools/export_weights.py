#!/usr/bin/python3
"""Convert a PV-LSTM checkpoint into a bboxpred weights file (docs/weights-format.md).

The input is what the public training code saves (`torch.save(net.state_dict(),
"model_<lr>_<hidden>.pkl")`; its --lr is parsed as an int, which refuses 0.001, so
the file is in practice model_1e-05_<hidden>.pkl, or model_1e-05_<hidden>_scheduler.pkl
with --lr_scheduler: docs/from-pytorch.md) or a .safetensors file. The output holds every
tensor of the checkpoint under its own key, converted to --dtype, plus the
metadata the C++ loader reads, including a self-test: a batch of synthetic
tracks and the boxes PyTorch predicts for it from the weights as stored.

Example:
  /usr/bin/python3 tools/export_weights.py model_1e-05_512.pkl --task 3D_bounding_box \\
      --observe 4 --predict 4 -o weights/nuscenes.safetensors
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any, Mapping

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402

FORMAT = "bboxpred-pvlstm/1"
TASKS = ("3D_bounding_box", "3D_bounding_box-attribute")
CLAMPS = ("reference", "none")
PRODUCER = "bboxpred tools/export_weights.py"
# Keys computed here; extra metadata may not contradict them.
_COMPUTED = ("format", "task", "box_dim", "hidden_size", "observe", "predict", "decoder", "clamp",
             "input_frame", "selftest")

_ALWAYS = ("speed_encoder.", "speed_decoder.", "fc_speed.")
_POS_ENCODER = "pos_encoder."
_ATTRIBUTE = ("attrib_decoder.", "pos_embedding.", "fc_attrib.")


class ExportError(ValueError):
    pass


def check_task(task: str) -> bool:
    """Whether the task has the attribute head; refuses what bboxpred cannot run."""
    if task.startswith("2D") or "2D_bounding_box" in task:
        raise ExportError(f"the 2D task ({task!r}) is not supported yet: bboxpred runs the 3D tasks "
                          f"only ({', '.join(TASKS)})")
    if task not in TASKS:
        raise ExportError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
    return task == "3D_bounding_box-attribute"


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
        raise ExportError(f"missing tensor {anchor!r}: not a PV-LSTM checkpoint")
    shape = tensors[anchor].shape
    if len(shape) != 2 or shape[1] < 1 or shape[0] != 4 * shape[1]:
        raise ExportError(f"tensor {anchor!r} has shape {list(shape)}, expected [4H, H]")
    hidden = int(shape[1])
    w_ih = tensors.get("speed_encoder.weight_ih_l0")
    if w_ih is not None and w_ih.ndim == 2 and w_ih.shape[1] == 4:
        raise ExportError("the checkpoint holds a 2D model (box size 4): the 2D task is not supported yet")

    expected = pvlstm_torch.required_keys(hidden)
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


def selftest(tensors64: dict[str, np.ndarray], tensors32: dict[str, np.ndarray], observed: np.ndarray,
              predict: int, decoder: str, attribute: bool, clamp: bool,
              input_frame: str = "absolute") -> dict[str, Any]:
    runs = []
    for tensors, dtype in ((tensors64, torch.float64), (tensors32, torch.float32)):
        model = pvlstm_torch.model_from_tensors(tensors, dtype, attribute)
        boxes, attrs = pvlstm_torch.predict_boxes(model, observed, predict, decoder, attribute, clamp, input_frame)
        runs.append((boxes.double().numpy(), None if attrs is None else attrs.double().numpy()))
    (boxes64, attrs64), (boxes32, attrs32) = runs
    if not np.isfinite(boxes64).all() or (attrs64 is not None and not np.isfinite(attrs64).all()):
        raise ExportError("the self-test prediction is not finite: the weights are unusable")
    out: dict[str, Any] = {"observed": observed.tolist(), "predicted": boxes64.tolist()}
    if attribute:
        out["attributes"] = attrs64.tolist()
    out["f32_error"] = float(np.max(np.abs(boxes32 - boxes64)))
    if attribute:
        out["f32_attr_error"] = float(np.max(np.abs(attrs32 - attrs64)))
    return out


def export(state_dict: Mapping[str, Any], path: str | os.PathLike, task: str, observe: int, predict: int,
           decoder: str = "last_velocity", clamp: str = "reference", dtype: str = "F32",
           selftest_count: int = 4, seed: int = 0, extra_metadata: Mapping[str, str] | None = None,
           fps: float = 2.0, input_frame: str = "absolute") -> dict[str, str]:
    """Write `state_dict` as a bboxpred weights file; returns the metadata written.

    input_frame other than absolute is written as the 'input_frame' key (absolute files
    carry none, as before the key existed).

    selftest_count 0 writes no self-test. extra_metadata adds free-text keys
    (`producer`, `source`, `training`, ...); it may not override computed ones.
    """
    attribute = check_task(task)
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

    metadata = {"format": FORMAT, "task": task, "box_dim": str(pvlstm_torch.BOX_DIM),
                "hidden_size": str(hidden), "observe": str(observe), "predict": str(predict),
                "decoder": decoder, "clamp": clamp, "producer": PRODUCER}
    if input_frame != "absolute":
        metadata["input_frame"] = input_frame
    for k, v in (extra_metadata or {}).items():
        if k in _COMPUTED:
            raise ExportError(f"metadata key {k!r} is computed by the exporter and cannot be given")
        if not isinstance(v, str):
            raise ExportError(f"metadata value of {k!r} must be a string")
        metadata[k] = v
    if selftest_count:
        observed = synthetic_tracks(selftest_count, observe, seed, fps)
        as_f32 = {k: v.astype(np.float32) for k, v in stored.items()}
        test = selftest(stored, as_f32, observed, predict, decoder, attribute, clamp == "reference", input_frame)
        metadata["selftest"] = json.dumps(test, separators=(",", ":"), allow_nan=False)

    safetensors_io.save_file(stored, path, metadata, dtype=dtype)
    # Re-read what was written: the file's tensors must be the ones the self-test used.
    written, _ = safetensors_io.load_file(path)
    for name, value in stored.items():
        if not np.array_equal(written[name].astype(np.float64), value):
            raise ExportError(f"internal error: tensor {name!r} changed when written")
    return metadata


def _load_input(path: str) -> tuple[Mapping[str, Any], dict[str, str]]:
    if path.endswith(".safetensors"):
        try:
            return safetensors_io.load_file(path)
        except safetensors_io.SafetensorsError as e:
            raise ExportError(f"{path}: {e}") from None
    try:
        # weights_only: a state_dict needs no arbitrary unpickling.
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises pickle, zip and runtime errors alike
        raise ExportError(f"{path}: cannot read the checkpoint ({e})") from None
    if isinstance(obj, Mapping) and "state_dict" in obj and isinstance(obj["state_dict"], Mapping):
        obj = obj["state_dict"]
    if not isinstance(obj, Mapping):
        raise ExportError(f"{path}: expected a state_dict, got {type(obj).__name__}")
    return obj, {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="model_<lr>_<hidden>.pkl saved by the public code, or a .safetensors")
    p.add_argument("-o", "--output", required=True, help="output .safetensors file")
    p.add_argument("--task", help=f"one of {', '.join(TASKS)} (the tensors cannot tell)")
    p.add_argument("--observe", type=int, help="T_obs the model was trained with")
    p.add_argument("--predict", type=int, help="T_pred, the default horizon")
    p.add_argument("--decoder", choices=pvlstm_torch.DECODERS,
                   help="last_velocity (public code, default) or feedback (paper text)")
    p.add_argument("--clamp", choices=CLAMPS, help="reference (x, y clamped to [-100, 100], default) or none")
    p.add_argument("--input-frame", choices=pvlstm_torch.INPUT_FRAMES,
                   help="the frame the model was trained to see its input in: absolute (the public code, default) "
                        "or last_observed (each track relative to its last observed centre)")
    p.add_argument("--dtype", choices=safetensors_io.DTYPES, default="F32", help="stored dtype (default F32)")
    p.add_argument("--selftest-count", type=int, default=4, metavar="N",
                   help="tracks in the self-test batch (default 4, 0 for none)")
    p.add_argument("--seed", type=int, default=0, help="seed of the self-test tracks (default 0)")
    p.add_argument("--fps", type=float, default=2.0,
                   help="frame rate of the self-test tracks, which walk about 1.3 m/s (default 2)")
    p.add_argument("--training", help="free text for the 'training' metadata key")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    try:
        if args.task is not None:
            check_task(args.task)  # refuse a 2D task before reading anything
        state, meta = _load_input(args.checkpoint)
        task = args.task or meta.get("task")
        observe = args.observe if args.observe is not None else meta.get("observe")
        predict = args.predict if args.predict is not None else meta.get("predict")
        for name, value in (("--task", task), ("--observe", observe), ("--predict", predict)):
            if value is None:
                raise ExportError(f"{name} is required (the checkpoint does not record it)")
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
        written = export(state, args.output, task, observe, predict,
                         decoder=args.decoder or meta.get("decoder", "last_velocity"),
                         clamp=args.clamp or meta.get("clamp", "reference"), dtype=args.dtype,
                         input_frame=args.input_frame or meta.get("input_frame", "absolute"),
                         selftest_count=args.selftest_count, seed=args.seed, extra_metadata=extra, fps=args.fps)
    except ExportError as e:
        print(f"{os.path.basename(sys.argv[0])}: error: {e}", file=sys.stderr)
        return 1
    summary = f"wrote {args.output}: hidden size {written['hidden_size']}, {task}, {args.dtype}"
    if "selftest" in written:
        test = json.loads(written["selftest"])
        summary += f", f32_error {test['f32_error']:.3g}"
        if "f32_attr_error" in test:
            summary += f", f32_attr_error {test['f32_attr_error']:.3g}"
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
