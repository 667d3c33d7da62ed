#!/usr/bin/python3
"""Recompute the self-test of bboxpred weights files and compare it with the stored one.

Each file's model (pvlstm_torch, from the stored tensors) predicts the self-test batch
with the file's decoder, clamp, horizon (2D: hardtanh_limit, image_size) in float64 and
float32. Exit status 1 when a float64 difference exceeds 1e-9 or the float32 one
the C++ loader's bound (2 x f32_error, floored at 1e-5), 2 when a file cannot be checked.
A file without metadata (a plain save_file(state_dict)) is listed as skipped.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402
from pvlstm_torch import BOX_DIMS  # noqa: E402
from export_weights import ExportError, task_options  # noqa: E402

TOLERANCE = 1e-9  # of the float64 differences
# Each output of the self-test and the key of its stored float32 error.
STORED_F32 = {"boxes": "f32_error", "attributes": "f32_attr_error", "crossing": "f32_crossing_error"}


class CheckError(ValueError):
    pass


class NoMetadata(Exception):
    """A plain save_file(state_dict) file: no self-test to check."""


def _array(test: dict, key: str, shape: tuple[int, ...]) -> np.ndarray:
    if key not in test:
        raise CheckError(f"the self-test has no {key!r}")
    a = np.asarray(test[key], dtype=np.float64)
    if a.shape != shape:
        raise CheckError(f"self-test {key!r} has shape {list(a.shape)}, expected {list(shape)}")
    return a


def check(path: str) -> dict[str, float]:
    """Differences between the stored and the recomputed self-test (f64_<output>,
    f32_<output>) and the stored float32 errors (stored_<key of STORED_F32>)."""
    tensors, meta = safetensors_io.load_file(path)
    if not meta:
        raise NoMetadata()
    for key in ("selftest", "task", "predict"):
        if key not in meta:
            raise CheckError(f"no {key!r} in the metadata")
    task = meta["task"]
    if task not in pvlstm_torch.TASKS:
        raise CheckError(f"unknown task {task!r}")
    attribute, two_d, box_dim = task.endswith("attribute"), task == pvlstm_torch.TASK_2D, BOX_DIMS[task]
    head, head_width = ("crossing", 2) if two_d else ("attributes", 3)
    try:  # the exporter's defaults and parsing; 3D ignores the 2D keys, predict_boxes checks the frame
        decoder, limit, image_size = task_options(task, meta.get("decoder"), "absolute",
                                                  meta.get("hardtanh_limit") if two_d else None,
                                                  meta.get("image_size") if two_d else None)
    except ExportError as e:
        raise CheckError(f"metadata: {e}") from None
    clamp = meta.get("clamp", "reference")
    input_frame = meta.get("input_frame", "absolute")
    if clamp not in ("reference", "none"):  # predict_boxes refuses another decoder or input frame
        raise CheckError(f"unknown clamp {clamp!r}")
    horizon = int(meta["predict"])
    test = safetensors_io.loads_json(meta["selftest"], "metadata 'selftest'")
    if not isinstance(test, dict):
        raise CheckError("metadata 'selftest' is not a JSON object")
    observed = np.asarray(test["observed"], dtype=np.float64)
    if observed.ndim != 3 or observed.shape[2] != box_dim:
        raise CheckError(f"self-test 'observed' has shape {list(observed.shape)}")
    if "observe" in meta and observed.shape[1] != int(meta["observe"]):
        raise CheckError(f"self-test observes {observed.shape[1]} frames, metadata says {meta['observe']}")
    if "hidden_size" in meta and int(meta["hidden_size"]) != tensors["speed_encoder.weight_hh_l0"].shape[1]:
        raise CheckError(f"metadata hidden_size {meta['hidden_size']} disagrees with the tensors")
    n = observed.shape[0]
    stored = {"boxes": _array(test, "predicted", (n, horizon, box_dim))}
    if attribute or two_d:
        stored[head] = _array(test, head, (n, horizon, head_width))

    result: dict[str, float] = {}
    for dtype, tag in ((torch.float64, "f64"), (torch.float32, "f32")):
        try:
            model = pvlstm_torch.model_from_tensors(tensors, dtype, attribute, crossing=two_d)
        except KeyError as e:
            raise CheckError(str(e).strip("\"'")) from None
        if model.box_dim != box_dim:
            raise CheckError(f"the tensors are {model.box_dim} wide, task {task} needs {box_dim}")
        outputs = pvlstm_torch.predict_boxes(model, observed, horizon, decoder, attribute,
                                             clamp == "reference", input_frame, crossing=two_d,
                                             hardtanh_limit=limit, image_size=image_size)
        for (name, want), got in zip(stored.items(), outputs):
            result[f"{tag}_{name}"] = float(np.max(np.abs(got.double().numpy() - want)))
    for name in stored:
        result[f"stored_{STORED_F32[name]}"] = float(test.get(STORED_F32[name], float("nan")))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", help="bboxpred .safetensors files")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    status = 0
    for path in args.files:
        try:
            r = check(path)
        except NoMetadata:
            print(f"{path}: no metadata (a plain state_dict): no self-test, skipped")
            continue
        except (OSError, ValueError, KeyError) as e:
            print(f"{path}: cannot check: {e}", file=sys.stderr)
            status = max(status, 2)
            continue
        names = [name for name in STORED_F32 if f"f64_{name}" in r]
        failures = [name for name in names if r[f"f64_{name}"] > TOLERANCE]
        failures += [f"f32_{name} beyond 2 x stored_{STORED_F32[name]}" for name in names
                     if not r[f"f32_{name}"] <= max(2 * r[f"stored_{STORED_F32[name]}"], 1e-5)]
        shown = [f"{'' if name == 'boxes' else name + ' '}{r[f'f32_{name}']:.3g} "
                 f"(stored {r[f'stored_{STORED_F32[name]}']:.3g})" for name in names]
        line = (f"{path}: float64 max abs diff " + ", ".join(f"{name} {r[f'f64_{name}']:.3g}"
                                                             for name in names)
                + "; float32 error " + ", ".join(shown))
        print(line + (" FAIL: " + ", ".join(failures) if failures else " ok"))
        if failures:
            status = max(status, 1)
    return status


if __name__ == "__main__":
    sys.exit(main())
