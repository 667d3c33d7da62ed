#!/usr/bin/python3
"""Recompute the self-test of bboxpred weights files and compare it with the stored one.

Each file's model (pvlstm_torch, from the stored tensors) predicts the self-test batch
with the file's decoder, clamp, horizon (2D: hardtanh_limit, image_size) in float64 and
float32. Exit status 1 when a float64 difference exceeds --tolerance or the float32 one
the C++ loader's bound (2 x f32_error, floored at 1e-5), 2 when a file cannot be checked.
A file without metadata (a plain save_file(state_dict)) is listed as skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402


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
    """Differences between the stored and the recomputed self-test."""
    tensors, meta = safetensors_io.load_file(path)
    if not meta:
        raise NoMetadata()
    if "selftest" not in meta:
        raise CheckError("no self-test in the metadata")
    for key in ("task", "predict"):
        if key not in meta:
            raise CheckError(f"no {key!r} in the metadata")
    if meta["task"] not in pvlstm_torch.TASKS:
        raise CheckError(f"unknown task {meta['task']!r}")
    attribute = meta["task"] == "3D_bounding_box-attribute"
    two_d = meta["task"] == pvlstm_torch.TASK_2D
    box_dim = pvlstm_torch.BOX_DIMS[meta["task"]]
    head, head_width = ("crossing", 2) if two_d else ("attributes", 3)
    limit, image_size = None, pvlstm_torch.IMAGE_SIZE
    if two_d:
        try:
            limit = float(meta.get("hardtanh_limit", pvlstm_torch.HARDTANH_LIMIT))
            w, h = (float(v) for v in meta.get("image_size", "1920x1080").lower().split("x"))
        except ValueError:
            raise CheckError(f"bad hardtanh_limit {meta.get('hardtanh_limit')!r} or image_size "
                             f"{meta.get('image_size')!r}") from None
        image_size = (w, h)
    decoder = meta.get("decoder", "feedback" if two_d else "last_velocity")
    clamp = meta.get("clamp", "reference")
    input_frame = meta.get("input_frame", "absolute")
    if decoder not in pvlstm_torch.DECODERS or clamp not in ("reference", "none"):
        raise CheckError(f"unknown decoder {decoder!r} or clamp {clamp!r}")
    if input_frame not in pvlstm_torch.INPUT_FRAMES:
        raise CheckError(f"unknown input_frame {input_frame!r}")
    horizon = int(meta["predict"])
    test = json.loads(meta["selftest"])
    observed = np.asarray(test["observed"], dtype=np.float64)
    if observed.ndim != 3 or observed.shape[2] != box_dim:
        raise CheckError(f"self-test 'observed' has shape {list(observed.shape)}")
    if "observe" in meta and observed.shape[1] != int(meta["observe"]):
        raise CheckError(f"self-test observes {observed.shape[1]} frames, metadata says {meta['observe']}")
    if "hidden_size" in meta and int(meta["hidden_size"]) != tensors["speed_encoder.weight_hh_l0"].shape[1]:
        raise CheckError(f"metadata hidden_size {meta['hidden_size']} disagrees with the tensors")
    n = observed.shape[0]
    predicted = _array(test, "predicted", (n, horizon, box_dim))
    probs_stored = _array(test, head, (n, horizon, head_width)) if attribute or two_d else None

    result: dict[str, float] = {}
    for dtype, tag in ((torch.float64, "f64"), (torch.float32, "f32")):
        try:
            model = pvlstm_torch.model_from_tensors(tensors, dtype, attribute, crossing=two_d)
        except KeyError as e:
            raise CheckError(str(e).strip("\"'")) from None
        if model.box_dim != box_dim:
            raise CheckError(f"the tensors are {model.box_dim} wide, task {meta['task']} needs {box_dim}")
        boxes, probs = pvlstm_torch.predict_boxes(model, observed, horizon, decoder, attribute,
                                                  clamp == "reference", input_frame, crossing=two_d,
                                                  hardtanh_limit=limit, image_size=image_size)
        result[f"{tag}_boxes"] = float(np.max(np.abs(boxes.double().numpy() - predicted)))
        if probs_stored is not None:
            result[f"{tag}_{head}"] = float(np.max(np.abs(probs.double().numpy() - probs_stored)))
    result["stored_f32_error"] = float(test.get("f32_error", float("nan")))
    if attribute:
        result["stored_f32_attr_error"] = float(test.get("f32_attr_error", float("nan")))
    if two_d:
        result["stored_f32_crossing_error"] = float(test.get("f32_crossing_error", float("nan")))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", help="bboxpred .safetensors files")
    p.add_argument("--tolerance", type=float, default=1e-9, help="float64 tolerance (default 1e-9)")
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
        failures = []
        if r["f64_boxes"] > args.tolerance:
            failures.append("boxes")
        for head in ("attributes", "crossing"):
            if r.get(f"f64_{head}", 0.0) > args.tolerance:
                failures.append(head)
        for key, stored in (("f32_boxes", "stored_f32_error"), ("f32_attributes", "stored_f32_attr_error"),
                            ("f32_crossing", "stored_f32_crossing_error")):
            if key in r and not r[key] <= max(2 * r[stored], 1e-5):
                failures.append(f"{key} beyond 2 x {stored}")
        line = f"{path}: float64 max abs diff boxes {r['f64_boxes']:.3g}"
        for head in ("attributes", "crossing"):
            if f"f64_{head}" in r:
                line += f", {head} {r[f'f64_{head}']:.3g}"
        line += f"; float32 error {r['f32_boxes']:.3g} (stored {r['stored_f32_error']:.3g})"
        if "f32_attributes" in r:
            line += f", attributes {r['f32_attributes']:.3g} (stored {r['stored_f32_attr_error']:.3g})"
        if "f32_crossing" in r:
            line += f", crossing {r['f32_crossing']:.3g} (stored {r['stored_f32_crossing_error']:.3g})"
        line += " FAIL: " + ", ".join(failures) if failures else " ok"
        print(line)
        if failures:
            status = max(status, 1)
    return status


if __name__ == "__main__":
    sys.exit(main())
