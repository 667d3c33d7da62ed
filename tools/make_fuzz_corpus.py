#!/usr/bin/python3
"""Seed corpora for the libFuzzer harnesses of tests/fuzz (scripts/fuzz.sh), the same
files on every run, under --out (default build-fuzz/corpus):

  safetensors/  weights files and odd safetensors files (0-element, 3-D and scalar tensors,
                unaligned data, values beyond float range, bad headers)
  model/        weights files behind the 2 option bytes fuzz_model.cpp reads first: tiny
                PV-LSTMs of the 3D and 2D tasks in every decoder, clamp and dtype, with and
                without metadata, with right, wrong and garbled self-tests (the right ones
                PyTorch's, through tools/export_weights.py), contradicting metadata, missing
                or misshapen tensors, and the committed fixture h21_o16p16_2d_feedback
  csv/          the public and the JAAD (tools/jaad_to_csv.py) CSV layouts and their edge cases
  replay/       detections CSVs behind the option byte fuzz_replay.cpp reads first

Needs NumPy and PyTorch (Debian's python3-numpy, python3-torch).
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import struct
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import export_weights  # noqa: E402  (PyTorch computes the valid self-tests)
import safetensors_io  # noqa: E402
from export_weights import CLAMPS  # noqa: E402
from pvlstm_torch import DECODERS, TASK_2D, TASKS_3D  # noqa: E402

FIXTURES = Path(__file__).resolve().parent.parent / "tests" / "fixtures"
DTYPES = ("F32", "F64", "F16", "BF16")
BOX = 6


# --- a tiny PV-LSTM -----------------------------------------------------------

def tensors_for(rng: np.random.Generator, h: int, pos_encoder: bool, attribute_head: bool,
                crossing: bool = False, box: int = BOX) -> dict[str, np.ndarray]:
    """PyTorch-like default initialisation, U(-1/sqrt(H), 1/sqrt(H)); box 6 (3D) or 4
    (2D, whose crossing head needs pos_embedding)."""
    k = 1 / np.sqrt(h)

    def u(*shape: int) -> np.ndarray:
        return rng.uniform(-k, k, shape)

    lstms = ([("speed_encoder", "_l0")] + [("pos_encoder", "_l0")] * pos_encoder + [("speed_decoder", "")]
             + [("attrib_decoder", "")] * attribute_head + [("crossing_decoder", "")] * crossing)
    t: dict[str, np.ndarray] = {}
    for m, sfx in lstms:
        t.update({f"{m}.weight_ih{sfx}": u(4 * h, box), f"{m}.weight_hh{sfx}": u(4 * h, h),
                  f"{m}.bias_ih{sfx}": u(4 * h), f"{m}.bias_hh{sfx}": u(4 * h)})
    linears = [("fc_speed", box)] + [("fc_attrib.0", 3), ("pos_embedding.0", box)] * attribute_head
    linears += [("fc_crossing.0", 2)] * crossing
    if crossing and box == 4 and not attribute_head:
        linears.append(("pos_embedding.0", box))
    for m, rows in linears:
        t.update({f"{m}.weight": u(rows, h), f"{m}.bias": u(rows)})
    return t


def tracks_2d(rng: np.random.Generator, n: int, observe: int, image: tuple[float, float] = (1920, 1080),
              near_edge: bool = False) -> np.ndarray:
    """[n, observe, 4] pedestrians' image boxes (x, y, w, h) in pixels, walking out of the
    right, left and bottom edges when near_edge; multiples of 2^-12 (exact in float32)."""
    out = np.empty((n, observe, 4))
    width, height = image
    for i in range(n):
        if near_edge:
            start = [(width - 2, height / 2), (2, height / 2), (width / 2, height - 2)][i % 3]
            step = [(4, 0), (-4, 0), (0, 4)][i % 3]
        else:
            start = (rng.uniform(0.2, 0.8) * width, rng.uniform(0.4, 0.7) * height)
            step = (rng.normal(0, 3), rng.normal(0, 0.5))
        size = np.array([40.0, 100.0]) * (1 + rng.normal(0, 0.05, 2))
        for s in range(observe):
            out[i, s] = [start[0] + s * step[0], start[1] + s * step[1], *size]
    return np.round(out * 4096) / 4096


def tracks(rng: np.random.Generator, n: int, observe: int, near_clamp: bool = False) -> np.ndarray:
    """[n, observe, 6] walking pedestrians, multiples of 2^-12 (exact in float32)."""
    out = np.empty((n, observe, BOX))
    for i in range(n):
        x0 = (99.5 if i % 2 == 0 else -99.5) if near_clamp else rng.uniform(-8, 8)
        start = np.array([x0, rng.uniform(0, 2), rng.uniform(5, 30)])
        step = rng.normal(0, 0.6, 3) * np.array([1, 0, 1])
        if near_clamp:
            step[0] = abs(step[0]) * np.sign(x0)
        size = np.array([0.6, 1.7, 0.7]) * (1 + rng.normal(0, 0.05, 3))
        for s in range(observe):
            out[i, s] = np.concatenate([start + s * step, size])
    return np.round(out * 4096) / 4096


def model_file(rng: np.random.Generator, *, h: int = 3, task: str = "3D_bounding_box", pos_encoder: bool = True,
               decoder: str | None = None, clamp: str = "reference", dtype: str = "F32", observe: int = 3,
               predict: int = 2, metadata: str = "full", test: str = "good", count: int | None = None,
               attribute_head: bool | None = None, crossing: bool = False, near_clamp: bool = False,
               hardtanh: float = 100.0, image: tuple[float, float] = (1920, 1080), near_edge: bool = True,
               extra: dict[str, str] | None = None, edit=None) -> bytes:
    """A weights file; task TASK_2D: boxes of 4 in pixels, the crossing head, fc_speed x 8
    (velocities of pixels, some beyond small limits), decoder feedback and 3 self-test
    tracks by default. metadata: full, none (a plain save_file), task-only. test: none,
    good, or a garbage kind of garble(). edit(tensors) may change the tensors after the
    self-test is made."""
    two_d = task == TASK_2D
    attribute = task == TASKS_3D[1]
    decoder = decoder or ("feedback" if two_d else "last_velocity")
    count = count or (3 if two_d else 2)
    t = tensors_for(rng, h, pos_encoder, attribute if attribute_head is None else attribute_head, crossing or two_d,
                    box=4 if two_d else BOX)
    if two_d:
        t["fc_speed.weight"] = t["fc_speed.weight"] * 8
    stored = {k: safetensors_io.round_trip(v, dtype) for k, v in t.items()}
    meta = None if metadata == "none" else {"task": task}
    if metadata == "full":
        meta.update({"format": "bboxpred-pvlstm/1", "box_dim": str(4 if two_d else BOX), "hidden_size": str(h),
                     "observe": str(observe), "predict": str(predict), "decoder": decoder, "clamp": clamp,
                     "producer": "tools/make_fuzz_corpus.py"})
        if two_d:
            meta.update({"hardtanh_limit": repr(hardtanh), "image_size": f"{image[0]:g}x{image[1]:g}"})
    if meta is not None and test != "none":
        as_f32 = {k: v.astype(np.float32) for k, v in stored.items()}
        obs = tracks_2d(rng, count, observe, image, near_edge) if two_d else tracks(rng, count, observe, near_clamp)
        st = export_weights.selftest(stored, as_f32, obs, predict, decoder, attribute, clamp == "reference",
                                     crossing=two_d, hardtanh_limit=hardtanh if two_d else None, image_size=image)
        meta["selftest"] = garble(st, test, count, predict)
    if meta is not None and extra:
        meta.update(extra)
    if edit is not None:
        edit(stored)
    return safetensors_io.serialize(stored, meta, dtype=dtype)


def _first(v: list, x) -> list:
    v[0][0][0] = x
    return v


# test: (the self-test key it garbles, how)
GARBLED = {
    "wrong": ("predicted", lambda v: (np.asarray(v) + 0.25).tolist()),
    "short-observed": ("observed", lambda v: [[row[0]] for row in v]),
    "ragged": ("predicted", lambda v: [v[0][:-1] or [[0.0] * 6, [0.0] * 6]] + v[1:]),
    "count-mismatch": ("predicted", lambda v: v[:1] + v),
    "five-wide": ("observed", lambda v: [[b[:5] for b in tr] for tr in v]),
    "six-wide": ("observed", lambda v: [[b + [1.0, 1.0] for b in tr] for tr in v]),
    "strings": ("observed", lambda v: _first(v, "1.0")),
    "huge-numbers": ("predicted", lambda v: _first(v, 1e308)),
    "crossing-wrong": ("crossing", lambda v: (np.asarray(v) * 0.9).tolist()),
    "crossing-three": ("crossing", lambda v: [[p + [0.0] for p in tr] for tr in v]),
    "crossing-short": ("crossing", lambda v: [tr[:-1] for tr in v]),
}


def garble(st: dict, test: str, count: int, predict: int) -> str:
    """The self-test text: good, wrong (boxes off), or a garbage kind; no-crossing,
    attributes, six-wide and crossing-* are the 2D task's."""
    if test in ("attributes-on-box-task", "attributes"):  # attributes although the task has none
        st.update({"attributes": np.full((count, predict, 3), 1 / 3).tolist(), "f32_attr_error": 1e-7})
    drop = {"no-attributes": ("attributes", "f32_attr_error"), "attributes": ("crossing",),
            "no-crossing": ("crossing", "f32_crossing_error")}
    for key in drop.get(test, ()):
        st.pop(key, None)
    st.update({"f32-error-string": {"f32_error": "tiny"}, "f32-error-null": {"f32_error": None},
               "crossing-error-string": {"f32_crossing_error": "tiny"},
               "huge-numbers": {"f32_error": 1e308}}.get(test, {}))
    if test in GARBLED:
        key, change = GARBLED[test]
        st[key] = change(st[key])
    fixed = {"empty-object": "{}", "not-json": "{observed: [[[1,2,3,4,5,6]]]", "array": "[1, 2, 3]"}
    text = fixed.get(test) or json.dumps(st, separators=(",", ":"))
    if test == "crossing-nan":
        return text.replace(str(st["crossing"][0][0][0]), "NaN", 1)
    return text


def option_bytes(task: int = 0, horizon: int = 0, decoder: int = 0, bf16: bool = False, no_verify: bool = False,
                 clamp: int = 0, observe: int = 0, threads2: bool = False, near_clamp: bool = False,
                 check: bool = False, tight: bool = False, int8: bool = False) -> bytes:
    """The 2 leading bytes fuzz_model.cpp decodes into LoadOptions and its batch
    (int8: horizon 3, which overrides none, with the BF16 bit)."""
    if int8:
        horizon, bf16 = 3, True
    a = task | horizon << 2 | decoder << 4 | int(bf16) << 6 | int(no_verify) << 7
    b = clamp | observe << 2 | int(threads2) << 4 | int(near_clamp) << 5 | int(check) << 6 | int(tight) << 7
    return bytes([a, b])


DEFAULT = [option_bytes()]
BOTH_CHECKS = DEFAULT + [option_bytes(no_verify=True, check=True)]  # the self-test checked, then not


# --- hand-made safetensors files ------------------------------------------------

def raw_safetensors(header: dict | str, data: bytes = b"", pad: bool = True) -> bytes:
    text = header if isinstance(header, str) else json.dumps(header, separators=(",", ":"))
    raw = text.encode()
    if pad:
        raw += b" " * (-len(raw) % 8)
    return struct.pack("<Q", len(raw)) + raw + data


def entry(dtype: str, shape: list, offsets: list) -> dict:
    return {"dtype": dtype, "shape": shape, "data_offsets": offsets}


def one(dtype: str, shape: list, offsets: list, data: bytes = b"", name: str = "a", pad: bool = True
        ) -> bytes:
    """A file of a single tensor entry."""
    return raw_safetensors({name: entry(dtype, shape, offsets)}, data, pad)


def odd_safetensors() -> dict[str, bytes]:
    f32 = np.arange(6, dtype="<f4").tobytes()
    return {
        "empty_object": raw_safetensors({}),
        "metadata_only": raw_safetensors({"__metadata__": {"task": "3D_bounding_box", "predict": "4"}}),
        "zero_elements_1d": one("F32", [0], [0, 0]),
        "zero_elements_2d": raw_safetensors({"a": entry("F64", [0, 3], [0, 0]),
                                             "b": entry("F32", [2, 0], [0, 0])}),
        "zero_with_data": raw_safetensors({"z": entry("F16", [0], [0, 0]),
                                           "a": entry("F32", [2, 3], [0, 24])}, f32),
        "scalar": one("F32", [], [0, 4], f32[:4], name="s"),
        "three_d": one("F32", [1, 2, 3], [0, 24], f32, name="t"),
        "unaligned": one("F32", [2, 3], [0, 24], f32, pad=False),
        "unaligned_f64": raw_safetensors('{"a":{"dtype":"F64","shape":[1,3],"data_offsets":[0,24]}} ',
                                         np.array([1.0, -2.5, 1e300]).astype("<f8").tobytes(), pad=False),
        "f64_beyond_float": one("F64", [2], [0, 16], np.array([1.0, 1e300]).astype("<f8").tobytes()),
        "f16_inf_nan": one("F16", [4], [0, 8], struct.pack("<4H", 0x3C00, 0x0001, 0x7C00, 0x7E00)),
        "bf16_subnormal_nan": one("BF16", [2, 2], [0, 8], struct.pack("<4H", 0x3F80, 0x0001, 0x8000, 0x7FC1)),
        "f32_nan": one("F32", [2], [0, 8], struct.pack("<2f", 1.0, float("nan"))),
        "overlap": raw_safetensors({"a": entry("F32", [2], [0, 8]), "b": entry("F32", [2], [4, 12])},
                                   f32[:12]),
        "gap": one("F32", [1], [4, 8], f32[:8]),
        "trailing": one("F32", [1], [0, 4], f32[:8]),
        "bad_dtype": one("I32", [1], [0, 4], f32[:4]),
        "negative_shape": one("F32", [-1], [0, 4], f32[:4]),
        "huge_shape": one("F32", [0, 9223372036854775807], [0, 0]),
        "huge_shape_product": one("BF16", [4294967296, 4294967296], [0, 0]),
        "float_shape": one("F32", [1.0], [0, 4], f32[:4]),
        "metadata_number": raw_safetensors({"__metadata__": {"predict": 4}}),
        "metadata_array": raw_safetensors({"__metadata__": ["task"]}),
        "duplicate_keys": raw_safetensors('{"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},'
                                          '"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}', f32[:4]),
        "header_too_long": struct.pack("<Q", 1 << 62) + b"{}",
        "header_length_only": struct.pack("<Q", 0),
        "short": b"\x02\x00\x00",
        "not_json": raw_safetensors("{dtype: F32}"),
        "json_array": raw_safetensors("[]"),
        "utf8_names": one("F32", [1], [0, 4], f32[:4], name="\u00e9t\u00e9"),
        "nul_in_json": raw_safetensors('{"a\\u0000b":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}', f32[:4]),
        "offsets_reversed": one("F32", [0], [4, 0], f32[:4]),
        "offsets_strings": one("F32", [1], ["0", "4"], f32[:4]),
    }


# --- CSV ------------------------------------------------------------------------

def nested(rows: list[list[float]]) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in rows) + "]"


def pandas_array(rows: list[list[float]]) -> str:
    """numpy's multi-line print of an array, as pandas writes an array cell."""
    return "[" + "\n ".join("[" + " ".join(f"{v:.8f}" for v in r) + "]" for r in rows) + "]"


def csv_files(rng: np.random.Generator) -> dict[str, bytes]:
    def boxes(n: int, dim: int = 6) -> list[list[float]]:
        return np.round(rng.uniform(-5, 30, (n, dim)), 4).tolist()

    def onehot(n: int) -> list[list[float]]:
        return np.eye(3)[rng.integers(0, 3, n)].tolist()

    def public(rows: int, obs: int = 4, pred: int = 4, crlf: bool = False) -> str:
        eol = "\r\n" if crlf else "\n"
        lines = [",bounding_box,future_bounding_box,label,future_label"]
        for i in range(rows):
            lines.append(f'{i},"{nested(boxes(obs))}","{nested(boxes(pred))}","{nested(onehot(obs))}",'
                         f'"{nested(onehot(pred))}"')
        return eol.join(lines) + eol

    out = {
        "public_4x4": public(3),
        "public_15x60": public(1, 15, 60),
        "public_crlf": public(2, crlf=True),
        "public_no_final_newline": public(2).rstrip("\n"),
        "multiline_cells": ",bounding_box,future_bounding_box\n0,\"" + pandas_array(boxes(3)) + "\",\""
                           + pandas_array(boxes(2)) + "\"\n",
        "multiline_crlf": (",bounding_box\r\n0,\"" + pandas_array(boxes(2)).replace("\n", "\r\n") + "\"\r\n"),
        "empty": "",
        "blank_lines": "\n\n\r\n",
        "header_only": ",bounding_box,future_bounding_box,label,future_label\n",
        "header_only_no_newline": "bounding_box",
        "width_4": "bounding_box,future_bounding_box\n\"" + nested(boxes(2, 4)) + "\",\"" + nested(boxes(3, 4)) + "\"\n",
        "width_3": "label,future_label\n\"" + nested(onehot(2)) + "\",\"" + nested(onehot(1)) + "\"\n",
        "width_mixed": "a,b,c\n\"" + nested(boxes(1, 3)) + "\",\"" + nested(boxes(1, 4)) + "\",\"" + nested(boxes(1, 6)) + "\"\n",
        "empty_lists": "a,b\n[],\"[ ]\"\n",
        "nan_inf": "a,b,c\n\"[[nan, 1, 2, 3, 4, 5]]\",\"[[inf, -inf, 0, 0, 0, 0]]\",\"[[1e300, -1e300, 1e-320, 0, 0, 0]]\"\n",
        "float_range": "a,b\n\"[[3.5e38, 1e39, -3.4028235e38, 1e-46, 0, 0]]\",\"[[1e308, 2e308, 0, 0, 0, 0]]\"\n",
        "numbers_odd": "a\n\"[[-0, +1, .5, 5., 1E5, 0x10]]\"\n\"[[1,2,3,4,5,6],[1,2,3,4,5,6,7]]\"\n",
        "quotes": "a,\"b \"\"quoted\"\"\",c\n\"x,y\",\"\"\"\",\"\"\n",
        "stray_quote": "a,b\nx\"y,z\n",
        "text_after_quote": "a,b\n\"x\"y,z\n",
        "unterminated": "a,b\n\"[[1,2,3,4,5,6]\n",
        "field_count": "a,b\n1\n1,2,3\n",
        "lone_cr": "a,b\r1,2\r3,4\r",
        "empty_fields": "a,b,c\n,,\n\"\",,\n",
        "single_column_empty": "a\n\"\"\n\n",
        "tabs_spaces": "a\n\"\t[ [ 1 ,2,3 , 4,5,6 ]\t,[1,2,3,4,5,6] ] \"\n",
        "trailing_comma_list": "a\n\"[[1,2,3,4,5,6],]\"\n\"[[1,2,3,4,5,6]],\"\n",
        "nul_bytes": "a,b\n\x00,\"\x00\"\n",
    }
    out.update(csv_files_2d(np.random.default_rng(20261217)))
    return {k: v.encode("utf-8", "surrogatepass") for k, v in out.items()}


def csv_files_2d(rng: np.random.Generator) -> dict[str, str]:
    """The JAAD layout of tools/jaad_to_csv.py (its own random stream): 4-wide pixel
    boxes, crossing_obs / crossing_true flat lists of floats, label a float, and their
    edge cases (values other than 0 / 1, counts that disagree, number cells that are
    not numbers)."""
    header = "ID,bounding_box,future_bounding_box,scenefolderpath,filename,crossing_obs,crossing_true,label"

    def boxes(n: int) -> str:
        return str(np.round(rng.uniform(0, 1920, (n, 4)), 2).tolist())

    def row(i: int, obs: int, pred: int, cross: str | None = None, label: str | None = None) -> str:
        c = cross if cross is not None else str([float(v) for v in rng.integers(0, 2, pred)])
        lab = label if label is not None else str(float(rng.integers(0, 2)))
        return (f'{i + 1}.0,"{boxes(obs)}","{boxes(pred)}","{["scene/0001"] * obs}","{[f"{k:04d}.png" for k in range(obs)]}",'
                f'"{[0.0] * obs}","{c}",{lab}')

    def table(*rows: str) -> str:
        return "\n".join([header, *rows]) + "\n"

    return {
        "jaad_4x4": table(*(row(i, 4, 4) for i in range(3))),
        "jaad_16x16": table(row(0, 16, 16)),
        "jaad_crossing_values": table(*(row(i, 2, 3, c) for i, c in enumerate(
            ["[2.0, -1.0, 0.5]", "[1e300, nan, inf]", "[0, 1, True]"]))),
        "jaad_crossing_counts": table(*(row(i, 2, 3, c) for i, c in enumerate(
            ["[0.0]", "[0.0, 0.0, 0.0, 1.0]", "[]", "0.0"]))),
        "jaad_labels": table(*(row(i, 2, 2, label=v) for i, v in enumerate(
            ["yes", '"[1.0]"', "2.0", "", " 1.0 ", "1e999", "-0"]))),
        "jaad_mixed_widths": table('1.0,"[[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]",'
                                   '"[[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]","[]","[]","[0.0, 0.0]","[0.0]",0.0'),
        "flat_lists": "a,b,c,d\n\"[]\",\"[ 1 , 2 ]\",\"[1,]\",\"[[1]]\"\n\"[1e-320, -0.0, .5]\",\"[0x10]\",\"[1 2]\",\"[\"\n",
        "number_cells": "a,b,c,d,e\n1.0,\" 2 \",3e38,4e38,-1e-46\n.5,5.,+1,nan,1,2\n",
    }


# --- the corpus -------------------------------------------------------------------

Seed = tuple[str, bytes, list[bytes]]  # name, file, option byte prefixes for the model corpus
# Self-test garbage (garble()) and metadata merged into a valid file's, 3D then 2D.
GARBAGE = ("attributes-on-box-task", "no-attributes", "f32-error-string", "f32-error-null", "short-observed",
           "ragged", "count-mismatch", "five-wide", "strings", "empty-object", "not-json", "array", "huge-numbers")
GARBAGE_2D = ("wrong", "crossing-wrong", "no-crossing", "attributes", "crossing-three", "crossing-short",
              "six-wide", "crossing-error-string", "crossing-nan")
BAD_META = {
    "meta_hidden_mismatch": {"hidden_size": "5"}, "meta_box_dim_4": {"box_dim": "4"},
    "meta_task_2d": {"task": "2D_bounding_box-intention"}, "meta_task_unknown": {"task": "3D"},
    "meta_decoder_unknown": {"decoder": "teacher_forcing"}, "meta_clamp_unknown": {"clamp": "yes"},
    "meta_predict_zero": {"predict": "0"}, "meta_predict_text": {"predict": "4 steps"},
    "meta_predict_large": {"predict": "200"}, "meta_observe_negative": {"observe": "-3"},
    "meta_format_pt": {"format": "pt"},
}
BAD_META_2D = {
    "meta_2d_task_3d": {"task": TASKS_3D[0]}, "meta_2d_task_attr": {"task": TASKS_3D[1]},
    "meta_2d_box_dim_6": {"box_dim": "6"}, "meta_2d_hardtanh_0": {"hardtanh_limit": "0"},
    "meta_2d_hardtanh_nan": {"hardtanh_limit": "nan"}, "meta_2d_hardtanh_1e999": {"hardtanh_limit": "1e999"},
    "meta_2d_hardtanh_tiny": {"hardtanh_limit": "1e-300"}, "meta_2d_hardtanh_huge": {"hardtanh_limit": "1e300"},
    "meta_2d_image_0x0": {"image_size": "0x0"}, "meta_2d_image_x": {"image_size": "x"},
    "meta_2d_image_1e999": {"image_size": "1e999x1080"}, "meta_2d_image_tiny": {"image_size": "1e-300x1e-300"},
    "meta_2d_image_huge": {"image_size": "1e300x1e300"},
    "meta_2d_input_frame": {"input_frame": "last_observed"}, "meta_2d_observe_other": {"observe": "7"},
}


def _drop(*names: str):
    return lambda t: [t.pop(n) for n in names]


def _reshape(name: str, shape: tuple[int, ...]):
    def edit(t):
        t[name] = np.resize(t[name], shape)
    return edit


SHAPES_2D = {  # model_file(edit=...) of the 2D task's misshapen or missing tensors
    "shape_2d_no_crossing_decoder": _drop("crossing_decoder.weight_ih"),
    "shape_2d_no_fc_crossing": _drop("fc_crossing.0.weight", "fc_crossing.0.bias"),
    "shape_2d_no_pos_embedding": _drop("pos_embedding.0.bias"),
    "shape_2d_fc_crossing_3": _reshape("fc_crossing.0.weight", (3, 2)),
    "shape_2d_pos_embedding_6": _reshape("pos_embedding.0.weight", (6, 2)),
    "shape_2d_crossing_decoder_6": _reshape("crossing_decoder.weight_ih", (8, 6)),
    "shape_2d_fc_speed_6": _reshape("fc_speed.weight", (6, 2)),
    "shape_2d_encoder_5": _reshape("speed_encoder.weight_ih_l0", (8, 5)),
}


def _adder(out: list[Seed], rng: np.random.Generator, **fixed):
    """add(name, option bytes, **model_file options) appends a seed; the random draws go in call order."""
    def add(name: str, opts: list[bytes], **options) -> None:
        out.append((name, model_file(rng, **{**fixed, **options}), opts))
    return add


def models(rng: np.random.Generator) -> list[Seed]:
    O = option_bytes
    out: list[Seed] = []
    add = _adder(out, rng)
    for i, (task, pos, decoder, clamp) in enumerate(itertools.product(TASKS_3D, (True, False), DECODERS, CLAMPS)):
        dtype, h = DTYPES[i % len(DTYPES)], 2 + i % 3
        opts = [O(tight=i % 3 == 0), O(bf16=True, observe=2, threads2=True, check=True),
                O(no_verify=True, horizon=2, decoder=1 + i % 2, clamp=1 + i % 2, near_clamp=True),
                O(int8=True, observe=1, threads2=i % 4 == 0, check=True)]
        add(f"h{h}_{'attr' if task == TASKS_3D[1] else 'box'}_{'pv' if pos else 'plstm'}_{decoder}_{clamp}_{dtype}",
            opts[: 1 + i % 3] if i % 2 else opts, h=h, task=task, pos_encoder=pos, decoder=decoder, clamp=clamp,
            dtype=dtype, observe=2 + i % 3, predict=1 + i % 4, count=1 + i % 3, near_clamp=i % 5 == 0,
            crossing=i % 4 == 1)
    for dtype in DTYPES:  # every dtype with the attribute task and no metadata
        add(f"h4_attr_nometa_{dtype}", [O(task=2, horizon=2), O(task=1, horizon=1, bf16=True), O()],
            h=4, task=TASKS_3D[1], dtype=dtype, metadata="none")
    add("h2_box_nometa_minimal", [O(task=1, horizon=1), O(task=2, horizon=2)], h=2, metadata="none",
        attribute_head=False)
    add("h3_box_taskonly", [O(horizon=2), O()], h=3, metadata="task-only")
    add("h3_box_notest", DEFAULT, h=3, test="none")
    add("h3_attr_notest_bf16", DEFAULT, h=3, task=TASKS_3D[1], test="none", dtype="BF16")
    add("h2_box_wrongtest", BOTH_CHECKS, h=2, test="wrong")
    add("h2_attr_wrongtest", BOTH_CHECKS, h=2, task=TASKS_3D[1], test="wrong")
    add("h3_box_attrhead_box_task", [O(), O(task=2)], h=3, attribute_head=True)
    for j, g in enumerate(GARBAGE):
        task = {"attributes-on-box-task": TASKS_3D[0], "no-attributes": TASKS_3D[1]}.get(g, TASKS_3D[j % 2])
        add(f"h2_garbage_{g}", BOTH_CHECKS, h=2, task=task, test=g)
    for name, extra in BAD_META.items():
        add(name, DEFAULT, h=2, test="none", extra=extra)
    # Plain files: wrong shapes (a box-dimension-4 model, a non-square recurrent weight),
    # an empty bias, a missing tensor (change None), huge weights.
    for name, pos, key, change, predict, opts, dtype in [
            ("shape_2d_model", True, "speed_encoder.weight_ih_l0", lambda w: w[:, :4], "2", DEFAULT, None),
            ("shape_decoder_hh", True, "speed_decoder.weight_hh", lambda w: w[:, :1], "2", DEFAULT, None),
            ("shape_empty_bias", False, "fc_speed.bias", lambda b: b[:0], "2", DEFAULT, None),
            ("missing_pos_bias", True, "pos_encoder.bias_hh_l0", None, "2", DEFAULT, None),
            ("huge_weights_f32", True, "fc_speed.weight", lambda w: w * 1e30, "3", [O(), O(bf16=True, clamp=2)],
             "F32")]:
        t = tensors_for(rng, 2, pos, False)
        if change is None:
            del t[key]
        else:
            t[key] = change(t[key])
        out.append((name, safetensors_io.serialize(t, {"task": TASKS_3D[0], "predict": predict}, dtype=dtype), opts))
    return out + models_2d(np.random.default_rng(20261216))


def models_2d(rng: np.random.Generator) -> list[Seed]:
    """The 2D task's seeds (their own random stream: the 3D seeds stay as they were).
    Option bytes: task override 3 (2D_bounding_box-intention), decoder value 3 (a
    hardtanh limit of 0.5 px), clamp value 3 (an image of 64 x 48 px)."""
    O = option_bytes
    out: list[Seed] = []
    add = _adder(out, rng, task=TASK_2D)
    for i, (pos, decoder, clamp) in enumerate(itertools.product((True, False), DECODERS, CLAMPS)):
        dtype, h, hardtanh = DTYPES[i % len(DTYPES)], 2 + i % 3, (100.0, 0.25, 2.0)[i % 3]
        opts = [O(), O(task=3, decoder=3, clamp=3, near_clamp=True, check=True),
                O(no_verify=True, horizon=2, decoder=1 + i % 2, clamp=1 + i % 2, near_clamp=True, threads2=True,
                  bf16=True),
                O(tight=True, observe=2)]
        add(f"h{h}_2d_{'pv' if pos else 'plstm'}_{decoder}_{clamp}_{dtype}_ht{hardtanh:g}", opts if i % 2 else opts[:2],
            h=h, pos_encoder=pos, decoder=decoder, clamp=clamp, dtype=dtype, observe=2 + i % 3, predict=1 + i % 4,
            count=1 + i % 3, hardtanh=hardtanh, image=((1920, 1080), (640, 360), (64, 48))[i % 3],
            near_edge=i % 2 == 0, attribute_head=i % 4 == 3)
    for dtype in ("F32", "BF16"):
        add(f"h3_2d_plain_{dtype}", [O(horizon=2), O(task=3, horizon=1, decoder=3), O(), O(task=1, horizon=1)],
            h=3, dtype=dtype, metadata="none")
    add("h3_2d_notest", DEFAULT + [O(task=2)], h=3, test="none")
    for g in GARBAGE_2D:
        add(f"h2_2d_garbage_{g}", BOTH_CHECKS, h=2, test=g)
    # 'attributes' without a task in the metadata: the task comes from the tensors alone.
    add("h2_2d_attributes_no_task", BOTH_CHECKS, h=2, test="attributes", extra={"task": ""})
    for name, extra in BAD_META_2D.items():
        add(name, DEFAULT + [O(task=3)], h=2, test="none", extra=extra)
    add("meta_3d_hardtanh", DEFAULT, task=TASKS_3D[0], h=2, test="none", extra={"hardtanh_limit": "100"})
    add("meta_3d_image", DEFAULT, task=TASKS_3D[0], h=2, test="none", extra={"image_size": "1920x1080"})
    for name, edit in SHAPES_2D.items():
        add(name, DEFAULT + [O(task=3, horizon=1)], h=2, test="none", edit=edit)
    # The committed fixture (F32, H 21, a 16-box self-test that reaches the image edges).
    path = FIXTURES / "h21_o16p16_2d_feedback.safetensors"
    if path.exists():
        opts = [O(), O(check=True, observe=2, decoder=3, clamp=3, near_clamp=True)]
        out.append(("fixture_h21_o16p16_2d_feedback", path.read_bytes(), opts))
    return out


def detections(rng: np.random.Generator) -> dict[str, bytes]:
    """Streams in the layout of bboxpred replay (docs/streaming.md), each behind options."""
    def stream(dim: int, frames: int, tracks: int, period: float, jitter: float, drop: float) -> str:
        cols = "x,y,z,w,h,d" if dim == 6 else "x,y,w,h"
        rows = [f"timestamp,id,{cols}"]
        for f in range(frames):
            t = f * period + (jitter * period * rng.uniform(-1, 1) if f else 0.0)
            for k in range(tracks):
                if rng.uniform() < drop:
                    continue
                box = [0.1 * f + k, 0.0, 2.0 + k, 0.67, 1.77, 0.73] if dim == 6 else [300 + 3 * f + 50 * k, 500, 40, 100]
                rows.append(f"{t!r},p{k}," + ",".join(repr(float(v)) for v in box))
        return "\n".join(rows) + "\n"
    odd = {
        "decreasing": "timestamp,id,x,y,z,w,h,d\n1.0,a,0,0,0,1,1,1\n0.5,a,0,0,0,1,1,1\n",
        "twice": "timestamp,id,x,y,z,w,h,d\n0,a,0,0,0,1,1,1\n0,a,1,0,0,1,1,1\n",
        "nan": "timestamp,id,x,y,z,w,h,d\n0,a,nan,0,0,1,1,1\n0.4,a,inf,0,0,1,1,1\n",
        "huge": "timestamp,id,x,y,z,w,h,d\n0,a,3e38,0,0,1,1,1\n0.4,a,-3e38,0,0,1,1,1\n0.8,a,3e38,0,0,1,1,1\n"
                "1.2,a,3e38,0,0,1,1,1\n",
        "missing_column": "timestamp,id,x,y,z,w,h\n0,a,0,0,0,1,1\n",
        "quoted": 'timestamp,id,x,y,z,w,h,d,extra\n0,"a,b",0,0,0,1,1,1,"x\ny"\n0.4,"a,b",1,0,0,1,1,1,\n',
    }
    out = {}
    for name, text in [
            ("steady3d", stream(6, 14, 3, 0.4, 0.0, 0.0)), ("jitter3d", stream(6, 20, 4, 0.4, 0.2, 0.2)),
            ("fast3d", stream(6, 40, 2, 0.05, 0.1, 0.0)), ("steady2d", stream(4, 20, 3, 1 / 30, 0.0, 0.0)),
            ("churn2d", stream(4, 30, 6, 1 / 30, 0.1, 0.5))]:
        for o in (0, 0x06, 0x08 | 0x02, 0x40, 0x80, 0x10, 0x30):
            out[f"{name}.{o:02x}"] = bytes([o | ("2d" in name)]) + text.encode()
    for name, text in odd.items():
        out[name] = bytes([0x06]) + text.encode()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("build-fuzz", "corpus"),
                   help="output directory; its safetensors/, model/, csv/ and replay/ are replaced")
    out = p.parse_args(argv).out
    dirs = ("safetensors", "model", "csv", "replay")
    for d in dirs:
        shutil.rmtree(out / d, ignore_errors=True)
        (out / d).mkdir(parents=True)
    rng = np.random.default_rng(20240611)
    for name, data, prefixes in models(rng):
        (out / "safetensors" / f"{name}.safetensors").write_bytes(data)
        for prefix in prefixes:
            (out / "model" / f"{name}.{prefix.hex()}.bin").write_bytes(prefix + data)
    for name, data in odd_safetensors().items():
        (out / "safetensors" / f"{name}.safetensors").write_bytes(data)
        (out / "model" / f"{name}.0000.bin").write_bytes(option_bytes() + data)
    for name, data in csv_files(rng).items():
        (out / "csv" / f"{name}.csv").write_bytes(data)
    for name, data in detections(np.random.default_rng(20261223)).items():
        (out / "replay" / f"{name}.bin").write_bytes(data)
    print(f"wrote {out}: " + ", ".join(f"{len(list((out / d).iterdir()))} {d}" for d in dirs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
