"""Tests of the Python tools (tools/*.py), a pytest module:

    /usr/bin/python3 -m pytest -q -p no:cacheprovider tests/test_tools.py [-k name]

The model is checked against a numpy transcription of the equations of
docs/reference-semantics.md, which shares no code with tools/pvlstm_torch.py.
"""

from __future__ import annotations

import ast
import csv
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOLS = os.path.join(ROOT, "tools")
sys.path.insert(0, TOOLS)
import export_weights  # noqa: E402
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402

torch.set_num_threads(1)


# --- numpy reference of docs/reference-semantics.md ----------------------------

def _sigmoid(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # exp(-x) = inf still gives the right 0
        return 1.0 / (1.0 + np.exp(-x))


def np_lstm_step(w: dict[str, np.ndarray], prefix: str, suffix: str, x: np.ndarray,
                 h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = (x @ w[f"{prefix}.weight_ih{suffix}"].T + w[f"{prefix}.bias_ih{suffix}"]
         + h @ w[f"{prefix}.weight_hh{suffix}"].T + w[f"{prefix}.bias_hh{suffix}"])
    i, f, g, o = np.split(z, 4, axis=1)
    c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
    return _sigmoid(o) * np.tanh(c), c


def np_encode(w: dict[str, np.ndarray], prefix: str, seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hidden = w[f"{prefix}.weight_hh_l0"].shape[1]
    h = np.zeros((seq.shape[0], hidden), dtype=seq.dtype)
    c = np.zeros_like(h)
    for t in range(seq.shape[1]):
        h, c = np_lstm_step(w, prefix, "_l0", seq[:, t], h, c)
    return h, c


def np_predict(w: dict[str, np.ndarray], obs: np.ndarray, horizon: int, decoder: str, attribute: bool,
               clamp: bool, input_frame: str = "absolute") -> tuple[np.ndarray, np.ndarray | None]:
    # last_observed: the network sees the track relative to its last observed centre.
    origin = np.zeros_like(obs[:, -1:])
    if input_frame == "last_observed":
        origin[..., :3] = obs[:, -1:, :3]
    obs = obs - origin
    vel = obs[:, 1:] - obs[:, :-1]
    h0, c0 = np_encode(w, "speed_encoder", vel)
    if "pos_encoder.weight_ih_l0" in w:
        hp, cp = np_encode(w, "pos_encoder", obs)
        h0, c0 = h0 + hp, c0 + cp
    h, c, x = h0, c0, vel[:, -1]
    box = obs[:, -1]
    boxes = []
    for _ in range(horizon):
        h, c = np_lstm_step(w, "speed_decoder", "", x, h, c)
        v = h @ w["fc_speed.weight"].T + w["fc_speed.bias"]
        if decoder == "feedback":
            x = v
        box = box + v
        boxes.append(box)
    out = np.stack(boxes, axis=1)
    if clamp:
        out[..., :2] = np.clip(out[..., :2], -100, 100)
    out = out + origin
    if not attribute:
        return out, None
    h, c, x = h0, c0, obs[:, -1]
    probs = []
    for _ in range(horizon):
        h, c = np_lstm_step(w, "attrib_decoder", "", x, h, c)
        logits = np.maximum(h @ w["fc_attrib.0.weight"].T + w["fc_attrib.0.bias"], 0)
        e = np.exp(logits - logits.max(axis=1, keepdims=True))
        probs.append(e / e.sum(axis=1, keepdims=True))
        x = np.maximum(h @ w["pos_embedding.0.weight"].T + w["pos_embedding.0.bias"], 0)
    return out, np.stack(probs, axis=1)


def np_predict_2d(w: dict[str, np.ndarray], obs: np.ndarray, horizon: int, decoder: str, limit: float,
                  clamp: bool, image: tuple[float, float] = (1920.0, 1080.0),
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 2D task by hand: (boxes, crossing probabilities, velocities)."""
    vel = obs[:, 1:] - obs[:, :-1]
    hs, cs = np_encode(w, "speed_encoder", vel)
    hp, cp = np_encode(w, "pos_encoder", obs)
    h0, c0 = hs + hp, cs + cp
    h, c, x = h0, c0, vel[:, -1]
    box = obs[:, -1].copy()
    boxes, vels = [], []
    for _ in range(horizon):
        h, c = np_lstm_step(w, "speed_decoder", "", x, h, c)
        v = np.clip(h @ w["fc_speed.weight"].T + w["fc_speed.bias"], -limit, limit)
        if decoder == "feedback":
            x = v
        box = box + v  # accumulated unclamped
        boxes.append(box)
        vels.append(v)
    out = np.stack(boxes, axis=1)
    if clamp:
        out[..., 0] = np.minimum(np.maximum(out[..., 0], 0.0), image[0])
        out[..., 1] = np.minimum(np.maximum(out[..., 1], 0.0), image[1])
    h, c, x = h0, c0, obs[:, -1]
    probs = []
    for _ in range(horizon):
        h, c = np_lstm_step(w, "crossing_decoder", "", x, h, c)
        logits = np.maximum(h @ w["fc_crossing.0.weight"].T + w["fc_crossing.0.bias"], 0)
        e = np.exp(logits - logits.max(axis=1, keepdims=True))
        probs.append(e / e.sum(axis=1, keepdims=True))
        x = np.maximum(h @ w["pos_embedding.0.weight"].T + w["pos_embedding.0.bias"], 0)
    return out, np.stack(probs, axis=1), np.stack(vels, axis=1)


def random_state_2d(hidden: int, seed: int, speed_gain: float = 1.0) -> dict[str, torch.Tensor]:
    """Random 2D weights whose input weights suit pixel inputs and whose velocities
    and crossing logits are large enough to reach the hardtanh and the image edges."""
    torch.manual_seed(seed)
    state = pvlstm_torch.PVLSTM(hidden, box_dim=4).state_dict()
    for k in list(state):
        if k.startswith(("pos_encoder.weight_ih", "crossing_decoder.weight_ih")):
            state[k] = state[k] / 1000
        elif k.startswith("pos_embedding."):
            state[k] = state[k] * 1000
        elif k.startswith("fc_speed."):
            state[k] = state[k] * speed_gain
        elif k.startswith("fc_crossing."):
            state[k] = state[k] * 20
    return state


def random_state(hidden: int, seed: int, plstm: bool = False, scale: float = 1.0) -> dict[str, torch.Tensor]:
    torch.manual_seed(seed)
    state = pvlstm_torch.PVLSTM(hidden, plstm=plstm).state_dict()
    return {k: v * scale for k, v in state.items()}


@pytest.fixture
def expect_export_error(tmp_path_factory):
    """expect_export_error(state, task) -> the message of the ExportError that exporting
    state (observe 4, predict 4) raises, each into an empty directory it must leave empty."""
    def refused(state: dict, task: str = "3D_bounding_box") -> str:
        d = tmp_path_factory.mktemp("refused")
        with pytest.raises(export_weights.ExportError) as e:
            export_weights.export(state, str(d / "x.safetensors"), task, 4, 4)
        assert not os.listdir(d), "a refused export must not leave a file"
        return str(e.value)
    return refused


def run_tool(*args: str, cwd: str = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd)


# --- safetensors_io -------------------------------------------------------------

@pytest.mark.parametrize("dtype", safetensors_io.DTYPES)
def test_safetensors_round_trip_all_dtypes(tmp_path, dtype):
    rng = np.random.default_rng(0)
    values = {"a.weight": rng.standard_normal((5, 3)) * 10, "b": rng.standard_normal(7),
              "scalar": np.array(2.5), "empty": np.zeros((0, 4))}
    exact_in_all = {"k": np.array([0.0, -0.0, 1.0, -2.5, 0.375, 57344.0, np.inf, -np.inf])}
    path = tmp_path / f"{dtype}.safetensors"
    safetensors_io.save_file({**values, **exact_in_all}, path, {"k": "v", "é": "ü\n"}, dtype=dtype)
    loaded, meta = safetensors_io.load_file(path)
    assert meta == {"k": "v", "é": "ü\n"}
    assert set(loaded) == set(values) | set(exact_in_all)
    header, _ = safetensors_io.read_header(path)
    assert all(info["dtype"] == dtype for info in header.values())
    for name, v in values.items():
        assert loaded[name].shape == v.shape, name
        if dtype == "F64":
            expect = v
        elif dtype == "F32":
            expect = v.astype(np.float32)
        elif dtype == "F16":
            expect = v.astype(np.float16)
        else:  # torch rounds float32 to bfloat16 to nearest even
            expect = torch.from_numpy(v.astype(np.float32)).to(torch.bfloat16).float().numpy()
        assert np.array_equal(loaded[name].astype(np.float64), expect.astype(np.float64)), name
    assert np.array_equal(loaded["k"].astype(np.float64), exact_in_all["k"])
    assert np.signbit(loaded["k"][1])


def test_safetensors_keeps_each_tensors_dtype(tmp_path):
    # Each tensor keeps its own type when no dtype is forced.
    mixed = {"d": np.ones(3), "f": np.ones(2, np.float32), "h": np.ones(1, np.float16),
             "bf": torch.ones(4, dtype=torch.bfloat16)}
    path = tmp_path / "mixed.safetensors"
    safetensors_io.save_file(mixed, path)
    header, _ = safetensors_io.read_header(path)
    assert {k: v["dtype"] for k, v in header.items()} == {"d": "F64", "f": "F32", "h": "F16", "bf": "BF16"}
    loaded, meta = safetensors_io.load_file(path)
    assert meta == {} and all(np.all(v == 1) for v in loaded.values())


def test_bf16_rounding():
    rng = np.random.default_rng(1)
    x32 = (rng.standard_normal(20000) * 10.0 ** rng.integers(-38, 38, 20000)).astype(np.float32)
    x32 = np.concatenate([x32, np.float32([1 + 2 ** -8, 1 + 3 * 2 ** -8, 3.3895314e38, np.nan])])
    mine = safetensors_io.decode(safetensors_io.encode(x32, "BF16"), "BF16", x32.shape)
    ref = torch.from_numpy(x32).to(torch.bfloat16).float().numpy()
    assert np.array_equal(mine, ref, equal_nan=True)
    assert mine[-4] == 1.0 and mine[-3] == 1 + 2 ** -6  # ties go to even
    # From float64, rounding must be direct (no double rounding through float32):
    # 1 + 2^-8 + 2^-40 is just above the tie, so it rounds up; a float32 detour
    # would drop the 2^-40 and round the tie down to 1.
    x64 = np.array([1 + 2 ** -8 + 2 ** -40, -(1 + 2 ** -8 + 2 ** -40), 1 + 2 ** -8])
    got = safetensors_io.decode(safetensors_io.encode(x64, "BF16"), "BF16", x64.shape)
    assert list(got) == [1 + 2 ** -7, -(1 + 2 ** -7), 1.0], got


def test_safetensors_layout_matches_reference_bytes():
    # Byte strings produced by the reference implementation (huggingface/safetensors tests).
    data = np.arange(6, dtype=np.float32)
    expect = (struct.pack("<Q", 72) + b'{"attn0":{"dtype":"F32","shape":[1,1,2,3],"data_offsets":[0,24]}}'
              + b" " * 7 + data.tobytes())
    assert safetensors_io.serialize({"attn0": data.reshape(1, 1, 2, 3)}) == expect
    expect = struct.pack("<Q", 64) + b'{"test":{"dtype":"F32","shape":[2,2],"data_offsets":[0,16]}}    ' + bytes(16)
    assert safetensors_io.serialize({"test": torch.zeros(2, 2)}) == expect
    assert safetensors_io.serialize({}, {"framework": "pt"}) == (
        struct.pack("<Q", 40) + b'{"__metadata__":{"framework":"pt"}}' + b" " * 5)


def test_safetensors_layout_rules():
    rng = np.random.default_rng(2)
    tensors = {"z": rng.standard_normal((3, 5)), "a": rng.standard_normal(7).astype(np.float32),
               "m": rng.standard_normal(9).astype(np.float16), "b": torch.randn(3, dtype=torch.bfloat16),
               "c": rng.standard_normal(2)}
    raw = safetensors_io.serialize(tensors, {"x": "y" * 13})
    assert raw == safetensors_io.serialize(dict(reversed(list(tensors.items()))), {"x": "y" * 13})
    (n,) = struct.unpack("<Q", raw[:8])
    assert n % 8 == 0
    text = raw[8:8 + n].decode()
    assert text.startswith('{"__metadata__":') and text == text.rstrip() + " " * (len(text) - len(text.rstrip()))
    header = json.loads(text)
    del header["__metadata__"]
    order = list(header)  # JSON order is the data order
    assert order == ["c", "z", "a", "b", "m"], order  # F64, F32, BF16, F16, then by name
    position = 0
    for name in order:
        begin, end = header[name]["data_offsets"]
        assert begin == position and end >= begin
        position = end
    assert position == len(raw) - 8 - n
    # The reader refuses gaps, overlaps, and a data area longer than the tensors.
    gap = raw[:8] + text.replace('"data_offsets":[0,', '"data_offsets":[8,', 1).encode() + raw[8 + n:]
    for bad in (gap, raw + b"\0" * 8, raw[:-1]):
        with pytest.raises(safetensors_io.SafetensorsError):  # a malformed file
            safetensors_io.load_bytes(bad)


def test_save_file_is_atomic(tmp_path):
    path = tmp_path / "w.safetensors"
    safetensors_io.save_file({"a": np.ones(2)}, path)
    with pytest.raises(safetensors_io.SafetensorsError):  # an int64 tensor
        safetensors_io.save_file({"a": np.ones(2), "bad": np.ones(2, dtype=np.int64)}, path)
    assert os.listdir(tmp_path) == ["w.safetensors"]
    assert np.array_equal(safetensors_io.load_file(path)[0]["a"], np.ones(2))


def test_deep_json_is_refused_as_the_cpp_loader_does(tmp_path):
    # A header or self-test of thousands of '[' raised RecursionError (a traceback in
    # check_selftest and every header reader); deeper than 16 levels is refused, as
    # the C++ loader refuses it ("nested deeper than 16 levels").
    deep = "[" * 5000 + "]" * 5000
    # nlohmann's depth, which the C++ loader checks: a scalar is one level below its
    # container, so 16 arrays may hold arrays but not numbers.
    for text in ('{"x":' + deep + "}", '{"x":' + "[" * 17 + "]" * 17 + "}", '{"x":' + "[" * 16 + "1" + "]" * 16 + "}"):
        with pytest.raises(safetensors_io.SafetensorsError, match="^header: JSON nested deeper than 16 levels$"):
            safetensors_io.parse_header(struct.pack("<Q", len(text)) + text.encode())
    sixteen = "[" * 16 + "]" * 16
    assert safetensors_io.loads_json('{"x":' + sixteen + "}", "t") == {"x": json.loads(sixteen)}
    assert safetensors_io.loads_json('{"x":' + "[" * 15 + "1" + "]" * 15 + "}", "t")
    with pytest.raises(safetensors_io.SafetensorsError, match="^t is not valid JSON"):
        safetensors_io.loads_json("{", "t")

    header = '{"__metadata__":{},"x":' + deep + "}"
    bad_header = tmp_path / "header.safetensors"
    bad_header.write_bytes(struct.pack("<Q", len(header)) + header.encode())
    src = os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_last_minimal.safetensors")
    tensors, meta = safetensors_io.load_file(src)
    bad_selftest, not_object = tmp_path / "selftest.safetensors", tmp_path / "list.safetensors"
    safetensors_io.save_file(tensors, bad_selftest, {**meta, "selftest": '{"observed":' + deep + "}"})
    safetensors_io.save_file(tensors, not_object, {**meta, "selftest": "[1]"})
    r = run_tool("tools/check_selftest.py", str(bad_header), str(bad_selftest), str(not_object), src)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.splitlines() == [
        f"{bad_header}: cannot check: header: JSON nested deeper than 16 levels",
        f"{bad_selftest}: cannot check: metadata 'selftest': JSON nested deeper than 16 levels",
        f"{not_object}: cannot check: metadata 'selftest' is not a JSON object"], r.stderr
    assert r.stdout.strip().endswith(" ok")  # the good file after them is still checked
    r = run_tool("tools/safetensors_io.py", str(bad_header))
    assert r.returncode == 1 and r.stderr == f"{bad_header}: error: header: JSON nested deeper than 16 levels\n"


# --- weights_metadata -------------------------------------------------------------

FIXTURE_3D = os.path.join(ROOT, "tests", "fixtures", "h96_o4p4_last_minimal.safetensors")


def test_weights_metadata_refuses_what_is_not_a_weights_file(tmp_path, monkeypatch, capsys):
    # a CSV gave a JSONDecodeError traceback, a missing file a FileNotFoundError one:
    # one error line each, exit 1. tests/test_weights_metadata.py checks the edits
    # themselves with the module's loader.
    import weights_metadata
    text = tmp_path / "x.csv"
    text.write_text("ID,bounding_box\n1,[[1.0]]\n")
    good = tmp_path / "w.safetensors"
    good.write_bytes(open(FIXTURE_3D, "rb").read())
    monkeypatch.setitem(sys.modules, "bboxpred", None)  # not importable: the edit cannot be checked
    assert weights_metadata.main(["--set", "fps=2", str(text), str(tmp_path / "missing"), str(good)]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 3 and all(line.startswith("weights_metadata.py: error: ") for line in lines), lines
    assert f"{text}: not a safetensors file" in lines[0] and f"{tmp_path / 'missing'}: No such file" in lines[1]
    assert f"{good}: left unchanged: the bboxpred module checks the edited file" in lines[2]
    assert text.read_text() == "ID,bounding_box\n1,[[1.0]]\n"
    assert good.read_bytes() == open(FIXTURE_3D, "rb").read()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.safetensors", "x.csv"]  # no temporary left


# --- pvlstm_torch ----------------------------------------------------------------

@pytest.mark.parametrize("plstm", [False, True])
def test_forward_matches_numpy_reference(plstm):
    observed = export_weights.synthetic_tracks(5, 6, seed=3)
    # Scaled weights: the default ones leave gates near 0.5 and would hide errors.
    state = random_state(7, seed=11, plstm=plstm, scale=3.0)
    w = {k: v.double().numpy() for k, v in state.items()}
    model = pvlstm_torch.PVLSTM(7, plstm=plstm).double()
    model.load_state_dict({k: v.double() for k, v in state.items()})
    for decoder in pvlstm_torch.DECODERS:
        boxes, attrs = pvlstm_torch.predict_boxes(model, observed, 9, decoder, True, clamp=True)
        ref_boxes, ref_attrs = np_predict(w, observed, 9, decoder, True, clamp=True)
        assert np.max(np.abs(boxes.numpy() - ref_boxes)) < 1e-12, decoder
        assert np.max(np.abs(attrs.numpy() - ref_attrs)) < 1e-12, decoder
        assert np.allclose(attrs.numpy().sum(axis=2), 1.0)
        no_attr, none = pvlstm_torch.predict_boxes(model, observed, 9, decoder, False, clamp=True)
        assert none is None and torch.equal(no_attr, boxes)
    # The two decoder modes must differ, or the test above proves nothing.
    a, _ = pvlstm_torch.predict_boxes(model, observed, 9, "last_velocity")
    b, _ = pvlstm_torch.predict_boxes(model, observed, 9, "feedback")
    assert torch.max(torch.abs(a - b)) > 1e-3


def test_state_dict_keys_and_shapes():
    model = pvlstm_torch.PVLSTM(7)
    shapes = pvlstm_torch.required_keys(7)
    assert {k: tuple(v.shape) for k, v in model.state_dict().items()} == shapes
    assert "pos_encoder.weight_ih_l0" in shapes and len(shapes) == 28
    plstm = pvlstm_torch.PVLSTM(7, plstm=True).state_dict()
    assert set(plstm) == {k for k in shapes if not k.startswith("pos_encoder.")}


def test_speed2pos_clamps_x_y_not_z():
    last = torch.tensor([[99.0, -99.5, 99.0, 0.6, 1.7, 0.7]], dtype=torch.float64)
    vel = torch.tensor([[[0.75, -0.25, 0.75, 0.0, 0.0, 0.0]] * 3], dtype=torch.float64)
    clamped = pvlstm_torch.speed2pos(vel, last, clamp=True)[0]
    free = pvlstm_torch.speed2pos(vel, last, clamp=False)[0]
    assert free[:, 0].tolist() == [99.75, 100.5, 101.25] and free[:, 1].tolist() == [-99.75, -100.0, -100.25]
    assert clamped[:, 0].tolist() == [99.75, 100.0, 100.0]
    assert clamped[:, 1].tolist() == [-99.75, -100.0, -100.0]
    assert clamped[:, 2].tolist() == [99.75, 100.5, 101.25]  # z is never clamped
    assert torch.equal(clamped[:, 3:], free[:, 3:])
    # Positions accumulate step by step from the last box, in the input's precision.
    v32 = torch.tensor([[[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]] * 10])
    got = pvlstm_torch.speed2pos(v32, torch.tensor([[40.0, 0, 0, 0, 0, 0]]), clamp=False)[0, :, 0]
    expect = np.float32(40.0)
    for t in range(10):
        expect = np.float32(expect + np.float32(0.1))
        assert got[t].item() == float(expect)


# --- export_weights --------------------------------------------------------------

def test_export_refuses_a_task_contradicting_the_tensors(expect_export_error):
    # A 3D checkpoint (6-wide inputs) under the 2D task, and a 2D one under each 3D task.
    message = expect_export_error(random_state(7, 0), task="2D_bounding_box-intention")
    assert "3D model" in message and "6 wide" in message and "--task 3D_bounding_box" in message, message
    torch.manual_seed(0)
    state2d = pvlstm_torch.PVLSTM(7, box_dim=4).state_dict()
    for task in ("3D_bounding_box", "3D_bounding_box-attribute"):
        message = expect_export_error(state2d, task=task)
        assert "2D model" in message and "4 wide" in message and "--task 2D_bounding_box-intention" in message, message
    # Neither 4 nor 6 wide: not a model of either task.
    odd = {k: (torch.cat([v, v[:, :1]], dim=1) if k.endswith("weight_ih_l0") else v) for k, v in state2d.items()}
    message = expect_export_error(odd, task="2D_bounding_box-intention")
    assert "input width must be 4" in message, message
    message = expect_export_error(random_state(7, 0), task="2D_bounding_box")
    assert "unknown task" in message and "2D_bounding_box-intention" in message, message


def test_export_refuses_missing_wrong_and_non_finite_tensors(tmp_path, expect_export_error):
    state = random_state(7, 0)
    for key in ("speed_decoder.bias_hh", "fc_speed.weight", "speed_encoder.weight_hh_l0",
                "pos_encoder.bias_ih_l0"):
        broken = {k: v for k, v in state.items() if k != key}
        message = expect_export_error(broken)
        assert key in message and "missing" in message, message
    # Attribute tensors are needed by the attribute task only.
    broken = {k: v for k, v in state.items() if not k.startswith("fc_attrib.")}
    message = expect_export_error(broken, task="3D_bounding_box-attribute")
    assert "fc_attrib.0." in message, message
    for key, shape in (("fc_speed.weight", (6, 8)), ("pos_embedding.0.bias", (5,)),
                       ("speed_encoder.weight_hh_l0", (28, 8)), ("attrib_decoder.weight_ih", (28, 4))):
        message = expect_export_error({**state, key: torch.zeros(shape)})
        assert key in message and "shape" in message, message
    for value in (float("nan"), float("inf")):
        bad = state["speed_decoder.weight_hh"].clone()
        bad[3, 2] = value
        message = expect_export_error({**state, "speed_decoder.weight_hh": bad})
        assert "speed_decoder.weight_hh" in message and "non-finite" in message, message
    message = expect_export_error({**state, "module.fc_speed.weight": state["fc_speed.weight"]})
    assert "module.fc_speed.weight" in message, message
    # A value beyond the F16 range cannot be stored as F16.
    big = state["fc_speed.bias"].clone()
    big[0] = 1e6
    with pytest.raises(export_weights.ExportError) as e:
        export_weights.export({**state, "fc_speed.bias": big}, str(tmp_path / "x.safetensors"),
                              "3D_bounding_box", 4, 4, dtype="F16")
    assert "fc_speed.bias" in str(e.value) and "F16" in str(e.value), e.value


@pytest.mark.parametrize("dtype, plstm", [("F32", False), ("F16", False), ("BF16", True), ("F64", False)])
def test_export_selftest_is_computed_from_stored_weights(tmp_path, dtype, plstm):
    src = {k: v for k, v in random_state(7, 5, plstm=plstm, scale=3.0).items() if not k.startswith("crossing")}
    path = tmp_path / f"{dtype}.safetensors"
    meta = export_weights.export(src, path, "3D_bounding_box-attribute", 5, 7, "feedback", "reference",
                                 dtype, 6, seed=9)
    tensors, stored_meta = safetensors_io.load_file(path)
    assert stored_meta == meta and set(tensors) == set(src)
    for key in ("format", "task", "box_dim", "hidden_size", "observe", "predict", "decoder", "clamp"):
        assert key in meta, key
    assert (meta["format"], meta["hidden_size"], meta["observe"], meta["predict"]) == (
        "bboxpred-pvlstm/1", "7", "5", "7")
    test = json.loads(meta["selftest"])
    obs = np.array(test["observed"])
    assert obs.shape == (6, 5, 6) and np.array(test["predicted"]).shape == (6, 7, 6)
    assert np.array(test["attributes"]).shape == (6, 7, 3)
    assert np.array_equal(obs.astype(np.float32), obs)  # float32 runs see the same inputs
    w = {k: v.astype(np.float64) for k, v in tensors.items()}
    ref_boxes, ref_attrs = np_predict(w, obs, 7, "feedback", True, clamp=True)
    assert np.max(np.abs(np.array(test["predicted"]) - ref_boxes)) < 1e-12
    assert np.max(np.abs(np.array(test["attributes"]) - ref_attrs)) < 1e-12
    w32 = {k: v.astype(np.float32) for k, v in tensors.items()}
    b32, a32 = np_predict(w32, obs.astype(np.float32), 7, "feedback", True, clamp=True)
    assert 0 < test["f32_error"] < 1e-3 and 0 < test["f32_attr_error"] < 1e-4, test
    assert np.max(np.abs(b32 - ref_boxes)) < max(10 * test["f32_error"], 1e-5)
    if dtype in ("F16", "BF16"):
        # With the unrounded weights the self-test would differ: it was computed as stored.
        orig = {k: v.double().numpy() for k, v in src.items()}
        unrounded, _ = np_predict(orig, obs, 7, "feedback", True, clamp=True)
        assert np.max(np.abs(unrounded - ref_boxes)) > 1e-6


def test_f64_export_keeps_float64_weights(tmp_path):
    # Weights that float32 cannot hold: the float64 self-test must run on them as
    # stored (the torch module was once float32 while loading them, off by ~3e-8).
    rng = np.random.default_rng(3)
    src = {k: v.double() + torch.from_numpy(rng.uniform(-1e-7, 1e-7, tuple(v.shape)))
           for k, v in random_state(5, 4).items() if not k.startswith("crossing")}
    model = pvlstm_torch.model_from_tensors(src, torch.float64, True)
    for k, v in src.items():
        assert torch.equal(model.state_dict()[k], v), k
    path = tmp_path / "f64.safetensors"
    meta = export_weights.export(src, path, "3D_bounding_box-attribute", 4, 3, "last_velocity", "none", "F64", 3)
    tensors, _ = safetensors_io.load_file(path)
    test = json.loads(meta["selftest"])
    ref, _ = np_predict(tensors, np.array(test["observed"]), 3, "last_velocity", True, clamp=False)
    assert np.max(np.abs(np.array(test["predicted"]) - ref)) < 1e-12


def test_selftest_tracks_exercise_the_clamp():
    tracks = export_weights.synthetic_tracks(5, 4, seed=0, fps=2.0)
    assert tracks.shape == (5, 4, 6) and np.all(tracks[:, :, 2] > 0) and np.all(tracks[:, :, 3:] > 0.3)
    assert 99 < tracks[-1, -1, 0] < 100 and tracks[-1, -1, 0] > tracks[-1, -2, 0]  # near +100, outward
    assert -100 < tracks[-2, -1, 0] < -99 and tracks[-2, -1, 0] < tracks[-2, -2, 0]
    step = np.linalg.norm(np.diff(tracks[:3, :, [0, 2]], axis=1), axis=2)
    assert np.all((step > 0.2) & (step < 1.2)), step  # about 1.3 m/s at 2 fps
    # A model that keeps the last observed velocity pushes the edge track past 100 m.
    state = {k: torch.zeros_like(v) for k, v in random_state(7, 0).items()}
    state["fc_speed.bias"] = torch.tensor([0.65, 0, 0, 0, 0, 0])
    model = pvlstm_torch.PVLSTM(7)
    model.load_state_dict(state)
    boxes, _ = pvlstm_torch.predict_boxes(model.double(), tracks, 4, clamp=True)
    assert boxes[-1, -1, 0].item() == 100.0


def test_export_reexport_keeps_fitted_keys_and_never_replaces_its_input(tmp_path):
    d = str(tmp_path)
    shipped = os.path.join(d, "w.safetensors")
    shutil.copyfile(os.path.join(ROOT, "weights/pvlstm_jaad_16x16.safetensors"), shipped)
    before = open(shipped, "rb").read()
    _, meta = safetensors_io.load_file(shipped)
    # -o naming the input, directly or through a link, is refused and leaves it whole.
    os.symlink(shipped, os.path.join(d, "link.safetensors"))
    for out in (shipped, os.path.join(d, "link.safetensors"), os.path.join(d, ".", "w.safetensors")):
        r = run_tool("tools/export_weights.py", shipped, "-o", out)
        assert r.returncode == 1 and "is the input" in r.stderr, r.stderr
    assert open(shipped, "rb").read() == before
    # A plain re-export keeps fps and the keys fitted to the network.
    again = os.path.join(d, "again.safetensors")
    r = run_tool("tools/export_weights.py", shipped, "-o", again, "--selftest-count", "1")
    assert r.returncode == 0, r.stderr
    kept = safetensors_io.load_file(again)[1]
    assert all(kept[k] == meta[k] for k in ("fps", "crossing_threshold", "uncertainty")), sorted(kept)
    # Another horizon drops them, saying so.
    r = run_tool("tools/export_weights.py", shipped, "-o", os.path.join(d, "p8.safetensors"), "--predict", "8",
                 "--selftest-count", "1")
    assert r.returncode == 0 and "'uncertainty' dropped" in r.stderr and "predict" in r.stderr, r.stderr
    short = safetensors_io.load_file(os.path.join(d, "p8.safetensors"))[1]
    assert "uncertainty" not in short and "crossing_threshold" not in short and short["fps"] == meta["fps"]


def test_export_refuses_what_the_loader_would_refuse(tmp_path):
    d = str(tmp_path)
    ckpt = os.path.join(d, "m.pkl")
    torch.save(random_state(7, 1), ckpt)
    common = ["tools/export_weights.py", ckpt, "--task", "3D_bounding_box-attribute", "-o",
              os.path.join(d, "x.safetensors")]
    for extra, words in ((["--observe", "1001", "--predict", "4"], "at most 1000 steps"),
                         (["--observe", "4", "--predict", "100000000"], "at most 1000 steps"),
                         (["--observe", "4", "--predict", "4", "--selftest-count", "100000000"],
                          "Limits::maxSelfTestFlops"),
                         (["--observe", "4", "--predict", "4", "--fps", "inf"], "finite number > 0")):
        r = run_tool(*common, *extra)
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr, (extra, r.stderr)
        assert not os.path.exists(os.path.join(d, "x.safetensors"))
    # Finite weights whose float32 self-test overflows.
    huge = {**random_state(7, 1), "fc_speed.weight": torch.full((6, 7), 3e38)}
    torch.save(huge, ckpt)
    r = run_tool(*common, "--observe", "4", "--predict", "4")
    assert r.returncode == 1 and "overflows float32" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_command_line_tools(tmp_path):
    d = str(tmp_path)
    ckpt = os.path.join(d, "model_1e-05_7.pkl")
    torch.save(random_state(7, 1), ckpt)
    out = os.path.join(d, "w.safetensors")
    r = run_tool("tools/export_weights.py", ckpt, "--task", "3D_bounding_box-attribute", "--observe", "4",
                 "--predict", "5", "--dtype", "BF16", "--selftest-count", "3", "-o", out)
    assert r.returncode == 0, r.stderr
    _, meta = safetensors_io.load_file(out)
    assert meta["source"] == "model_1e-05_7.pkl" and len(json.loads(meta["selftest"])["observed"]) == 3
    r = run_tool("tools/check_selftest.py", out)
    assert r.returncode == 0 and " ok" in r.stdout, r.stdout + r.stderr
    # Re-export the bboxpred file itself: its metadata supplies the options.
    again = os.path.join(d, "again.safetensors")
    r = run_tool("tools/export_weights.py", out, "-o", again)
    assert r.returncode == 0, r.stderr
    assert safetensors_io.load_file(again)[1]["predict"] == "5"
    # A tampered self-test must be caught.
    tensors, meta = safetensors_io.load_file(out)
    test = json.loads(meta["selftest"])
    test["predicted"][1][2][0] += 1e-7
    header, _ = safetensors_io.read_header(out)
    safetensors_io.save_file(tensors, out, {**meta, "selftest": json.dumps(test)}, dtype="BF16")
    r = run_tool("tools/check_selftest.py", out)
    assert r.returncode == 1 and "FAIL" in r.stdout, r.stdout + r.stderr
    r = run_tool("tools/export_weights.py", ckpt, "--task", "2D_bounding_box-intention", "--observe", "4",
                 "--predict", "4", "-o", os.path.join(d, "2d.safetensors"))
    assert r.returncode == 1 and "3D model" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not os.path.exists(os.path.join(d, "2d.safetensors"))
    broken = {k: v for k, v in random_state(7, 1).items() if k != "speed_encoder.bias_hh_l0"}
    torch.save(broken, ckpt)
    r = run_tool("tools/export_weights.py", ckpt, "--task", "3D_bounding_box", "--observe", "4",
                 "--predict", "4", "-o", os.path.join(d, "broken.safetensors"))
    assert r.returncode == 1 and "speed_encoder.bias_hh_l0" in r.stderr, r.stderr


@pytest.mark.parametrize("tool", ["export_weights.py", "check_selftest.py", "make_fixtures.py",
                                  "safetensors_io.py"])
def test_command_line_tool_help(tool):
    r = run_tool(f"tools/{tool}", "--help")
    assert r.returncode == 0 and "usage" in r.stdout


def test_committed_fixtures_are_consistent():
    fixtures = os.path.join(ROOT, "tests", "fixtures")
    names = sorted(f for f in os.listdir(fixtures) if f.endswith(".safetensors"))
    assert names, "no fixtures"
    total = 0
    for name in names:
        path = os.path.join(fixtures, name)
        total += os.path.getsize(path)
        tensors, meta = safetensors_io.load_file(path)
        w = {k: v.astype(np.float64) for k, v in tensors.items()}
        if name.endswith("_plain.safetensors"):
            # No metadata at all, and the very tensors of its exported twin.
            assert meta == {}, name
            twin, _ = safetensors_io.load_file(path.replace("_plain", ""))
            assert set(twin) <= set(tensors) and all(np.array_equal(twin[k], tensors[k]) for k in twin), name
            assert tensors["speed_encoder.weight_ih_l0"].shape[1] == 4, name
            continue
        test = json.loads(meta["selftest"])
        if meta["task"] == "2D_bounding_box-intention":
            assert meta["box_dim"] == "4" and meta["image_size"] == "1920x1080", name
            limit = float(meta["hardtanh_limit"])
            boxes, probs, vels = np_predict_2d(w, np.array(test["observed"]), int(meta["predict"]),
                                               meta["decoder"], limit, meta["clamp"] == "reference")
            # The small-limit fixture saturates the hardtanh, the others do not.
            assert (np.abs(vels) == limit).any() == (limit < 100), name
            assert np.max(np.abs(boxes - np.array(test["predicted"]))) < 1e-9, name
            assert np.max(np.abs(probs - np.array(test["crossing"]))) < 1e-12, name
            # Every 2D fixture has a prediction on an image edge (the clamp bites).
            on_edge = (boxes[..., 0] == 0) | (boxes[..., 0] == 1920) | (boxes[..., 1] == 0) | (boxes[..., 1] == 1080)
            assert on_edge.any(), name
            continue
        boxes, attrs = np_predict(w, np.array(test["observed"]), int(meta["predict"]), meta["decoder"],
                                  meta["task"].endswith("attribute"), meta["clamp"] == "reference",
                                  meta.get("input_frame", "absolute"))
        assert np.max(np.abs(boxes - np.array(test["predicted"]))) < 1e-9, name
        if attrs is not None:
            assert np.max(np.abs(attrs - np.array(test["attributes"]))) < 1e-9, name
    assert total < 7_400_000, total


# --- data tools and training -------------------------------------------------------

def test_write_csvs_renames_the_whole_set_or_nothing(tmp_path):
    """box_csv.write_csvs, which the data tools write through: pandas' layout, and a
    failure leaves neither a temporary file nor a half-replaced set."""
    import box_csv
    good = str(tmp_path / "a.csv")
    assert box_csv.write_csv(good, ["ID", "bounding_box"], [["1", "[[1.0, 2.0]]"]]) == 1
    before = open(good).read()
    assert before == 'ID,bounding_box\n1,"[[1.0, 2.0]]"\n'

    def rows():
        yield ["2", "[]"]
        raise RuntimeError("a row that cannot be made")
    with pytest.raises(RuntimeError):
        box_csv.write_csvs({good: (["ID", "bounding_box"], [["3", "[]"]]), str(tmp_path / "b.csv"): (["ID"], rows())})
    assert os.listdir(tmp_path) == ["a.csv"] and open(good).read() == before


def test_read_columns_refuses_deep_nesting_naming_the_line(tmp_path):
    """box_csv.read_columns, which every tool reading sample CSVs goes through: a cell
    of thousands of '[' made json raise RecursionError, a traceback
    in every caller; it is a ValueError naming the file, line and column."""
    import box_csv
    path = str(tmp_path / "deep.csv")
    with open(path, "w") as f:
        f.write('ID,bounding_box\n1,"[[1.0, 2.0]]"\n2,"' + "[" * 5000 + "]" * 5000 + '"\n'
                '3,"' + "[" * 5000 + 'nan"\n')
    with pytest.raises(ValueError, match=re.escape(f"{path}:3: column bounding_box: lists or expressions nested")):
        box_csv.read_columns(path, ["bounding_box"])
    with open(path, "w") as f:  # a nan first: json fails at once, then the nan-reading retry recurses
        f.write('ID,bounding_box\n3,"[nan, ' + "[" * 5000 + "]" * 5000 + ']"\n')
    with pytest.raises(ValueError, match=re.escape(f"{path}:2: column bounding_box: lists or expressions nested")):
        box_csv.read_columns(path, ["bounding_box"])
    with open(path, "w") as f:  # literal_eval's parser stack overflows: a MemoryError
        f.write('ID,bounding_box\n1,"[' + "-" * 100000 + '1]"\n')
    with pytest.raises(ValueError, match=re.escape(f"{path}:2: column bounding_box: lists or expressions nested")):
        box_csv.read_columns(path, ["bounding_box"])
    with open(path, "w") as f:  # csv.DictReader would keep the second copy silently
        f.write('ID,bounding_box,bounding_box\n1,"[[1.0]]","[[2.0]]"\n')
    with pytest.raises(ValueError, match="names column 'bounding_box' more than once"):
        box_csv.read_columns(path, ["bounding_box"])
    # a depth the data never needs but the parsers take stays a parse (the caller's
    # shape check then refuses it)
    assert box_csv._parse_list("[" * 100 + "]" * 100) is not None


def test_ethucy_to_csv_lifts_windows_splits_and_labels(tmp_path):
    import box_csv
    d = str(tmp_path)
    rows = []
    for k in range(20):                      # frames 0 .. 190
        f = 10 * k
        rows.append(f"{f}.0 1.0 {0.1 * k:.6f} 2.5")       # 0.25 m/s: moving
        rows.append(f"{f}.0 2.0 5.0 -1.0")                 # standing
        if f != 50:                                        # a gap breaks ped 3's track
            rows.append(f"{f}.0 3.0 {-0.05 * k:.6f} 0.0")  # 0.125 m/s: standing
    with open(os.path.join(d, "scene.txt"), "w") as fh:
        fh.write("\n".join(rows) + "\n")
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--files", "scene.txt",
                 "--observe", "2", "--predict", "2", "--holdout", "0.5")
    assert r.returncode == 0, r.stderr
    cols = ("ID", "frame", "bounding_box", "future_bounding_box", "attribute", "future_attribute")
    got = {s: box_csv.read_columns(os.path.join(d, f"ethucy_{s}_2_2.csv"), cols) for s in ("train", "val", "test")}
    # Holdout 0.5 of frames 0..190: val windows lie in [95, 142.5), test in [142.5, 190].
    per_ped = {s: {i: sum(x == f"scene_{i}" for x in got[s]["ID"]) for i in (1, 2, 3)} for s in got}
    assert per_ped == {"train": {1: 7, 2: 7, 3: 3}, "val": {1: 2, 2: 2, 3: 2}, "test": {1: 2, 2: 2, 3: 2}}, per_ped
    for s, c in got.items():
        for pid, frames, obs, fut, a_obs, a_fut in zip(*(c[k] for k in cols)):
            assert all(b - a == 10 for a, b in zip(frames, frames[1:])), (s, pid, frames)
            for f, box in zip(frames, obs + fut):
                k = f // 10
                x, z = {"scene_1": (0.1 * k, 2.5), "scene_2": (5.0, -1.0), "scene_3": (-0.05 * k, 0.0)}[pid]
                assert np.allclose(box, [x, 0.0, z, 0.67, 1.77, 0.73], atol=1e-12), (pid, f, box)
            want = "moving" if pid == "scene_1" else "standing"
            assert set(a_obs + a_fut) == {want}, (pid, a_obs, a_fut)
    with open(os.path.join(d, "bad.txt"), "w") as fh:
        fh.write("0.0 1.0 0.5 0.5\n10.0 1.0 nan 0.5\n")
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--files", "bad.txt")
    assert r.returncode != 0 and "bad.txt:2" in r.stderr and "Traceback" not in r.stderr, r.stderr
    with open(os.path.join(d, "text.txt"), "w") as fh:
        fh.write("0.0 1.0 0.5 0.5\n10.0 one 0.6 0.5\n")
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--files", "text.txt")
    assert r.returncode != 0 and "text.txt:2" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--files", "absent.txt")
    assert r.returncode != 0 and "absent.txt" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_ethucy_loso_folds_split_whole_pedestrians_and_hold_out_the_scene(tmp_path):
    import box_csv
    files = {"biwi_eth": "eth", "biwi_hotel": "hotel", "students001": "univ", "students003": "univ",
             "crowds_zara01": "zara1"}
    d = str(tmp_path)
    for n, stem in enumerate(files):
        rows = []
        for ped in range(1, 31):             # 30 pedestrians a file, 12 rows each
            for k in range(12):
                rows.append(f"{10 * (k + ped)}.0 {ped}.0 {n + 0.3 * k:.6f} {0.01 * ped:.6f}")
        with open(os.path.join(d, f"{stem}.txt"), "w") as fh:
            fh.write("\n".join(rows) + "\n")
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--protocol", "loso",
                 "--observe", "2", "--predict", "2", "--val-fraction", "0.2")
    assert r.returncode == 0, r.stderr
    per_file = 30 * (12 - 4 + 1)              # every window of every track
    cols = ("ID", "scene", "frame")
    val_peds = None
    for test_scene in ("eth", "hotel", "univ", "zara1", "all"):
        splits = ("train", "val") if test_scene == "all" else ("train", "val", "test")
        got = {s: box_csv.read_columns(os.path.join(d, f"ethucy_loso_{test_scene}_{s}_2_2.csv"), cols)
               for s in splits}
        peds = {s: set(got[s]["ID"]) for s in splits}
        for a in splits:
            for b in splits:
                assert a == b or not peds[a] & peds[b], (test_scene, a, b, peds[a] & peds[b])
        if test_scene != "all":
            assert set(got["test"]["scene"]) == {test_scene}, (test_scene, set(got["test"]["scene"]))
            assert test_scene not in set(got["train"]["scene"]) | set(got["val"]["scene"]), test_scene
            assert all(p.split("_")[0] in "".join(k for k, v in files.items() if v == test_scene)
                       for p in peds["test"])
            want = {s for s in files.values()} - {test_scene}
        else:
            want = set(files.values())
        assert set(got["train"]["scene"]) == want and set(got["val"]["scene"]) == want, test_scene
        n = sum(len(got[s]["ID"]) for s in splits)
        assert n == per_file * len(files), (test_scene, n)  # nothing dropped, nothing twice
        # The val pedestrians of a scene are the same in every fold that trains on it.
        these = {p for p in peds["val"] if p.startswith("biwi_hotel_")}
        if test_scene != "hotel":
            assert these, test_scene
            assert val_peds is None or these == val_peds, test_scene
            val_peds = these
        assert 0.05 < len(peds["val"]) / (len(peds["train"]) + len(peds["val"])) < 0.4
    # The temporal protocol stays the default and writes its three files.
    r = run_tool("tools/ethucy_to_csv.py", "--data-dir", d, "--out-dir", d, "--observe", "2", "--predict", "2")
    assert r.returncode == 0 and os.path.exists(os.path.join(d, "ethucy_test_2_2.csv")), r.stderr


def test_frame_origin_makes_predictions_translation_equivariant():
    torch.manual_seed(3)
    model = pvlstm_torch.PVLSTM(16).double()
    for p in model.parameters():
        p.data.uniform_(-0.5, 0.5)
    rng = np.random.default_rng(0)
    obs = np.cumsum(rng.normal(0.0, 0.4, (5, 6, 6)), axis=1)
    obs[..., 3:] = np.abs(obs[..., 3:]) + 0.5
    shift = np.array([250.0, -31.0, 17.5, 0.0, 0.0, 0.0])  # past the +-100 m clamp in absolute terms
    for attribute in (False, True):
        base, a0 = pvlstm_torch.predict_boxes(model, obs, 4, attribute=attribute, input_frame="last_observed")
        moved, a1 = pvlstm_torch.predict_boxes(model, obs + shift, 4, attribute=attribute,
                                               input_frame="last_observed")
        assert np.allclose(moved.numpy(), base.numpy() + shift, atol=1e-9, rtol=0), \
            np.abs(moved.numpy() - base.numpy() - shift).max()
        if attribute:
            assert np.allclose(a0.numpy(), a1.numpy(), atol=1e-12)
    # The same model in the absolute frame is not equivariant (so the check can fail),
    # and last_observed is absolute applied to the translated track, translated back.
    absolute, _ = pvlstm_torch.predict_boxes(model, obs + shift, 4, input_frame="absolute")
    assert np.abs(absolute.numpy() - base.numpy() - shift).max() > 1e-3
    origin = np.zeros_like(shift)
    origin[:3] = obs[0, -1, :3]
    one, _ = pvlstm_torch.predict_boxes(model, obs[:1], 4, input_frame="last_observed")
    via, _ = pvlstm_torch.predict_boxes(model, obs[:1] - origin, 4, input_frame="absolute")
    assert np.allclose(one.numpy(), via.numpy() + origin, atol=1e-12)
    # Sizes are never translated.
    o = pvlstm_torch.frame_origin(torch.as_tensor(obs), "last_observed")
    assert torch.all(o[..., 3:] == 0) and torch.equal(o[:, 0, :3], torch.as_tensor(obs[:, -1, :3]))


@pytest.fixture(scope="module")
def synth_small(tmp_path_factory) -> dict[str, str]:
    """A small synth_jta.py set (observe 4, predict 3, stride 5, seed 3): split -> CSV."""
    d = str(tmp_path_factory.mktemp("synth_small"))
    r = run_tool("tools/synth_jta.py", "--out-dir", d, "--observe", "4", "--predict", "3", "--stride", "5",
                 "--seed", "3", "--scenes", "2", "1", "1", "--peds-per-scene", "4", "--sequence-seconds", "6")
    assert r.returncode == 0, r.stderr
    return {split: os.path.join(d, f"synth_jta_{split}_4_3_5.csv") for split in ("train", "val")}


def test_train_input_frame_last_observed_round_trips_through_export(tmp_path, synth_small):
    d = str(tmp_path)
    import box_csv
    # The same data translated on the ground by 40 m / -25 m: a last_observed model
    # cannot tell the two apart.
    moved_csv = {}
    for split in ("train", "val"):
        with open(synth_small[split], newline="") as f:
            rows = list(csv.reader(f))
        for c in ("bounding_box", "future_bounding_box"):
            col = rows[0].index(c)
            for row in rows[1:]:
                boxes = json.loads(row[col])
                row[col] = json.dumps([[b[0] + 40.0, b[1], b[2] - 25.0, *b[3:]] for b in boxes])
        moved_csv[split] = os.path.join(d, f"moved_{split}.csv")
        with open(moved_csv[split], "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows(rows)
    assert box_csv.read_columns(moved_csv["val"], ["bounding_box"])
    common = ["--observe", "4", "--predict", "3", "--fps", "30", "--attribute", "--hidden-size", "8",
              "--selftest-count", "3", "--lr", "0.02", "--max-epochs", "3", "--input-frame", "last_observed",
              "--augment", "--augment-reflect"]
    outs = {}
    for tag, data in (("orig", synth_small), ("moved", moved_csv)):
        outs[tag] = os.path.join(d, f"{tag}.safetensors")
        r = run_tool("tools/train.py", "--train", data["train"], "--val", data["val"], "--test", data["val"],
                     *common, "--out", outs[tag], "--run-dir", os.path.join(d, f"run_{tag}"))
        assert r.returncode == 0, r.stderr
    tensors, meta = safetensors_io.load_file(outs["orig"])
    assert meta["input_frame"] == "last_observed", meta.get("input_frame")
    training = json.loads(meta["training"])
    assert training["input_frame"] == "last_observed" and training["augment_reflect"] is True
    with open(os.path.join(d, "run_orig", "log.jsonl")) as f:
        assert json.loads(f.readline())["input_frame"] == "last_observed"
    assert run_tool("tools/check_selftest.py", outs["orig"]).returncode == 0
    # The self-test was computed in the model's frame: read as absolute it fails.
    st = json.loads(meta["selftest"])
    model = pvlstm_torch.model_from_tensors(tensors, torch.float64, True)
    wrong, _ = pvlstm_torch.predict_boxes(model, np.asarray(st["observed"]), 3, attribute=True,
                                          input_frame="absolute")
    assert np.abs(wrong.numpy() - np.asarray(st["predicted"])).max() > 1e-4
    # Translated data trains the same model, up to float rounding, with the same metrics.
    moved, _ = safetensors_io.load_file(outs["moved"])
    assert max(float(np.abs(tensors[k] - moved[k]).max()) for k in tensors) < 1e-3
    ta, tb = training["test_metrics"], json.loads(safetensors_io.load_file(outs["moved"])[1]["training"])["test_metrics"]
    for k in ("test_ade", "test_fde", "test_aiou", "test_fiou"):
        assert abs(ta[k] - tb[k]) < 1e-4, (k, ta[k], tb[k])
    # --input-frame is part of the recipe a resume must repeat.
    r = run_tool("tools/train.py", "--train", synth_small["train"], "--val", synth_small["val"],
                 *[c if c != "last_observed" else "absolute" for c in common[:-2]], "--augment",
                 "--augment-reflect", "--max-epochs", "5", "--resume",
                 "--out", outs["orig"], "--run-dir", os.path.join(d, "run_orig"))
    assert r.returncode != 0 and "--input-frame 'last_observed' -> 'absolute'" in r.stderr, r.stderr


def test_augment_reflection_keeps_speeds_and_mirrors_half():
    import train
    gen = torch.Generator().manual_seed(1)
    rng = np.random.default_rng(2)
    boxes = torch.as_tensor(np.cumsum(rng.normal(0.0, 0.3, (400, 7, 6)), axis=1))
    boxes[..., 3:] = 1.0
    out = train.augment(boxes, 4, 0.0, 0.0, gen, reflect=True)
    steps = lambda b: torch.linalg.norm(b[:, 1:, [0, 2]] - b[:, :-1, [0, 2]], dim=-1)  # noqa: E731
    assert torch.allclose(steps(out), steps(boxes), atol=1e-9)
    assert torch.equal(out[:, 3], boxes[:, 3]) and torch.equal(out[..., 1:2], boxes[..., 1:2])
    assert torch.allclose(out[..., 2], boxes[..., 2], atol=1e-12)  # no rotation: z stays, x mirrors or not
    mirrored = torch.all(torch.isclose(out[..., 0] - out[:, 3:4, 0], -(boxes[..., 0] - boxes[:, 3:4, 0])), dim=1)
    kept = torch.all(torch.isclose(out[..., 0], boxes[..., 0]), dim=1)
    assert torch.all(mirrored | kept) and 150 < int(mirrored.sum()) < 250, int(mirrored.sum())


@pytest.mark.parametrize("box_dim,kw", [
    (4, {"decoder": "feedback", "crossing": True, "hardtanh_limit": 100.0}),
    (6, {"attribute": True}),
])
def test_standardized_inputs_fold_into_the_plain_model(box_dim, kw):
    import input_norm
    torch.manual_seed(1)
    boxes = torch.rand(6, 12, box_dim, dtype=torch.float64) * 800.0 + 100.0
    speed, pos = pvlstm_torch.boxes_to_inputs(boxes[:, :8])
    stats = input_norm.input_stats(speed, pos)
    assert torch.allclose(stats["position"][0], pos.reshape(-1, box_dim).mean(0))
    model = pvlstm_torch.PVLSTM(16, box_dim=box_dim).double()
    raw = model(speed, pos, 4, **kw)
    before = [id(p) for p in model.parameters()]
    input_norm.standardize(model, stats)
    assert [id(p) for p in model.parameters()] == before  # the optimiser's parameters, in order
    model.double()
    with torch.no_grad():  # a head that is not dead, so that the comparison has something to compare
        model.fc_crossing[0].bias += 3.0
        model.fc_attrib[0].bias += 3.0
    wrapped = model(speed, pos, 4, **kw)
    assert not torch.allclose(wrapped[0], raw[0])
    plain = pvlstm_torch.PVLSTM(16, box_dim=box_dim).double()
    plain.load_state_dict(input_norm.fold(model.state_dict()))  # strict: exactly the public keys
    passed = input_norm.fold(plain.state_dict())  # a plain state passes through
    assert list(passed) == list(plain.state_dict()) and all(torch.equal(passed[k], v) for k, v in
                                                            plain.state_dict().items())
    folded = plain(speed, pos, 4, **kw)
    for a, b in zip(wrapped, folded):
        assert torch.allclose(a, b, rtol=0, atol=1e-12)
    assert float(wrapped[1].std()) > 1e-3
    # A constant coordinate is shifted, never divided by zero.
    const = input_norm.input_stats(torch.zeros(2, 3, box_dim), torch.ones(2, 4, box_dim))
    assert torch.equal(const["position"][1], torch.ones(box_dim, dtype=torch.float64))


def test_augment_scale_scales_speeds_and_sizes_together():
    import train as train_py
    torch.manual_seed(0)
    b = torch.randn(40, 20, 6, dtype=torch.float64)
    b[..., 3:] = b[..., 3:].abs() + 0.5
    # Scale 0 draws nothing: the random stream of a run without it (angles, shifts,
    # reflections) is kept.
    g, ref = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    train_py.augment(b, 8, math.pi, 2.0, g, True, 0.0)
    for shape in ((40,), (40, 2), (40,)):
        torch.rand(shape, generator=ref)
    assert torch.equal(g.get_state(), ref.get_state())
    # Scale S, drawn after the others (so the same rotations, shifts and reflections): one
    # factor in [1 - S, 1 + S] a track on its displacements from the pivot (the last
    # observed centre) and on its sizes; the height stays.
    plain = train_py.augment(b, 8, math.pi, 2.0, torch.Generator().manual_seed(3), True)
    out = train_py.augment(b, 8, math.pi, 2.0, torch.Generator().manual_seed(3), True, 0.2)
    factor = out[:, 0, 3] / b[:, 0, 3]
    assert torch.allclose(out[..., 3:], b[..., 3:] * factor[:, None, None], rtol=1e-12, atol=0)
    assert 0.8 <= float(factor.min()) and float(factor.max()) <= 1.2 and float(factor.std()) > 0.05
    pivot = plain[:, 7:8, [0, 2]]
    assert torch.allclose(out[:, 7:8, [0, 2]], pivot, atol=1e-12)
    assert torch.allclose(out[..., [0, 2]] - pivot, factor[:, None, None] * (plain[..., [0, 2]] - pivot), atol=1e-12)
    assert torch.equal(out[..., 1], b[..., 1])


def test_results_report_loso_means_and_refuses_a_disagreeing_evaluation(tmp_path):
    import results_report
    d = str(tmp_path)
    lines = []
    figures = {"constant-velocity": (0.5, 1.0, 0.4, 0.2), "zero-velocity": (2.0, 4.0, 0.1, 0.05),
               "loso-last_observed": (0.4, 1.1, 0.3, 0.1)}
    for n, scene in enumerate(results_report.LOSO_SCENES):
        test = os.path.join(d, f"ethucy_loso_{scene}_test_8_12.csv")
        for model, (ade, fde, aiou, fiou) in figures.items():
            res = {"ade": ade + n, "fde": fde + n, "aiou": aiou, "fiou": fiou, "count": 10 + n, "input": test}
            if model.startswith("loso-"):
                w = os.path.join(d, f"{scene}.safetensors")
                training = {"seed": 1, "input_frame": "last_observed", "augment": False, "test": test,
                            "test_metrics": {f"test_{k}": v for k, v in res.items() if k in ("ade", "fde", "aiou", "fiou")}}
                safetensors_io.save_file({"x": np.zeros(1, np.float32)}, w,
                                         {"hidden_size": "8", "training": json.dumps(training)})
                res["model"] = w
            js = os.path.join(d, f"{scene}_{model}.json")
            with open(js, "w") as f:
                json.dump(res, f)
            lines.append(f"loso_{scene}\t{model}\tok\t{js}\tbboxpred evaluate {scene}")
    manifest = os.path.join(d, "manifest.tsv")
    with open(manifest, "w") as f:
        f.write("\n".join(lines) + "\n")
    md = os.path.join(d, "results.md")
    with open(md, "w") as f:
        f.write("# Results\n\nintro\n\n## Other set\n\nkept\n")
    args = ["--manifest", manifest, "--md", md, "--splice-loso", "--shipped-ethucy", os.path.join(d, "none")]
    assert results_report.main(args) == 0
    text = open(md).read()
    # Means over the four folds: ADE 0.4 + 1.5 (the fold offsets 0..3), CV 0.5 + 1.5.
    assert "| Constant velocity | 2.0000 | 2.5000 | 0.4000 | 0.2000 | — | — |" in text, text
    assert "| 1.9000 | 2.6000 | 0.3000 | 0.1000 | -5.0 % | +4.0 % |" in text, text
    assert "Chosen by the mean over the 4 folds" in text and "on the mean ADE but not FDE" in text, text
    assert text.index("<!-- loso:end -->") < text.index("## Other set") and "kept" in text
    assert results_report.main(args) == 0 and open(md).read().count("<!-- loso:begin -->") == 1
    # A bboxpred figure that is not train.py's (the binary ignored input_frame) is refused.
    with open(os.path.join(d, "eth_loso-last_observed.json")) as f:
        res = json.load(f)
    res["ade"] += 0.01
    with open(os.path.join(d, "eth_loso-last_observed.json"), "w") as f:
        json.dump(res, f)
    _report_refuses(args, "input_frame")  # a disagreeing bboxpred evaluation
    # A manifest without any fold is refused by name, not by a division by zero.
    with open(manifest, "w") as f:
        f.write(f"jaad_16x16\tconstant-velocity\tok\t{js}\tbboxpred evaluate\n")
    _report_refuses(args, "the manifest has no loso_<scene> set")


def test_results_report_tells_the_loso_recipes_apart():
    # The fold models' training metadata names their recipe: C and E differ only in
    # --early-stop, A and D only in --augment; a file of none of them has no recipe.
    import results_report
    base = {"augment_reflect": True, "seed": 1}
    cases = {"absolute": {"augment": False, "early_stop": 4},
             "absolute_aug": {"augment": True, "early_stop": 4},
             "last_observed": {"input_frame": "last_observed", "augment": False, "early_stop": 4},
             "last_observed_aug": {"input_frame": "last_observed", "augment": True, "early_stop": 4},
             "last_observed_aug_patient": {"input_frame": "last_observed", "augment": True, "early_stop": 15}}
    for want, t in cases.items():
        assert results_report.loso_recipe_of({**base, **t}) == want, (want, t)
    assert results_report.loso_recipe_of({"input_frame": "last_observed", "augment": True, "early_stop": 7}) is None
    assert set(cases) == set(results_report.LOSO_RECIPES)
    assert results_report.loso_model("loso-last_observed_aug_patient-h512") == ("last_observed_aug_patient", 512)
    assert results_report.loso_model("loso-absolute_aug") == ("absolute_aug", None)


def _synth(out_dir: str, seed: int, *extra: str) -> subprocess.CompletedProcess:
    return run_tool("tools/synth_jta.py", "--out-dir", out_dir, "--observe", "15", "--predict", "15",
                    "--stride", "15", "--seed", str(seed), "--scenes", "2", "1", "1",
                    "--peds-per-scene", "6", "--sequence-seconds", "20", *extra)


def test_synth_jta_is_seeded_and_plausible(tmp_path):
    import box_csv
    d = str(tmp_path)
    for sub, seed in (("a", 5), ("b", 5), ("c", 6)):
        r = _synth(os.path.join(d, sub), seed, "--sit-prob", "0.8", "--stop-rate", "0.3")
        assert r.returncode == 0, r.stderr
    name = "synth_jta_train_15_15_15.csv"
    read = [open(os.path.join(d, sub, name), "rb").read() for sub in "abc"]
    assert read[0] == read[1] and read[0] != read[2]
    c = box_csv.read_columns(os.path.join(d, "a", name), ["bounding_box", "future_bounding_box", "future_attribute"])
    boxes = np.concatenate([np.array(c["bounding_box"]), np.array(c["future_bounding_box"])], axis=1)
    assert boxes.shape[1:] == (30, 6) and np.isfinite(boxes).all()
    h = boxes[..., 4]
    assert 0.8 < h.min() and h.max() < 2.4, (h.min(), h.max())
    assert np.std(boxes[..., 3]) > 0.01  # widths follow the gait, not a constant
    speed = np.linalg.norm(np.diff(boxes[:, 15:, [0, 2]], axis=1), axis=-1) * 30.0
    attrs = np.array(c["future_attribute"])[:, 1:]
    assert set(np.unique(attrs)) == {"standing", "moving", "sitting_lying_down"}, np.unique(attrs)
    walking = np.median(speed[attrs == "moving"])
    assert 0.8 < walking < 1.8, walking
    assert np.median(speed[attrs != "moving"]) < 0.3


@pytest.mark.parametrize("bad", [["--fps", "0"], ["--walk-speed", "1.6", "1.0"], ["--sit-prob", "1.5"],
                                 ["--far", "inf"]])
def test_synth_jta_refuses_out_of_range_options(tmp_path, bad):
    r = _synth(str(tmp_path), 1, *bad)
    assert r.returncode == 2 and f"out of range: {bad[0]}" in r.stderr, r.stderr


def test_train_resume_is_the_uninterrupted_run(tmp_path, synth_small):
    d = str(tmp_path)
    # Patience 0 and a short early stop, so that the scheduler state, the best-state
    # bookkeeping and the early stop all carry across the interruption.
    common = ["tools/train.py", "--train", synth_small["train"], "--val", synth_small["val"], "--observe", "4",
              "--predict", "3", "--fps", "30",
 "--attribute", "--hidden-size", "8", "--augment", "--selftest-count", "2",
              "--lr", "0.02", "--lr-patience", "0", "--lr-factor", "0.5", "--early-stop", "4"]
    whole, split = os.path.join(d, "whole.safetensors"), os.path.join(d, "split.safetensors")
    r = run_tool(*common, "--max-epochs", "40", "--out", whole, "--run-dir", os.path.join(d, "w"))
    assert r.returncode == 0, r.stderr
    run_dir = ["--run-dir", os.path.join(d, "s")]
    r = run_tool(*common, "--max-epochs", "3", "--out", split, *run_dir)
    assert r.returncode == 0, r.stderr
    r = run_tool(*common, "--max-epochs", "40", "--out", split, *run_dir)
    assert r.returncode != 0 and "add --resume" in r.stderr, r.stderr  # a fresh start would lose it
    r = run_tool(*common, "--max-epochs", "40", "--resume", "--out", split, *run_dir)
    assert r.returncode == 0, r.stderr

    a, meta_a = safetensors_io.load_file(whole)
    b, meta_b = safetensors_io.load_file(split)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert meta_a["selftest"] == meta_b["selftest"]
    ta, tb = json.loads(meta_a["training"]), json.loads(meta_b["training"])
    assert ta["stop_reason"] == "early_stop" and len(tb["resumed_by"]) == 1 and "--resume" in tb["resumed_by"][0]
    timing = {"command", "resumed_by", "train_minutes", "mean_epoch_seconds", "max_epochs"}
    assert {k: v for k, v in ta.items() if k not in timing} == {k: v for k, v in tb.items() if k not in timing}
    assert run_tool("tools/check_selftest.py", split).returncode == 0

    def epochs(run: str) -> list[dict]:
        with open(os.path.join(d, run, "log.jsonl")) as f:
            recs = [json.loads(line) for line in f]
        return [{k: v for k, v in x.items() if k != "seconds"} for x in recs if "epoch" in x]
    ea = epochs("w")
    assert ea == epochs("s") and ea[-1]["epoch"] > 3
    assert len({x["lr"] for x in ea}) > 1, "no plateau reduction: the scheduler state is not exercised"
    with open(os.path.join(d, "s", "log.jsonl")) as f:
        events = [json.loads(line).get("event", "epoch") for line in f]
    assert events == ["start", "epoch", "epoch", "epoch", "done", "resume"] + ["epoch"] * (len(ea) - 3) + ["done"]
    import weights_card
    with open(os.path.join(d, "s", "log.jsonl")) as f:
        runs = weights_card.invocations([json.loads(line) for line in f])
    assert [eps for eps, _, _ in runs] == [[1, 2, 3], list(range(4, len(ea) + 1))]
    assert all(isinstance(g, float) for _, g, _ in runs)
    assert [reason for _, _, reason in runs] == ["max_epochs", "early_stop"], runs
    # A resume stopped before its first epoch is listed, with no epochs; one without a
    # done record was interrupted.
    killed = [{"event": "start"}, {"epoch": 1}, {"event": "resume", "blas_gflops": 3.7},
              {"event": "resume"}, {"epoch": 2}, {"event": "done", "stop_reason": "time_budget"}]
    assert weights_card.invocations(killed) == [([1], None, None), ([], 3.7, None), ([2], None, "time_budget")]

    r = run_tool(*common, "--max-epochs", "40", "--resume", "--out", split, *run_dir)
    assert r.returncode != 0 and "stopped early" in r.stderr, r.stderr
    r = run_tool(*common, "--max-epochs", "40", "--lr", "0.01", "--resume", "--out", split, *run_dir)
    assert r.returncode != 0 and "--lr 0.02 -> 0.01" in r.stderr, r.stderr
    r = run_tool(*common, "--max-epochs", "5", "--resume", "--out", split, "--run-dir", os.path.join(d, "none"))
    assert r.returncode != 0 and "no checkpoint" in r.stderr and "Traceback" not in r.stderr, r.stderr
    ckpt = os.path.join(d, "s", "checkpoint.pt")
    with open(ckpt, "r+b") as f:
        f.truncate(1000)
    r = run_tool(*common, "--max-epochs", "40", "--resume", "--out", split, *run_dir)
    assert r.returncode != 0 and "not a train.py checkpoint" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.fixture(scope="module")
def synth_rows(tmp_path_factory) -> list[list[str]]:
    """The cells of a tiny synth_jta.py training CSV (seed 4), its header first."""
    d = str(tmp_path_factory.mktemp("synth_rows"))
    r = run_tool("tools/synth_jta.py", "--out-dir", d, "--observe", "4", "--predict", "3", "--stride", "5",
                 "--seed", "4", "--scenes", "1", "1", "1", "--peds-per-scene", "2", "--sequence-seconds", "4")
    assert r.returncode == 0, r.stderr
    with open(os.path.join(d, "synth_jta_train_4_3_5.csv"), newline="") as f:
        return list(csv.reader(f))


_BOX, _FUT = "[1.0, 0.5, 9.0, 0.6, 1.8, 0.5]", "future_bounding_box"
# (line, column, new value, message); no line: the header alone, or without that column.
_BAD_ROWS = [
    (3, _FUT, f"[{_BOX}, {_BOX}]", "bad.csv:3: column future_bounding_box is of shape (2, 6)"),
    (4, _FUT, f"[{_BOX}, {_BOX}, [1.0, 2.0]]", "bad.csv:4: column future_bounding_box is not a numeric table"),
    (2, _FUT, f"[{_BOX}, {_BOX}, [NaN, 0.5, 9.0, 0.6, 1.8, 0.5]]", "bad.csv:2: non-finite value"),
    (5, _FUT, f"[{_BOX}, {_BOX}, [nan, 0.5, 9.0, 0.6, 1.8, 0.5]]", "bad.csv:5: non-finite value"),
    (3, _FUT, f"[{_BOX}, {_BOX}, [1.0, 0.5, 'a', 0.6, 1.8, 0.5]]",
     "bad.csv:3: column future_bounding_box is not a numeric table"),
    (2, _FUT, "[[1.0, 2.0", "bad.csv:2: column future_bounding_box: cannot parse"),
    (3, "future_label", "[[0, 1, 0], [0, 1, 0], [0, 2, 0]]",
     "bad.csv:3: column future_label holds values outside [0, 1]"),
    (None, None, None, "bad.csv: no samples"),
    (None, _FUT, None, "missing columns ['future_bounding_box']"),
]


@pytest.mark.parametrize("line, column, value, message", _BAD_ROWS,
                         ids=["shape", "ragged", "NaN", "nan", "text", "unparsable", "label", "no-rows", "no-column"])
def test_train_names_the_bad_row(tmp_path, synth_rows, line, column, value, message):
    rows = [list(r) for r in synth_rows]
    if line:
        rows[line - 1][rows[0].index(column)] = value
    else:
        rows = [[c for c in r if c != column] for r in rows] if column else rows[:1]
    path = str(tmp_path / "bad.csv")
    with open(path, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    out = tmp_path / "x.safetensors"
    r = run_tool("tools/train.py", "--train", path, "--val", path, "--observe", "4", "--predict", "3", "--fps", "30",
                 "--attribute", "--hidden-size", "4", "--out", out, "--run-dir", tmp_path / "run")
    assert r.returncode != 0 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists() and not (tmp_path / "run").exists()


# --- the 2D task ----------------------------------------------------------

def test_2d_forward_matches_numpy_loop():
    """Hardtanh, velocity feedback, crossing head and image clamp against the hand loop,
    on tracks and weights where each of them changes the result."""
    state = random_state_2d(11, 3, speed_gain=25.0)
    w = {k: v.double().numpy() for k, v in state.items()}
    model = pvlstm_torch.model_from_tensors(state, torch.float64, crossing=True)
    assert model.box_dim == 4
    obs = export_weights.synthetic_tracks_2d(5, 6, seed=2, speed_scale=4.0)
    for decoder in pvlstm_torch.DECODERS:
        for limit in (2.0, 100.0):
            for clamp in (True, False):
                boxes, probs = pvlstm_torch.predict_2d(model, obs, 7, decoder, clamp, limit)
                ref, ref_probs, vels = np_predict_2d(w, obs, 7, decoder, limit, clamp)
                assert np.max(np.abs(boxes.numpy() - ref)) < 1e-9, (decoder, limit, clamp)
                assert np.max(np.abs(probs.numpy() - ref_probs)) < 1e-12
                assert np.allclose(probs.numpy().sum(-1), 1.0)
        # Each ingredient matters here, so that a test without it would fail.
        _, _, vels = np_predict_2d(w, obs, 7, decoder, 2.0, True)
        assert (np.abs(vels) == 2.0).any() and (np.abs(vels) < 2.0).any()
        sat, _ = pvlstm_torch.predict_2d(model, obs, 7, decoder, True, 2.0)
        free, _ = pvlstm_torch.predict_2d(model, obs, 7, decoder, True, 100.0)
        assert np.max(np.abs(sat.numpy() - free.numpy())) > 1.0
    fb, _ = pvlstm_torch.predict_2d(model, obs, 7, "feedback", True, 2.0)
    lv, _ = pvlstm_torch.predict_2d(model, obs, 7, "last_velocity", True, 2.0)
    assert np.max(np.abs(fb.numpy() - lv.numpy())) > 1e-3
    clamped, _ = pvlstm_torch.predict_2d(model, obs, 7, "feedback", True, 100.0)
    raw, _ = pvlstm_torch.predict_2d(model, obs, 7, "feedback", False, 100.0)
    c, r = clamped.numpy(), raw.numpy()
    assert ((r[..., 0] > 1920) | (r[..., 0] < 0) | (r[..., 1] > 1080) | (r[..., 1] < 0)).any()
    assert c[..., 0].min() >= 0 and c[..., 0].max() <= 1920 and c[..., 1].min() >= 0 and c[..., 1].max() <= 1080
    assert np.array_equal(c[..., 2:], r[..., 2:])  # sizes never clamped
    # A smaller image clamps harder; the sum runs unclamped (a clamped step does not
    # hold the next one back).
    small, _ = pvlstm_torch.predict_2d(model, obs, 7, "feedback", True, 100.0, (640.0, 480.0))
    assert small.numpy()[..., 0].max() <= 640 and np.array_equal(
        small.numpy()[..., 0], np.clip(r[..., 0], 0, 640))
    # The intention: the last step's argmax, a tie giving 0.
    p = torch.tensor([[[0.9, 0.1], [0.2, 0.8]], [[0.1, 0.9], [0.5, 0.5]], [[0.5, 0.5], [0.7, 0.3]]])
    assert pvlstm_torch.intention(p).tolist() == [1, 0, 0]
    with pytest.raises(ValueError, match="absolute only"):  # a 2D model, input_frame last_observed
        pvlstm_torch.predict_boxes(model, obs, 3, "feedback", input_frame="last_observed", crossing=True,
                                   hardtanh_limit=100.0)


def test_export_2d_metadata_and_selftest(tmp_path):
    state = random_state_2d(9, 4, speed_gain=25.0)
    path = str(tmp_path / "m.safetensors")
    meta = export_weights.export(state, path, "2D_bounding_box-intention", 6, 5, hardtanh_limit=2.5,
                                 image_size="1280x720", selftest_count=5, seed=3, selftest_speed=3.0)
    _, stored = safetensors_io.load_file(path)
    assert stored == meta
    assert (meta["task"], meta["box_dim"], meta["decoder"], meta["clamp"]) == (
        "2D_bounding_box-intention", "4", "feedback", "reference"), meta
    assert (meta["hardtanh_limit"], meta["image_size"], meta["hidden_size"]) == ("2.5", "1280x720", "9")
    assert "input_frame" not in meta
    test = json.loads(meta["selftest"])
    assert set(test) == {"observed", "predicted", "crossing", "f32_error", "f32_crossing_error"}, set(test)
    obs = np.array(test["observed"])
    assert obs.shape == (5, 6, 4) and np.array_equal(obs, np.round(obs * 4096) / 4096)
    # The edge tracks end inside the 1280 x 720 frame, within 3 px of an edge.
    last = obs[:, -1]
    assert 1277 <= last[-1, 0] < 1280 and 0 < last[-2, 0] <= 3 and 717 <= last[-3, 1] < 720, last
    w = {k: v.double().numpy() for k, v in state.items()}
    boxes, probs, _ = np_predict_2d(w, obs, 5, "feedback", 2.5, True, (1280.0, 720.0))
    assert np.max(np.abs(boxes - np.array(test["predicted"]))) < 1e-9
    assert np.max(np.abs(probs - np.array(test["crossing"]))) < 1e-12
    assert np.array(test["crossing"]).shape == (5, 5, 2)
    assert 0 < test["f32_error"] < 1e-2 and 0 < test["f32_crossing_error"] < 1e-5, test
    # check_selftest recomputes it with the file's limit and image size, and catches
    # a tampered crossing probability.
    import check_selftest  # noqa: E402
    r = check_selftest.check(path)
    assert r["f64_boxes"] < 1e-9 and r["f64_crossing"] < 1e-12 and r["f32_crossing"] > 0, r
    tensors, stored = safetensors_io.load_file(path)
    test["crossing"][2][1][0] += 1e-7
    safetensors_io.save_file(tensors, path, {**stored, "selftest": json.dumps(test)})
    assert check_selftest.check(path)["f64_crossing"] > 9e-8
    safetensors_io.save_file(tensors, path, {**stored, "hardtanh_limit": "3"})
    assert check_selftest.check(path)["f64_boxes"] > 1e-6  # the limit changes the prediction
    # The defaults: hardtanh 100, 1920x1080, and the decoder override.
    meta = export_weights.export(state, path, "2D_bounding_box-intention", 6, 5, decoder="last_velocity")
    assert (meta["hardtanh_limit"], meta["image_size"], meta["decoder"]) == ("100", "1920x1080", "last_velocity")
    before = open(path, "rb").read()
    for kwargs, words in (({"hardtanh_limit": 0}, "> 0"), ({"hardtanh_limit": "x"}, "a number"),
                          ({"image_size": "1920"}, "WxH"), ({"image_size": "0x5"}, "positive"),
                          ({"input_frame": "last_observed"}, "absolute only")):
        with pytest.raises(export_weights.ExportError, match=re.escape(words)):
            export_weights.export(state, path, "2D_bounding_box-intention", 6, 5, **kwargs)
    with pytest.raises(export_weights.ExportError, match="2D task only"):  # a 3D export with --hardtanh-limit
        export_weights.export(random_state(7, 0), path, "3D_bounding_box", 4, 4, hardtanh_limit=50)
    assert open(path, "rb").read() == before, "a refused export changed the existing file"
    # The crossing head is required by the 2D task.
    broken = {k: v for k, v in state.items() if not k.startswith("fc_crossing.")}
    with pytest.raises(export_weights.ExportError) as e:
        export_weights.export(broken, path, "2D_bounding_box-intention", 6, 5)
    assert "fc_crossing.0." in str(e.value) and "missing" in str(e.value), e.value


_NETMOD = """
import pvlstm_torch


class PublicNet(pvlstm_torch.PVLSTM):
    # A user's own class: only importable from the directory this file is in.
    pass
"""


def test_export_checkpoint_forms_dataparallel_and_pickled_modules(tmp_path, monkeypatch, capsys,
                                                                  expect_export_error):
    torch.manual_seed(5)
    d = str(tmp_path)
    with open(os.path.join(d, "netmod.py"), "w") as f:
        f.write(_NETMOD)
    with monkeypatch.context() as m:
        m.syspath_prepend(d)
        import netmod  # noqa: E402
        net = netmod.PublicNet(6, box_dim=4)
    plain = {k: v.clone() for k, v in net.state_dict().items()}
    # DataParallel: every key under 'module.'; stripped with a note, in-process.
    dp = os.path.join(d, "dp.pkl")
    torch.save(torch.nn.DataParallel(net).state_dict(), dp)
    capsys.readouterr()
    loaded, _ = export_weights._load_input(dp)
    err = capsys.readouterr().err
    assert "module." in err and "DataParallel" in err, err
    assert set(loaded) == set(plain) and all(torch.equal(loaded[k], plain[k]) for k in plain)
    # A prefix on some keys only, or another prefix, is named, not "not a PV-LSTM".
    message = expect_export_error({"model." + k: v for k, v in plain.items()}, "2D_bounding_box-intention")
    assert "'model.'" in message and "prefix" in message, message
    mixed = {("module." + k if k.startswith("fc_") else k): v for k, v in plain.items()}
    assert export_weights.strip_dataparallel(mixed) == (mixed, False)
    # Bytes that are no pickle at all are a damaged file, not a "pickled module".
    junk = os.path.join(d, "junk.pkl")
    with open(junk, "wb") as f:
        f.write(bytes(range(60, 200)))
    with pytest.raises(export_weights.ExportError) as e:
        export_weights._load_input(junk)
    assert "cannot read the checkpoint" in str(e.value) and "--trust-pickle" not in str(e.value), e.value
    os.remove(junk)
    # A whole pickled module (and a pickled DataParallel): refused by default with the
    # re-save recipe, loaded with --trust-pickle from the directory of its class.
    whole = os.path.join(d, "whole.pkl")
    torch.save(torch.nn.DataParallel(net), whole)
    out = os.path.join(d, "out.safetensors")
    r = run_tool("tools/export_weights.py", whole, "--observe", "5", "--predict", "3", "-o", out)
    assert r.returncode == 1 and "torch.save(net.state_dict()" in r.stderr and "--trust-pickle" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not os.path.exists(out) and sorted(os.listdir(d)) == ["dp.pkl", "netmod.py", "whole.pkl"]
    r = run_tool(os.path.join(TOOLS, "export_weights.py"), whole, "--trust-pickle", "--observe", "5", "--predict", "3",
                 "-o", out, cwd=d)
    assert r.returncode == 0, r.stderr
    assert "module." in r.stderr and "2D_bounding_box-intention" in r.stderr, r.stderr
    tensors, meta = safetensors_io.load_file(out)
    assert meta["task"] == "2D_bounding_box-intention" and meta["decoder"] == "feedback"
    assert set(tensors) == set(plain) and all(np.array_equal(tensors[k], plain[k].numpy()) for k in plain)
    # Without the class on the path: an ExportError naming the module (in-process).
    del sys.modules["netmod"]
    with pytest.raises(export_weights.ExportError) as e:
        export_weights._load_input(whole, trust_pickle=True)
    assert "netmod" in str(e.value) and "PYTHONPATH" in str(e.value), e.value


def _tiny_jaad(d: str) -> tuple[str, str]:
    """The training and validation CSVs (60 and 25 samples, observe 5 / predict 4) of the
    2D training tests, written into d."""
    tr, va = os.path.join(d, "jaad_train.csv"), os.path.join(d, "jaad_val.csv")
    _jaad_csv(tr, 60, 5, 4, 0)
    _jaad_csv(va, 25, 5, 4, 1)
    return tr, va


def _jaad_csv(path: str, n: int, observe: int, predict: int, seed: int) -> None:
    """A tiny CSV in the public JAAD dataset class's columns: pedestrians that walk
    faster than 3 px/frame cross from the middle of the future on."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["ID", "bounding_box", "future_bounding_box", "scenefolderpath", "filename", "crossing_obs",
                    "crossing_true", "label"])
        for i in range(n):
            x0, y0, vx, h = rng.uniform(100, 1800), rng.uniform(400, 700), rng.normal(0, 3), rng.uniform(80, 300)
            boxes = [[float(x0 + vx * k), float(y0 + 0.2 * k), float(0.4 * h), float(h)] for k in range(observe + predict)]
            cross = float(abs(vx) > 3)
            future = [0.0] * (predict // 2) + [cross] * (predict - predict // 2)
            w.writerow([float(i + 1), str(boxes[:observe]), str(boxes[observe:]), str(["scene/0001"] * observe),
                        str(["0001.png"] * observe), str([0.0] * observe), str(future), cross])


def test_train_2d_on_a_tiny_jaad_csv(tmp_path):
    pytest.importorskip("sklearn")  # the intention metrics of every 2D epoch
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    tr, va = _tiny_jaad(d)
    out, run = os.path.join(d, "jaad.safetensors"), os.path.join(d, "run")
    common = ["tools/train.py", "--task", "2D_bounding_box-intention", "--train", tr, "--val", va,
              "--observe", "5", "--predict", "4", "--hidden-size", "6", "--batch-size", "20", "--lr", "1e-3",
              "--lr-scheduler", "none", "--out", out, "--run-dir", run, "--selftest-count", "3"]
    # One epoch, then --resume to two: the same weights as two epochs in one go. The
    # first run is the command line; the others run in this process (faster).
    r = run_tool(*common, "--max-epochs", "1")
    assert r.returncode == 0, r.stderr
    once = os.path.join(d, "once.safetensors")
    assert train_py.run(train_py.parse_args(common[1:] + ["--max-epochs", "2", "--resume"])) == 0
    assert train_py.run(train_py.parse_args(
        [once if a == out else os.path.join(d, "run1") if a == run else a for a in common[1:]]
        + ["--max-epochs", "2"])) == 0

    resumed_t, once_t = safetensors_io.load_file(out)[0], safetensors_io.load_file(once)[0]
    assert all(np.array_equal(resumed_t[k], once_t[k]) for k in once_t), "resume changed the trajectory"
    log = [json.loads(line) for line in open(os.path.join(run, "log.jsonl"))]
    epochs = [e for e in log if "epoch" in e]
    assert [e["epoch"] for e in epochs] == [1, 2] and log[0]["task"] == "2D_bounding_box-intention"
    last = epochs[-1]
    for k in ("val_ade", "val_fde", "val_aiou", "val_fiou", "val_state_acc", "val_intent_acc",
              "val_state_recall", "val_state_precision", "train_crossing_loss", "val_crossing_loss"):
        assert k in last, k
    assert not any("attr" in k for k in last), last
    # The exported file: 2D metadata and a self-test that checks.
    tensors, meta = safetensors_io.load_file(out)
    assert (meta["task"], meta["box_dim"], meta["decoder"], meta["hardtanh_limit"], meta["image_size"]) == (
        "2D_bounding_box-intention", "4", "feedback", "100", "1920x1080"), meta
    import check_selftest  # noqa: E402
    assert check_selftest.check(out)["f64_boxes"] == 0.0
    # The validation figures of the best state, recomputed here (epoch 2 is the best
    # unless the loss rose: compare with the best epoch's record).
    best = next(e for e in epochs if e["epoch"] == log[-1]["best_epoch"])
    split = train_py.load_split_2d(va, 5, 4)
    w = {k: v.astype(np.float64) for k, v in tensors.items()}
    allb = split.boxes.double().numpy()
    boxes, probs, vels = np_predict_2d(w, allb[:, :5], 4, "feedback", 100.0, True)
    fut = allb[:, 5:]
    dist = np.linalg.norm(boxes[..., :2] - fut[..., :2], axis=-1)
    state = (probs[..., 1] > probs[..., 0]).astype(float)
    truth = split.labels.numpy()[..., 1]
    intent = split.intent.numpy()
    target = np.concatenate([fut[:, :1] - allb[:, 4:5], fut[:, 1:] - fut[:, :-1]], axis=1)
    # float32 training weights evaluated in float64 here: agreement to float32 rounding.
    assert abs(dist.mean() - best["val_ade"]) < 1e-3 * max(1, dist.mean()), (dist.mean(), best["val_ade"])
    assert abs(dist[:, -1].mean() - best["val_fde"]) < 1e-3 * max(1, dist[:, -1].mean())
    assert abs((state == truth).mean() - best["val_state_acc"]) < 1e-9
    assert abs((state[:, -1] == intent).mean() - best["val_intent_acc"]) < 1e-9
    assert abs(((vels - target) ** 2).mean() / 100 - best["val_speed_loss"]) < 1e-3 * best["val_speed_loss"]
    p = np.clip(probs, 1e-12, 1)
    onehot = split.labels.numpy()
    bce = -(onehot * np.log(p) + (1 - onehot) * np.log(np.clip(1 - probs, 1e-12, 1))).mean()
    assert abs(bce - best["val_crossing_loss"]) < 1e-4, (bce, best["val_crossing_loss"])
    # Resuming checks the 2D options too (in-process: the check run() makes).
    ckpt = train_py.load_checkpoint(os.path.join(run, "checkpoint.pt"))
    for extra, words in ((["--hardtanh-limit", "50"], "--hardtanh-limit 100.0 -> 50.0"),
                         (["--image-size", "1280x720"], "--image-size '1920x1080' -> '1280x720'"),
                         (["--decoder", "last_velocity"], "--decoder 'feedback' -> 'last_velocity'")):
        a = train_py.parse_args(common[1:] + ["--max-epochs", "3", "--resume"] + extra)
        with pytest.raises(SystemExit, match=re.escape(words)):
            train_py.check_resumable(ckpt, "checkpoint.pt", a, {k: getattr(a, k) for k in train_py.RECIPE},
                                     train_py.fingerprint(a))
    # Refusals: a 3D CSV row, a non-binary crossing value, 3D-only options.
    bad = os.path.join(d, "bad.csv")
    with open(va) as f:
        rows = f.read().splitlines()
    with open(bad, "w") as f:
        f.write("\n".join(rows[:2] + [rows[2].replace("[0.0, 0.0, 1.0, 1.0]", "[0.0, 0.0, 2.0, 1.0]")
                                      .replace("[0.0, 0.0, 0.0, 0.0]\",0.0", "[0.0, 0.0, 0.5, 0.0]\",0.0")]
                          + rows[3:]) + "\n")
    with pytest.raises(ValueError, match=re.escape(f"{bad}:3: column crossing_true")):  # 0.5 or 2
        train_py.load_split_2d(bad, 5, 4)
    with pytest.raises(ValueError) as e:  # a 5-step observation read as 4
        train_py.load_split_2d(va, 4, 4)
    assert f"{va}:2: column bounding_box" in str(e.value) and "(4, 4)" in str(e.value), e.value
    for extra in (["--augment"], ["--input-frame", "last_observed"], ["--attribute"]):  # 3D only
        with pytest.raises(SystemExit) as e:
            train_py.parse_args(common[1:] + extra)
        assert e.value.code == 2, extra

    a = train_py.parse_args(common[1:])
    assert (a.decoder, a.hardtanh_limit, a.image_wh, a.fps) == ("feedback", 100.0, (1920.0, 1080.0), 30.0)


def test_train_standardize_inputs_exports_what_it_validated(tmp_path):
    pytest.importorskip("sklearn")
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    tr, va = _tiny_jaad(d)
    out, run = os.path.join(d, "std.safetensors"), os.path.join(d, "run")
    args = ["--task", "2D_bounding_box-intention", "--train", tr, "--val", va, "--observe", "5", "--predict", "4",
            "--hidden-size", "6", "--batch-size", "20", "--out", out, "--run-dir", run, "--selftest-count", "2",
            "--max-epochs", "2", "--standardize-inputs"]
    assert train_py.run(train_py.parse_args(args)) == 0
    log = [json.loads(line) for line in open(os.path.join(run, "log.jsonl"))]
    best = next(e for e in log if e.get("epoch") == log[-1]["best_epoch"])
    assert log[-1]["standardize_inputs"]["position"]["std"][0] > 1.0, log[-1]["standardize_inputs"]
    # The exported plain weights give the validation figures of the standardized model.
    tensors, _ = safetensors_io.load_file(out)
    assert not any(".inner." in k or k.endswith((".shift", ".scale")) for k in tensors), sorted(tensors)
    split = train_py.load_split_2d(va, 5, 4)
    allb = split.boxes.double().numpy()
    boxes, probs, _ = np_predict_2d({k: v.astype(np.float64) for k, v in tensors.items()}, allb[:, :5], 4,
                                    "feedback", 100.0, True)
    ade = np.linalg.norm(boxes[..., :2] - allb[:, 5:, :2], axis=-1).mean()
    assert abs(ade - best["val_ade"]) < 1e-3 * max(1, ade), (ade, best["val_ade"])
    onehot = split.labels.numpy()
    bce = -(onehot * np.log(np.clip(probs, 1e-12, 1)) + (1 - onehot) * np.log(np.clip(1 - probs, 1e-12, 1))).mean()
    assert abs(bce - best["val_crossing_loss"]) < 1e-4, (bce, best["val_crossing_loss"])
    # best.pt is the public module's state_dict too (what export_weights.py converts).
    plain = pvlstm_torch.PVLSTM(6, box_dim=4)
    plain.load_state_dict(torch.load(os.path.join(run, "best.pt")))  # strict
    assert all(np.array_equal(v.numpy(), tensors[k]) for k, v in plain.state_dict().items())
    # A resume without the option is another trajectory, and is refused.
    a = train_py.parse_args([x for x in args if x != "--standardize-inputs"] + ["--resume"])
    with pytest.raises(SystemExit, match=re.escape("--standardize-inputs True -> False")):
        train_py.check_resumable(train_py.load_checkpoint(os.path.join(run, "checkpoint.pt")), "checkpoint.pt", a,
                                 {k: getattr(a, k) for k in train_py.RECIPE}, train_py.fingerprint(a))


def _tiny_2d_trainer(d: str):
    """train(name, epochs, *options) -> (tensors, training metadata): a run of tools/train.py
    on _tiny_jaad's CSVs in d, its run directory d/name."""
    import train as train_py  # noqa: E402  (tools/train.py)
    tr, va = _tiny_jaad(d)

    def train(name, epochs, *extra):
        out = os.path.join(d, f"{name}.safetensors")
        assert train_py.run(train_py.parse_args(
            ["--task", "2D_bounding_box-intention", "--train", tr, "--val", va, "--observe", "5", "--predict", "4",
             "--hidden-size", "6", "--batch-size", "20", "--lr-scheduler", "none", "--out", out,
             "--run-dir", os.path.join(d, name), "--selftest-count", "2", "--max-epochs", str(epochs),
             "--early-stop", "9", *extra])) == 0
        tensors, meta = safetensors_io.load_file(out)
        return tensors, json.loads(meta["training"])
    return train, tr, va


def _resumes_bit_for_bit_and_matters(train, *options):
    """Two epochs with `options` in one run equal one epoch and a resume, and differ from
    two epochs without them: the runs' (tensors, training metadata), with and without."""
    once = train("once", 2, *options)
    train("twice", 1, *options)
    resumed = train("twice", 2, *options, "--resume")
    assert all(np.array_equal(once[0][k], resumed[0][k]) for k in once[0]), f"resume lost {options}"
    plain = train("plain", 2)
    assert any(not np.array_equal(once[0][k], plain[0][k]) for k in once[0]), f"{options} changed nothing"
    return once, plain


def test_train_weight_decay_is_adamw_and_resumes_bit_for_bit(tmp_path, capsys):
    pytest.importorskip("sklearn")
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    train, tr, va = _tiny_2d_trainer(d)
    (_, t_once), (_, t_plain) = _resumes_bit_for_bit_and_matters(train, "--weight-decay", "0.5")
    assert t_once["weight_decay"] == 0.5 and "weight_decay" not in t_plain
    ckpt = torch.load(os.path.join(d, "once", "checkpoint.pt"), weights_only=False)
    assert [g["weight_decay"] for g in ckpt["optimizer"]["param_groups"]] == [0.5]
    # One step from zero gradients: AdamW only shrinks, w <- w (1 - lr wd).
    a = train_py.parse_args(["--train", tr, "--val", va, "--observe", "5", "--predict", "4", "--fps", "30",
                             "--out", "x.safetensors", "--weight-decay", "0.5", "--lr", "0.1"])
    trainer = train_py.Trainer(a)
    session = train_py.Session(a, trainer, train_py.RunPaths("log", "ckpt", "best"), {}, {}, "cmd")
    before = [p.detach().clone() for p in trainer.model.parameters()]
    for p in trainer.model.parameters():
        p.grad = torch.zeros_like(p)
    session.opt.step()
    assert all(torch.allclose(p, b * 0.95) for p, b in zip(trainer.model.parameters(), before))
    for bad, words in (("-1", "--weight-decay must be"), ("nan", "--weight-decay must be"),
                       ("inf", "--weight-decay must be"), ("1000", "--lr times --weight-decay must be below 1")):
        with pytest.raises(SystemExit):
            train_py.parse_args(["--train", tr, "--val", va, "--observe", "5", "--predict", "4", "--fps", "30",
                                 "--out", "x.safetensors", "--weight-decay", bad])
        assert words in capsys.readouterr().err, bad
    with pytest.raises(SystemExit, match=re.escape("--weight-decay 0.5 -> 0.25")):
        train("twice", 3, "--weight-decay", "0.25", "--resume")


def test_train_ema_averages_the_steps_and_resumes_bit_for_bit(tmp_path):
    pytest.importorskip("sklearn")
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    train, tr, va = _tiny_2d_trainer(d)
    _resumes_bit_for_bit_and_matters(train, "--ema-decay", "0.5")
    # One update: d * average + (1 - d) * weights, for every parameter.
    t = train_py.Trainer(train_py.parse_args(["--task", "2D_bounding_box-intention", "--train", tr, "--val", va,
                                              "--observe", "5", "--predict", "4", "--hidden-size", "3",
                                              "--out", "x.safetensors", "--ema-decay", "0.75"]))
    t.start_ema()
    before = {k: v.clone() for k, v in t.model.state_dict().items()}
    with torch.no_grad():
        for p in t.model.parameters():
            p.add_(1.0)
    t.update_ema()
    assert all(torch.allclose(t.ema[k], before[k] + 0.25, atol=1e-6) for k in before)
    with t.averaged():
        assert torch.equal(t.model.fc_speed.bias, t.ema["fc_speed.bias"])
    assert torch.allclose(t.model.fc_speed.bias, before["fc_speed.bias"] + 1.0)
    with pytest.raises(SystemExit):
        train_py.parse_args(["--train", tr, "--val", va, "--observe", "5", "--predict", "4", "--fps", "30",
                             "--out", "x.safetensors", "--ema-decay", "1"])


def test_train_ema_resume_refuses_a_checkpoint_without_the_average(tmp_path):
    pytest.importorskip("sklearn")
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    tr, va = os.path.join(d, "jaad_train.csv"), os.path.join(d, "jaad_val.csv")
    _jaad_csv(tr, 40, 5, 4, 0)
    _jaad_csv(va, 20, 5, 4, 1)
    run = os.path.join(d, "run")
    args = ["--task", "2D_bounding_box-intention", "--train", tr, "--val", va, "--observe", "5", "--predict", "4",
            "--hidden-size", "4", "--batch-size", "20", "--out", os.path.join(d, "ema.safetensors"),
            "--run-dir", run, "--selftest-count", "2", "--ema-decay", "0.5"]
    assert train_py.run(train_py.parse_args(args + ["--max-epochs", "1"])) == 0
    path = os.path.join(run, "checkpoint.pt")
    ckpt = torch.load(path, weights_only=False)
    # Without the average (lost, or a hand-edited file), or with one of another model, a
    # resume would validate and export the raw weights while the file says --ema-decay.
    for ema in (None, {k: v for k, v in ckpt["ema"].items() if k != "fc_speed.bias"}):
        torch.save({**ckpt, "ema": ema}, path)
        with pytest.raises(SystemExit, match=re.escape("holds no average of its model's weights")) as e:
            train_py.run(train_py.parse_args(args + ["--max-epochs", "2", "--resume"]))
        assert "--ema-decay 0.5" in str(e.value), e.value
    log = [json.loads(line) for line in open(os.path.join(run, "log.jsonl"))]
    assert [e.get("event") for e in log if "event" in e] == ["start", "done"], "a refused resume wrote its log"


def test_train_refuses_box_values_beyond_float32(tmp_path):
    import train as train_py  # noqa: E402  (tools/train.py)
    d = str(tmp_path)
    tr, va = os.path.join(d, "jaad_train.csv"), os.path.join(d, "jaad_val.csv")
    _jaad_csv(tr, 40, 5, 4, 0)
    _jaad_csv(va, 20, 5, 4, 1)
    # Finite as float64 (the CSV check passes it), inf as the float32 that training uses:
    # the crossing BCE then ended in a RuntimeError traceback.
    with open(tr) as f:
        rows = f.read().splitlines()
    rows[3] = re.sub(r"\[\[[0-9.]+,", "[[1e39,", rows[3], count=1)
    with open(tr, "w") as f:
        f.write("\n".join(rows) + "\n")
    with pytest.raises(ValueError, match=re.escape(f"{tr}:4: column bounding_box holds a value beyond float32")):
        train_py.load_split_2d(tr, 5, 4)
    r = run_tool("tools/train.py", "--task", "2D_bounding_box-intention", "--train", tr, "--val", va,
                 "--observe", "5", "--predict", "4", "--hidden-size", "4", "--batch-size", "20",
                 "--max-epochs", "1", "--out", os.path.join(d, "x.safetensors"), "--run-dir", os.path.join(d, "run"))
    assert r.returncode != 0 and "Traceback" not in r.stderr and f"{tr}:4:" in r.stderr, r.stderr
    three_d = os.path.join(d, "ethucy.csv")
    box = [0.0, 0.0, 1.0, 0.5, 1.7, 0.5]
    with open(three_d, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["bounding_box", "future_bounding_box"])
        w.writerow([str([box] * 3), str([box] * 2)])
        w.writerow([str([box] * 3), str([box, [-1e39, *box[1:]]])])
    with pytest.raises(ValueError, match=re.escape(f"{three_d}:3: column future_bounding_box holds a value")):
        train_py.load_split(three_d, 3, 2, None)


def test_best_threshold_maximises_balanced_accuracy_between_samples():
    skm = pytest.importorskip("sklearn.metrics")
    import train as train_py
    rng = np.random.default_rng(4)
    y = (rng.random(300) < 0.12).astype(int)
    p = np.clip(0.3 + 0.1 * y + rng.normal(0, 0.08, 300), 0, 1)  # P(crossing) mostly below 0.5
    t = train_py.best_threshold(p, y)
    # No sample on the threshold, and no other cut has a higher balanced accuracy.
    assert not np.any(p == t)
    got = skm.balanced_accuracy_score(y, (p > t).astype(int))
    u = np.unique(p)
    brute = max(skm.balanced_accuracy_score(y, (p > c).astype(int)) for c in (u[:-1] + u[1:]) / 2)
    assert abs(got - brute) < 1e-12 and got > 0.7, (got, brute)
    m = train_py.intent_metrics(p, y)
    assert m["intent_threshold"] == t and abs(m["intent_bacc"] - got) < 1e-12
    # At 0.5 (the argmax) by hand, and the AUC as the share of (crossing, not) pairs in order.
    pos, neg = p[y == 1], p[y == 0]
    at_05 = 0.5 * ((pos > 0.5).mean() + (neg <= 0.5).mean())
    assert abs(m["intent_bacc_05"] - at_05) < 1e-12 and at_05 < got - 0.1, (m["intent_bacc_05"], at_05)
    assert abs(train_py.intent_metrics(p, y, 0.5)["intent_bacc"] - at_05) < 1e-12
    pairs = (pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean()
    assert abs(m["intent_auc"] - pairs) < 1e-12, (m["intent_auc"], pairs)
    # Equal balanced accuracies at 0.25 and 0.75, as far from 0.5: the higher F1 (0.8, not 2/3) wins.
    assert train_py.best_threshold(np.array([0.125, 0.375, 0.625, 0.875]), np.array([0, 1, 0, 1])) == 0.25
    # One class only: 0.5 (the argmax) and NaN AUC.
    assert train_py.best_threshold(p, np.zeros_like(y)) == 0.5
    assert math.isnan(train_py.intent_metrics(p, np.zeros_like(y))["intent_auc"])


def test_monitor_score_prefers_intention_epochs_that_beat_constant_velocity():
    import train as train_py
    cv = {"cv_ade": 10.0, "cv_fde": 20.0}
    score = lambda ade, fde, auc: train_py.monitor_score(  # noqa: E731
        {"ade": ade, "fde": fde, "intent_auc": auc, "loss": 7.0}, "intent_auc", cv)
    assert score(9.0, 19.0, 0.8) == -0.8 and score(9.0, 19.0, 0.9) < score(9.0, 19.0, 0.8)
    # Worse than constant velocity on ADE or FDE (or no AUC): the box error ratio, >= 1.
    assert score(11.0, 19.0, 0.99) == 1.1 and score(9.0, 30.0, 0.99) == 1.5 and score(9.0, 19.0, math.nan) == 0.95
    assert score(9.0, 19.0, 0.1) < score(10.5, 19.0, 0.99) < score(11.0, 19.0, 0.99)
    assert train_py.monitor_score({"ade": 99.0, "fde": 99.0, "intent_auc": 0.9, "loss": 7.0}, "loss", cv) == 7.0


def test_train_2d_crossing_pos_weight_and_threshold_metadata(tmp_path, monkeypatch, capsys):
    pytest.importorskip("sklearn")
    import train as train_py
    d = str(tmp_path)
    tr, va = _tiny_jaad(d)
    out, run = os.path.join(d, "jaad.safetensors"), os.path.join(d, "run")
    common = ["--task", "2D_bounding_box-intention", "--train", tr, "--val", va, "--observe", "5", "--predict", "4",
              "--hidden-size", "6", "--batch-size", "20", "--lr", "1e-3", "--lr-scheduler", "none", "--out", out,
              "--run-dir", run, "--selftest-count", "2", "--max-epochs", "2", "--crossing-pos-weight", "auto",
              "--monitor", "intent_auc"]
    # Training weighs the crossing steps by auto (not-crossing / crossing future steps of
    # the training set), validation does not.
    seen, losses = [], train_py.Trainer.losses

    def spy(self, boxes, crossing, pos_weight=1.0):
        seen.append((self.model.training, pos_weight))
        return losses(self, boxes, crossing, pos_weight)
    monkeypatch.setattr(train_py.Trainer, "losses", spy)
    assert train_py.run(train_py.parse_args(common)) == 0
    split = train_py.load_split_2d(tr, 5, 4)
    pos = float(split.labels[..., 1].sum())
    auto = (split.labels[..., 1].numel() - pos) / pos
    assert 1.5 < auto < 50, auto
    log = [json.loads(line) for line in open(os.path.join(run, "log.jsonl"))]
    assert abs(log[0]["crossing_pos_weight"] - auto) < 1e-12
    assert {w for training, w in seen if training} == {log[0]["crossing_pos_weight"]}
    assert {w for training, w in seen if not training} == {1.0}
    assert "val_cv_ade" in log[0] and "val_intent_auc" in log[1] and "val_intent_bacc" in log[1]
    # The exported threshold: the best epoch's, best_threshold on the best state's
    # validation P(crossing).
    tensors, meta = safetensors_io.load_file(out)
    t = json.loads(meta["training"])
    assert float(meta["crossing_threshold"]) == t["crossing_threshold"] and t["monitor"] == "val_intent_auc"
    best = next(e for e in log if e.get("epoch") == t["best_epoch"])
    assert t["crossing_threshold"] == best["val_intent_threshold"]
    trainer = train_py.Trainer(train_py.parse_args(common))
    trainer.model = pvlstm_torch.model_from_tensors(tensors, torch.float32, crossing=True)
    val = train_py.load_split_2d(va, 5, 4)
    assert trainer.evaluate(val)["intent_threshold"] == t["crossing_threshold"]
    # The weighted BCE: weight W on the crossing steps' terms, the mean over all elements.
    _, plain, _, probs = losses(trainer, split.boxes, split.labels)
    _, weighted, _, _ = losses(trainer, split.boxes, split.labels, 5.0)
    c = split.labels
    ref = -((1 + 4.0 * c[..., 1:2]) * (c * probs.log() + (1 - c) * (1 - probs).log())).mean()
    assert torch.allclose(weighted, ref) and not torch.allclose(weighted, plain), (weighted, ref, plain)
    # Refusals: a weight that is no finite number > 0, the option on a 3D run, a resume
    # with another weight.
    for extra, words in ((["--crossing-pos-weight", "0"], "finite number > 0"),
                         (["--crossing-pos-weight", "nan"], "finite number > 0"),
                         (["--task", "3D_bounding_box", "--fps", "2"], "are for the 2D task")):
        with pytest.raises(SystemExit) as e:
            train_py.parse_args(common + extra)
        assert e.value.code == 2 and words in capsys.readouterr().err, extra
    a = train_py.parse_args(common + ["--max-epochs", "3", "--resume", "--crossing-pos-weight", "2"])
    with pytest.raises(SystemExit, match=re.escape("--crossing-pos-weight 'auto' -> '2'")):
        train_py.check_resumable(train_py.load_checkpoint(os.path.join(run, "checkpoint.pt")), "checkpoint.pt", a,
                                 {k: getattr(a, k) for k in train_py.RECIPE}, train_py.fingerprint(a))


def test_train_2d_focal_bce_matches_numpy(tmp_path, capsys):
    import train as train_py
    tr, va = _tiny_jaad(str(tmp_path))
    common = ["--task", "2D_bounding_box-intention", "--train", tr, "--val", va, "--observe", "5", "--predict", "4",
              "--hidden-size", "6", "--out", "x.safetensors"]
    split = train_py.load_split_2d(tr, 5, 4)
    torch.manual_seed(0)
    plain = train_py.Trainer(train_py.parse_args(common))
    focal = train_py.Trainer(train_py.parse_args(common + ["--crossing-focal-gamma", "2"]))
    focal.model.load_state_dict(plain.model.state_dict())
    _, bce, _, probs = plain.losses(split.boxes, split.labels)
    for w in (1.0, 3.0):
        _, loss, _, _ = focal.losses(split.boxes, split.labels, w)
        # Per element: -w_c (1 - p_true)^2 (y log p + (1 - y) log(1 - p)), one mean.
        p, y = probs.detach().double().numpy(), split.labels.double().numpy()
        p_true = (p * y).sum(-1, keepdims=True)
        weight = 1.0 + (w - 1.0) * y[..., 1:2]
        ref = -(weight * (1 - p_true) ** 2 * (y * np.log(p) + (1 - y) * np.log(1 - p))).mean()
        assert abs(float(loss) - ref) < 1e-6 * abs(ref), (float(loss), ref)
        assert w != 1.0 or float(loss) < float(bce)
    # gamma < 1: (1 - p)^gamma has an infinite slope where P(true) rounds to 1.
    sharp = train_py.Trainer(train_py.parse_args(common + ["--crossing-focal-gamma", "0.5"]))
    sharp.model.load_state_dict(plain.model.state_dict())
    with torch.no_grad():
        sharp.model.fc_crossing[0].bias.copy_(torch.tensor([200.0, 0.0]))  # P(not crossing) = 1.0
    _, loss, _, _ = sharp.losses(split.boxes, split.labels)
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in sharp.model.parameters() if p.grad is not None)
    for bad in ("-1", "nan", "inf"):
        with pytest.raises(SystemExit):
            train_py.parse_args(common + ["--crossing-focal-gamma", bad])
        assert "--crossing-focal-gamma must be" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_py.parse_args(["--train", tr, "--val", va, "--observe", "5", "--predict", "4", "--fps", "30",
                             "--out", "x.safetensors", "--crossing-focal-gamma", "2"])
    assert "are for the 2D task" in capsys.readouterr().err


def test_hflip_2d_mirrors_half_the_windows():
    import train as train_py
    b = torch.rand(400, 6, 4, generator=torch.Generator().manual_seed(1)) * 1000
    out = train_py.hflip_2d(b, 1920.0, torch.Generator().manual_seed(0))
    flipped = (out[:, :, 0] != b[:, :, 0]).all(dim=1)
    assert torch.equal(out[flipped, :, 0], 1920.0 - b[flipped, :, 0]) and torch.equal(out[..., 1:], b[..., 1:])
    assert torch.equal(out[~flipped], b[~flipped]) and 150 < int(flipped.sum()) < 250



def _jaad_fixture(d: str, n: int = 250) -> tuple[str, dict[str, float]]:
    """A tiny JAAD val CSV and its majority-class figures, computed here from the CSV
    with the csv module (not with results_report's reader)."""
    val = os.path.join(d, "jaad_val_4_4_4.csv")

    _jaad_csv(val, n, 4, 4, seed=3)
    with open(val, newline="") as f:
        rows = list(csv.DictReader(f))
    steps = [v for r in rows for v in ast.literal_eval(r["crossing_true"])]
    labels = [float(r["label"]) for r in rows]
    full = rows[:n // 100 * 100]
    full_steps = [v for r in full for v in ast.literal_eval(r["crossing_true"])]
    return val, {"state": sum(v == 0 for v in steps) / len(steps), "intention": labels.count(0.0) / n,
                 "state_bm": sum(v == 0 for v in full_steps) / len(full_steps),
                 "intention_bm": [float(r["label"]) for r in full].count(0.0) / len(full),
                 "crossing": labels.count(1.0)}


def _jaad_weights(path: str, val: str, lr: float, scheduler: str, best: dict[str, float]) -> None:
    training = {"lr": lr, "lr_scheduler": scheduler, "val": val, "batch_size": 100, "epochs": 3, "best_epoch": 2,
                "monitor": "val_loss", "stop_reason": "max_epochs", "train": "jaad_train_4_4_4.csv",
                "best": {f"val_{k}": v for k, v in best.items()}}
    safetensors_io.save_file({"x": np.zeros(1, np.float32)}, path,
                             {"task": "2D_bounding_box-intention", "observe": "4", "predict": "4", "hidden_size": "8",
                              "hardtanh_limit": "100", "image_size": "1920x1080", "decoder": "feedback",
                              "training": json.dumps(training)})


def _jaad_manifest(d: str, val: str, fig: dict[str, float], models: dict[str, tuple], missing: str = "") -> str:
    """Fake bboxpred JSONs for both aggregations; models: name -> (ade, fde, aiou, fiou,
    weights or None). A PV-LSTM predicts no crossing (the majority figures)."""
    lines = []
    for key, agg in (("jaad_16x16", "pooled"), ("jaad_16x16_batch_mean", "batch-mean")):
        for model, (ade, fde, aiou, fiou, w) in models.items():
            res = {"ade": ade, "fde": fde, "aiou": aiou, "fiou": fiou, "count": 250, "input": val, "observe": 4,
                   "horizon": 4, "aggregation": agg, "model": w or model,
                   "per_step": {"displacement": [ade] * 4, "iou": [aiou] * 4}}
            if agg == "batch-mean":
                res.update(batch_size=100, dropped=50, count=200, ade=ade + 1)
            if w:
                suffix = "_bm" if agg == "batch-mean" else ""
                n_cross = fig["crossing"]
                res.update(state_accuracy=fig["state" + suffix], state_recall=0.0, state_precision=1.0,
                           intention_accuracy=fig["intention" + suffix], crossing_count=n_cross,
                           crossing_confusion={"states": [[900, 0], [100, 0]], "intention": [[1, 0], [1, 0]]})
                res["per_step"]["state_accuracy"] = [fig["state"]] * 4
            js = os.path.join(d, f"{key}_{model}.json")
            with open(js, "w") as f:
                json.dump(res, f)
            lines.append(f"{key}\t{model}\tok\t{js}\tbboxpred evaluate --input {val} {model}")
    if missing:
        lines.append(f"jaad_16x16\t{missing}\tmissing\t{os.path.join(d, 'absent.safetensors')}\t")
    manifest = os.path.join(d, "manifest.tsv")
    with open(manifest, "w") as f:
        f.write("\n".join(lines) + "\n")
    return manifest


def test_results_report_jaad_section_splices_and_names_the_majority_class(tmp_path):
    import results_report
    d = str(tmp_path)
    val, fig = _jaad_fixture(d)
    best = {"ade": 10.0, "fde": 20.0, "aiou": 0.7, "fiou": 0.5, "state_acc": fig["state"],
            "intent_acc": fig["intention"], "state_recall": 0.0, "state_precision": 1.0}
    w = os.path.join(d, "pvlstm_jaad_4x4.safetensors")
    _jaad_weights(w, val, 1e-5, "none", best)
    wb = os.path.join(d, "pvlstm_jaad_4x4_lr1e-3.safetensors")
    _jaad_weights(wb, val, 1e-3, "plateau", {**best, "ade": 9.0})
    models = {"zero-velocity": (30.0, 60.0, 0.4, 0.2, None), "constant-velocity": (12.0, 24.0, 0.75, 0.55, None),
              "pvlstm": (10.0, 20.0, 0.7, 0.5, w), "pvlstm-lr1e-3": (9.0, 20.0, 0.7, 0.5, wb)}
    manifest = _jaad_manifest(d, val, fig, models)
    md = os.path.join(d, "results.md")
    with open(md, "w") as f:
        f.write("# Results\n\nintro\n\n## Other set\n\nkept\n\n## The paper's numbers (not ours)\n\npaper\n")
    args = ["--manifest", manifest, "--md", md, "--splice-jaad", "--command", "scripts/results.sh --jaad-only"]
    assert results_report.main(args) == 0
    text = open(md).read()
    pct = lambda v: f"{100 * v:.1f} %"  # noqa: E731
    assert "| PV-LSTM, recipe: lr 1e-5, constant | pooled | 10.00 | 20.00 | 0.7000 | 0.5000 | " \
           f"{pct(fig['state'])} | 0.0 % | — (none predicted) | {pct(fig['intention'])} |" in text, text
    assert "| PV-LSTM, recipe: lr 1e-3, plateau | pooled | 9.00 |" in text, text
    assert "| PV-LSTM, recipe: lr 1e-5, constant | batch 100 (50 dropped) | 11.00 |" in text, text
    # The majority-class figures, pooled and over the two complete batches.
    assert f"(from the CSV's labels) | pooled | | | | | {pct(fig['state'])} | 0.0 % | — (none predicted) | " \
           f"{pct(fig['intention'])} |" in text, text
    assert f"| batch 100 (50 dropped) | | | | | {pct(fig['state_bm'])} | 0.0 % | — (none predicted) | " \
           f"{pct(fig['intention_bm'])} |" in text, text
    assert f"**{fig['crossing']} crossing" in text or f"({fig['crossing']} crossing" in text, text
    assert "beats constant velocity on ADE, FDE but not on AIOU, FIOU, pooled (the same with the per-batch " \
           "means)" in text, text
    assert "It beats Zero-Vel on all four box metrics" in text and "learned nothing" in text, text
    assert "Between the recipes: PV-LSTM, recipe: lr 1e-3, plateau beats PV-LSTM, recipe: lr 1e-5, constant " \
           "on ADE but not on FDE, AIOU, FIOU" in text, text
    assert "was not available here" in text and "arXiv 2010.10270" in text, text
    assert "generated by `scripts/results.sh --jaad-only`" in text, text
    assert os.path.isfile(os.path.join(d, "results_jaad_16x16_per_step.png"))
    # Spliced before the paper's section; the other sections kept; rerunning replaces it.
    assert text.index("## Other set") < text.index("<!-- jaad:begin -->") < text.index("<!-- jaad:end -->") \
        < text.index("## The paper's numbers"), text
    assert "kept" in text and "paper" in text
    assert results_report.main(args) == 0 and open(md).read().count("<!-- jaad:begin -->") == 1
    assert open(md).read().split("<!-- jaad:end -->")[1] == text.split("<!-- jaad:end -->")[1]
    # A whole report (scripts/results.sh without --jaad-only) puts the block before the paper's section.
    whole = os.path.join(d, "whole.md")
    assert results_report.main(["--manifest", manifest, "--md", whole]) == 0
    text_whole = open(whole).read()
    assert text_whole.index("<!-- jaad:end -->") < text_whole.index("## The paper's numbers"), text_whole
    assert "| PV-LSTM, recipe: lr 1e-3, plateau | pooled | 9.00 |" in text_whole

    # A missing PV-LSTM: a "not trained yet" row and no verdict.
    manifest = _jaad_manifest(d, val, fig, {k: v for k, v in models.items() if not k.startswith("pvlstm")},
                              missing="pvlstm")
    assert results_report.main(["--manifest", manifest, "--md", md, "--splice-jaad"]) == 0
    text = open(md).read()
    assert "| PV-LSTM (no weights file at `" in text and "not trained yet" in text, text
    assert "PV-LSTM is not trained yet for this set: no verdict." in text, text
    assert text.count("<!-- jaad:begin -->") == 1 and "kept" in text

    # bboxpred's figures must be train.py's validation of the same file.
    manifest = _jaad_manifest(d, val, fig, {**models, "pvlstm": (10.5, 20.0, 0.7, 0.5, w)})
    _report_refuses(["--manifest", manifest, "--md", md, "--splice-jaad"], "disagrees with train.py")

    # A row of another CSV (sample count) is refused.
    manifest = _jaad_manifest(d, val, fig, models)
    with open(os.path.join(d, "jaad_16x16_constant-velocity.json")) as f:
        res = json.load(f)
    res["count"] = 249
    with open(os.path.join(d, "jaad_16x16_constant-velocity.json"), "w") as f:
        json.dump(res, f)
    _report_refuses(["--manifest", manifest, "--md", md, "--splice-jaad"], "249 samples")


def _report_refuses(argv: list[str], needle: str) -> None:
    """results_report.main(argv) must refuse its input: exit with a message containing needle."""
    import results_report
    with pytest.raises(SystemExit) as e:
        results_report.main(argv)
    assert needle in str(e.value), e.value


def test_weights_card_2d_validation_figures_and_relocated_log(tmp_path, monkeypatch):
    import weights_card
    d = str(tmp_path)
    val, fig = _jaad_fixture(d)
    samples = os.path.join(d, "samples")
    os.makedirs(os.path.join(samples, "jaad"))
    os.rename(val, os.path.join(samples, "jaad", os.path.basename(val)))
    best = {"ade": 10.0, "fde": 20.0, "aiou": 0.7, "fiou": 0.5, "state_acc": fig["state"],
            "intent_acc": fig["intention"], "state_recall": 0.0, "state_precision": 1.0}
    w = os.path.join(d, "pvlstm_jaad_4x4.safetensors")
    shown_val = "$BBOXPRED_SAMPLES/jaad/" + os.path.basename(val)
    _jaad_weights(w, shown_val, 1e-5, "none", best)
    # The metadata's command names the relocated paths, the log the ones the run used.
    header, meta = safetensors_io.read_header(w)
    t = json.loads(meta["training"])
    t.update(command=f"train.py --val {shown_val} --run-dir $BBOXPRED_RUNS/jaad_4x4", resumed_by=[],
             train_samples=300, val_samples=250)
    meta["training"] = json.dumps(t)
    safetensors_io.save_file({"x": np.zeros(1, np.float32)}, w, meta)
    log = os.path.join(d, "log.jsonl")
    logged = f"train.py --val /elsewhere/{os.path.basename(val)} --run-dir /elsewhere/jaad_4x4"
    with open(log, "w") as f:
        f.write(json.dumps({"event": "start", "command": logged, "blas_gflops": 50.0}) + "\n")
        for e in (1, 2, 3):
            f.write(json.dumps({"epoch": e, "lr": 1e-5, "val_ade": 12.0 - e}) + "\n")
        f.write(json.dumps({"event": "done", "command": logged, "resumed_by": []}) + "\n")
    assert weights_card.same_command(t["command"], logged)
    assert not weights_card.same_command(t["command"], logged.replace("jaad_4x4", "other"))
    monkeypatch.setenv("BBOXPRED_SAMPLES", samples)
    text = "\n".join(weights_card.card(w, log, None))
    assert "of another" not in text and "1e-05 throughout" in text, text
    assert "hardtanh ±100 px per frame" in text and "image size 1920x1080" in text, text
    assert f"val `{shown_val}` (250 samples, {fig['crossing']} crossing)" in text, text
    assert "videos 0001-0242 train, 0243-0311 val" in text and "`--lr-scheduler none`" in text, text
    pct = lambda v: f"{100 * v:.1f} %"  # noqa: E731
    assert f"| PyTorch, `train.py` at the best epoch (2) | 10.00 | 20.00 | 0.7000 | 0.5000 | {pct(fig['state'])} " \
           f"| 0.0 % | — (none predicted) | {pct(fig['intention'])} |" in text, text
    assert f"(from the CSV's labels) | — | — | — | — | {pct(fig['state'])} | 0.0 % | — (none predicted) | " \
           f"{pct(fig['intention'])} |" in text, text
    assert "no crossing predicted (recall 0)" in text, text


def test_weights_card_evaluates_a_relocated_test_set_and_marks_previous_files(tmp_path, monkeypatch):
    import weights_card
    d = str(tmp_path)
    os.makedirs(os.path.join(d, "samples"))
    open(os.path.join(d, "samples", "t.csv"), "w").close()
    os.makedirs(os.path.join(d, "previous"))
    w = os.path.join(d, "previous", "old.safetensors")
    training = {"test": "$BBOXPRED_SAMPLES/t.csv", "train": "tr.csv", "epochs": 1, "best_epoch": 1,
                "attr_target": "future", "test_metrics": {"ade": 1.0, "fde": 2.0, "aiou": 0.5, "fiou": 0.2}}
    safetensors_io.save_file({"x": np.zeros(1, np.float32)}, w,
                             {"task": "3D_bounding_box", "observe": "4", "predict": "4", "hidden_size": "8",
                              "training": json.dumps(training)})
    monkeypatch.setenv("BBOXPRED_SAMPLES", os.path.join(d, "samples"))
    text = "\n".join(weights_card.card(w, None, os.path.join(d, "no-such-bboxpred")))
    # The test set is found under $BBOXPRED_SAMPLES; the missing binary is what stops it.
    assert "test data" not in text and "no-such-bboxpred" in text, text
    assert text.startswith("## `previous/old.safetensors`") and "not the model to use" in text, text


def test_weights_card_never_writes_over_what_it_reads(tmp_path, capsys):
    import weights_card
    d = str(tmp_path)
    w, log = os.path.join(d, "w.safetensors"), os.path.join(d, "log.jsonl")
    safetensors_io.save_file({"x": np.zeros(1, np.float32)}, w, {"task": "3D_bounding_box", "observe": "4",
                                                                  "predict": "4", "hidden_size": "8"})
    open(log, "w").write("{}\n")
    before = {f: open(f, "rb").read() for f in (w, log)}
    common = ["--no-evaluate", "--plots-dir", ""]
    for argv, says in (([w, "-o", w], "one of the files the cards are made from"),
                       ([w, "--log", f"{w}={log}", "-o", log], "one of the files the cards are made from"),
                       ([w, "-o", os.path.join(d, "no", "dir", "c.md")], "no directory"),
                       ([w, "--splice", "-o", os.path.join(d, "none.md")], "not a file"),
                       ([w, "--plots-dir", log, "-o", os.path.join(d, "c.md")], "is not a directory")):
        with pytest.raises(SystemExit) as e:
            weights_card.main(common + argv if "--plots-dir" not in argv else ["--no-evaluate"] + argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and says in err, (argv, e.value.code, err)

    assert {f: open(f, "rb").read() for f in (w, log)} == before
    assert sorted(os.listdir(d)) == ["log.jsonl", "w.safetensors"]


def _bench_doc(path: str, doc: dict) -> str:
    with open(path, "w") as f:
        json.dump(doc, f)
    return path


def _gbench_row(name: str, us_per_ped: float) -> dict:
    """A Google Benchmark row of bench_pvlstm with the counters bench_report reads, its
    GFLOP/s consistent with bench_torch's FLOP count (which the report checks)."""
    import bench_report
    import bench_torch
    m = bench_report.NAME.match(name)
    flops = bench_torch.Case(m["dtype"], int(m["hidden"]), bench_torch.SHAPES_BY_NAME[m["shape"]],
                             int(m["batch"])).flops_per_pedestrian()
    return {"name": f"{name}/real_time", "run_name": f"{name}/real_time", "run_type": "iteration", "repetitions": 1,
            "threads": 1, "us_per_ped": us_per_ped, "GFLOP/s": flops / us_per_ped * 1e-3, "pct_peak": 50.0,
            "peak_GFLOPs": 100.0}


def _timing_row(dtype: str, shape: str, batch: int, us_per_ped: float, error: float) -> dict:
    """A bench_torch.py run (or bench_onnxruntime.mjs) result row."""
    import bench_torch
    s = bench_torch.SHAPES_BY_NAME[shape]
    return {"name": f"pvlstm/{dtype}/H512/{shape}/batch:{batch}", "dtype": dtype, "hidden": 512, "shape": shape,
            "observe": s.observe, "horizon": s.horizon, "attribute": s.attribute, "batch": batch, "threads": 1,
            "median_s": us_per_ped * batch * 1e-6, "min_s": us_per_ped * batch * 1e-6, "samples": 3,
            "calls_per_sample": 1, "us_per_ped": us_per_ped, "gflops": 1.0, "max_abs_error": error,
            "crossing": s.crossing}


def _torch_doc(rows: list[dict], **extra: object) -> dict:
    return {"implementation": "pytorch", "torch_version": "1.13", "torch_config": "BLAS_INFO=open", "blas_loaded": "x",
            "openblas_core": None, "selftest_max_abs_error": {"f32/H512": 1e-6}, "env": {}, "threads": 1,
            "results": rows, **extra}


def _bench_report(argv: list[str]) -> None:
    """bench_report.main(argv), which must succeed."""
    import bench_report
    assert bench_report.main(argv) == 0


def test_save_figure_makes_its_directory(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from report_md import save_figure
    path = os.path.join(tmp_path, "new", "plots", "f.png")  # weights_card.py --plots-dir of a fresh clone
    fig = plt.figure()
    fig.add_subplot(111).plot([0, 1])
    save_figure(fig, path, 50)
    assert open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n" and os.listdir(os.path.dirname(path)) == ["f.png"]


def test_bench_report_int8_table_and_targets(tmp_path):
    d = str(tmp_path)
    cpp_rows = [_gbench_row(n, us) for n, us in (
        ("pvlstm/f32/H512/o4p4_attr/batch:1", 800.0), ("pvlstm/f32/H512/o4p4_attr/batch:64", 180.0),
        ("pvlstm/bf16/H512/o4p4_attr/batch:64", 90.0), ("pvlstm/i8/H512/o4p4_attr/batch:1", 250.0),
        ("pvlstm/i8/H512/o4p4_attr/batch:64", 30.0), ("pvlstm/i8/H512/o4p4_attr/ws2/batch:64", 20.0),
        # No float row of this shape, and no PyTorch or ONNX Runtime row: "–" cells.
        ("pvlstm/i8/H512/o15p60/batch:64", 50.0), ("pvlstm/i8/H512/o16p16_cross/batch:1", 400.0))]
    context = {"bboxpred_int8_products": "true", "bboxpred_int8_box_tolerance": "0.250000"}
    cpp = _bench_doc(os.path.join(d, "cpp.json"), {"context": context, "benchmarks": cpp_rows})
    torch_json = _bench_doc(os.path.join(d, "torch.json"), _torch_doc(
        [_timing_row("f32", "o4p4_attr", 64, 300.0, 1e-6), _timing_row("i8", "o4p4_attr", 64, 150.0, 0.007),
         _timing_row("i8", "o16p16_cross", 1, 9000.0, 0.01)],
        quantized_engine="onednn", int8_tolerance={"box_m": 0.1, "box_2d_px": 0.5, "crossing": 0.05}))
    ort = _bench_doc(os.path.join(d, "ort.json"), {
        "implementation": "onnxruntime", "onnxruntime_version": "1.30.0", "node_version": "v20",
        "selftest_max_abs_error": 1e-6, "results": [_timing_row("f32", "o4p4_attr", 64, 200.0, 6e-6),
                                                    _timing_row("i8", "o4p4_attr", 64, 100.0, 0.0014)]})
    md, plot = os.path.join(d, "benchmarks.md"), os.path.join(d, "plot.png")
    # scripts/bf16_accuracy.sh's int8 table: the 3D box bound in metres only (the 2D
    # row's 0.9 px does not count), the accuracy change on every class head.
    acc_md = os.path.join(d, "bf16-accuracy.md")
    head = ("| weights | test set | tracks | max box difference | ADE float | ADE int8 | accuracy float "
            "| accuracy int8 |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n")
    with open(acc_md, "w") as f:
        f.write("# x\n\n## BF16 weights (`--bf16`)\n\n" + head + "| `weights/a.safetensors` | t | 1 | 9.00e-01 m "
                "| 1 | 1 | 50.00 % | 40.00 % |\n\n## int8 weights (`--int8`)\n\n" + head +
                "| `weights/a.safetensors` | t | 1 | 3.00e-02 m | 1 | 1 | 80.00 % | 80.40 % |\n"
                "| `weights/b.safetensors` | t | 1 | 4.50e-02 m | 1 | 1 | – | – |\n"
                "| `weights/c.safetensors` | t | 1 | 9.00e-01 px | 1 | 1 | 87.30 % | 87.00 % |\n\n## later\n")
    argv = ["--cpp", cpp, "--md", md, "--plot", plot, "--quick"]
    _bench_report(argv + ["--torch", torch_json, "--ort", ort, "--int8-accuracy", acc_md])
    text = open(md).read()
    assert ("| int8 weights: boxes within 5 cm of float on every shipped 3D model's test set "
            "(docs/bf16-accuracy.md) | worst 4.5 cm (b, 2 models) | met |") in text, text
    assert ("on every shipped model with a class head (2D: crossing intention; docs/bf16-accuracy.md) "
            "| worst 0.40 points (a, 2 models) | met |") in text, text
    # Float and BF16 against ONNX Runtime: only batch 64 measured, so not judged.
    assert ("| float32: ≥ 1.3× faster than ONNX Runtime float32 at batches 1, 8, 64 | batch 1 –; batch 8 –; "
            "batch 64 1.11× | not measured |") in text, text
    assert "| BF16 weights: ≥ 3× faster than ONNX Runtime float32 at batches 1, 8, 64 | batch 1 –; " in text, text
    assert "### int8 weights, 1 thread" in text and "used AVX512-VNNI products" in text, text
    assert "`onednn` quantized engine" in text and "3D) is 0.25 m" in text, text
    # bboxpred i8, f32, f32 / i8, BF16 / i8, PyTorch int8 and ratio, ONNX Runtime f32 and int8 and ratios.
    assert ("| o4p4_attr | 64 | 30.0 | 180.0 | 6.00× | 3.00× | 150.0 | 5.00× | 200.0 | 6.67× | 100.0 | 3.33× | – "
            "| 0.007 m | 0.0014 m |") in text, text
    assert "| o15p60 | 64 | 50.0 | – | – | – | – | – | – | – | – | – | – | – | – |" in text, text
    assert "| o16p16_cross | 1 | 400.0 | – | – | – | 9000.0 | 22.50× |" in text and "| 0.01 px | – |" in text, text
    assert "| int8 weights, batch 64 ≤ 40 µs | 30.0 µs | met |" in text, text
    assert "| int8 weights, batch 64: ≥ 5× faster than ONNX Runtime float32 | 6.67× | met |" in text, text
    assert "| int8 weights, batch 1 ≤ 200 µs | 250.0 µs | **not met** |" in text, text
    # A box error or an accuracy change past its bound; all three ONNX Runtime batches.
    acc_text = open(acc_md).read()
    with open(acc_md, "w") as f:
        f.write(acc_text.replace("4.50e-02 m", "5.10e-02 m").replace("87.00 %", "86.70 %"))
    ort_rows = [_timing_row("f32", "o4p4_attr", b, u, 6e-6) for b, u in ((1, 1040.0), (8, 300.0), (64, 200.0))]
    _bench_doc(ort, {"implementation": "onnxruntime", "onnxruntime_version": "1.30.0", "node_version": "v20",
                     "selftest_max_abs_error": 1e-6, "results": ort_rows})
    extra = [_gbench_row(n, u) for n, u in (("pvlstm/f32/H512/o4p4_attr/batch:8", 230.0),
                                             ("pvlstm/bf16/H512/o4p4_attr/batch:1", 340.0),
                                             ("pvlstm/bf16/H512/o4p4_attr/batch:8", 100.0))]
    _bench_doc(cpp, {"context": context, "benchmarks": cpp_rows + extra})
    _bench_report(argv + ["--torch", torch_json, "--ort", ort, "--int8-accuracy", acc_md])
    text = open(md).read()
    assert "| worst 5.1 cm (b, 2 models) | **not met** |" in text, text
    assert "| worst 0.60 points (c, 2 models) | **not met** |" in text, text
    assert "at batches 1, 8, 64 | batch 1 1.30×; batch 8 1.30×; batch 64 1.11× | **not met** |" in text, text
    assert "at batches 1, 8, 64 | batch 1 3.06×; batch 8 3.00×; batch 64 2.22× | **not met** |" in text, text
    _bench_doc(cpp, {"context": context, "benchmarks": cpp_rows})
    _bench_doc(ort, {"implementation": "onnxruntime", "onnxruntime_version": "1.30.0", "node_version": "v20",
                     "selftest_max_abs_error": 1e-6, "results": [_timing_row("f32", "o4p4_attr", 64, 200.0, 6e-6),
                                                                 _timing_row("i8", "o4p4_attr", 64, 100.0, 0.0014)]})
    # The float-only tables keep out the int8 rows; the ws2 table takes them.
    ort_section = text[text.index("### ONNX Runtime"):text.index("### 2D task")]
    assert "| o4p4_attr | 512 | 64 | 200.0 |" in ort_section and "100.0" not in ort_section, ort_section
    assert "| o4p4_attr | 512 | i8 | 64 | 30.0 | 20.0 |" in text, text

    # Absent: no ONNX Runtime run, an older PyTorch JSON (no i8 case, no engine), a
    # benchmark without the VNNI context and without the batch-1 int8 row.
    cpp_rows = [r for r in cpp_rows if r["run_name"] != "pvlstm/i8/H512/o4p4_attr/batch:1/real_time"]
    _bench_doc(cpp, {"context": {}, "benchmarks": cpp_rows})
    _bench_doc(torch_json, _torch_doc([_timing_row("f32", "o4p4_attr", 64, 300.0, 1e-6)]))
    _bench_report(argv + ["--torch", torch_json, "--ort", os.path.join(d, "none.json")])
    text = open(md).read()
    assert "may or may not have used VNNI products" in text and "PyTorch int8: not measured" in text, text
    assert "ONNX Runtime: not measured" in text, text
    assert "ONNX Runtime int8 µs/ped" not in text, text
    assert "| o4p4_attr | 64 | 30.0 | 180.0 | 6.00× | 3.00× | – | – | – | – | – | – |" in text, text
    assert "| int8 weights, batch 64: ≥ 5× faster than ONNX Runtime float32 | – | not measured |" in text, text
    assert "| int8 weights, batch 1 ≤ 200 µs | – | not measured |" in text, text

    # No int8 row anywhere: no section, the targets not measured.
    _bench_doc(cpp, {"context": {}, "benchmarks": [r for r in cpp_rows if "/i8/" not in r["run_name"]]})
    _bench_report(argv + ["--torch", torch_json])
    text = open(md).read()
    assert "### int8 weights" not in text and "| int8 weights, batch 64 ≤ 40 µs | – | not measured |" in text
    assert "| int8 weights: boxes within 5 cm of float on every shipped 3D model's test set " \
           "(docs/bf16-accuracy.md) | – | not measured |" in text, text


def test_bench_report_targets_quote_the_product_instruction_peaks(tmp_path):
    import bench_torch
    flops = bench_torch.Case("f32", 512, bench_torch.SHAPES_BY_NAME["o4p4_attr"], 64).flops_per_pedestrian()
    share = lambda us, peak: f"{100 * flops / us * 1e-3 / peak:.0f} %"  # noqa: E731
    d = str(tmp_path)
    peaks = [{"name": f"{n}/real_time" + ("/threads:2" if t > 1 else ""),
              "run_name": f"{n}/real_time" + ("/threads:2" if t > 1 else ""), "run_type": "iteration",
              "repetitions": 1, "threads": t, "GOP/s": v} for n, t, v in (("peak_vnni/i8", 1, 800.0), ("peak_dpbf16/bf16", 1, 400.0),
                                                        ("peak_vnni/i8", 2, 1.0))]
    rows = [_gbench_row(n, u) for n, u in (("pvlstm/f32/H512/o4p4_attr/batch:64", 180.0),
                                           ("pvlstm/bf16/H512/o4p4_attr/batch:64", 90.0),
                                           ("pvlstm/i8/H512/o4p4_attr/batch:64", 50.0))]
    cpp = _bench_doc(os.path.join(d, "cpp.json"), {"context": {}, "benchmarks": peaks + rows})
    ort = _bench_doc(os.path.join(d, "ort.json"), {
        "implementation": "onnxruntime", "onnxruntime_version": "1.30.0", "node_version": "v20",
        "selftest_max_abs_error": 1e-6, "results": [_timing_row("f32", "o4p4_attr", 64, 200.0, 6e-6)]})
    md = os.path.join(d, "benchmarks.md")
    _bench_report(["--cpp", cpp, "--md", md, "--plot", os.path.join(d, "p.png"), "--quick", "--ort", ort])
    text = open(md).read()
    # int8 at 50 us against 40 (the bound) and 200 / 5 = 40 (ONNX Runtime): the 2-thread
    # peak sample is not the per-core peak.
    need = share(40.0, 800.0)
    gops = f"{flops / 50.0 * 1e-3:.0f} GOP/s"
    assert (f"| int8 weights, batch 64 ≤ 40 µs | 50.0 µs (the model's operations at {gops}, "
            f"{share(50.0, 800.0)} of the `vpdpbusd` peak; the target needs {need}) | **not met** |") in text, text
    assert f"| 4.00× (the model's operations at {gops}, {share(50.0, 800.0)} of the `vpdpbusd` peak; " \
           f"the target needs {need}) | **not met** |" in text, text
    # BF16 at 90 us against 200 / 3 us.
    assert (f"batch 64 2.22× (the model's operations at {flops / 90.0 * 1e-3:.0f} GOP/s, {share(90.0, 400.0)} of "
            f"the `vdpbf16ps` peak; the target needs {share(200.0 / 3, 400.0)}) |") in text, text
    assert "Reduced precision, one thread: `vdpbf16ps` 400.0 GOP/s, `vpdpbusd` 800.0 GOP/s" in text, text
    # Without the peak kernels (an older benchmark, or a CPU without them): no share.
    _bench_doc(cpp, {"context": {}, "benchmarks": rows})
    _bench_report(["--cpp", cpp, "--md", md, "--plot", os.path.join(d, "p.png"), "--quick", "--ort", ort])
    text = open(md).read()
    assert "| int8 weights, batch 64 ≤ 40 µs | 50.0 µs | **not met** |" in text, text
    assert "Reduced precision" not in text and "peak;" not in text, text


def test_bench_torch_int8_cases_pair_with_the_cpp_rows(monkeypatch):
    import bench_torch
    names = {c.name for c in bench_torch.all_cases() if c.dtype == "i8"}
    assert names == {f"pvlstm/i8/H512/{s}/batch:{b}" for s in ("o4p4_attr", "o15p60", "o16p16_cross")
                     for b in bench_torch.BATCHES}, names
    # The i8 cases need no float64 reference of their own: they share the f32 ones.
    assert {(c.hidden, c.shape) for c in bench_torch.all_cases() if c.dtype == "i8"} <= \
        {(c.hidden, c.shape) for c in bench_torch.all_cases() if c.dtype == "f32"}
    engine = bench_torch.choose_quantized_engine(None)
    assert engine in bench_torch.QUANTIZED_ENGINES and engine in torch.backends.quantized.supported_engines
    with pytest.raises(ValueError, match="no-such-engine"):  # an unsupported quantized engine
        bench_torch.choose_quantized_engine("no-such-engine")
    # The quantized copy runs the module's forward, near the float one.
    monkeypatch.setattr(torch.backends.quantized, "engine", engine)
    torch.manual_seed(0)
    model = pvlstm_torch.PVLSTM(16).eval()
    obs = torch.from_numpy(export_weights.synthetic_tracks(8, 4, 1)).float()
    with torch.inference_mode():
        speed, pos = pvlstm_torch.boxes_to_inputs(obs)
        want, want_attrs = model(speed, pos, 4, "last_velocity", attribute=True)
        got, attrs = bench_torch.quantize(model)(speed, pos, 4, "last_velocity", attribute=True)
    assert got.shape == want.shape and attrs.shape == want_attrs.shape
    assert 0 < float((got - want).abs().max()) < bench_torch.INT8_BOX_TOLERANCE



# --- the report tools' shared module and targets file (tools/report_md.py, tools/targets.toml) ---

def test_report_md_formats_numbers_and_tables():
    import report_md
    assert report_md.table(["a", "b"], [[1, "x"], ["2", ""]]) == ["| a | b |", "|---|---|", "| 1 | x |", "| 2 | |"]
    assert report_md.table(["model", "ADE"], [["cv", "0.5000"]], "lr") == [
        "| model | ADE |", "| --- | ---: |", "| cv | 0.5000 |"]
    assert (report_md.num(0.123456), report_md.num(None), report_md.num(12345.6, 1, "–", group=True)) == \
        ("0.1235", "—", "12,346")
    assert (report_md.pct(0.8291), report_md.times(1.2849), report_md.times(None)) == ("82.9 %", "1.28×", "–")
    assert report_md.step_ranges([1, 2, 3, 7, 9, 10]) == "1-3, 7, 9-10"
    # Template prose: an indented line continues the one above; block() lines are kept as they are.
    assert report_md.unwrap("a b\n  c\n\n- d\n  e\n" + report_md.block(["  - kept", "| t |"])) == \
        ["a b c", "", "- d e", "  - kept", "| t |"]
    lines = report_md.replace_block(["x", "<b>", "old", "<e>", "y"], ["<b>", "new", "<e>"], "<b>", "<e>")
    assert lines == ["x", "<b>", "new", "<e>", "y"]
    assert report_md.replace_block(["x", "## p"], ["<b>", "<e>"], "<b>", "<e>", 1) == ["x", "<b>", "<e>", "", "## p"]


def test_report_targets_come_from_the_targets_file(tmp_path, monkeypatch):
    import calibrate_uncertainty
    import report_md
    import results_report
    # One source of the sigma bands: calibrate_uncertainty's are targets.toml's.
    u = report_md.targets("uncertainty")
    assert tuple(u["band1"]) == tuple(calibrate_uncertainty.BAND1) and u["band2"] == calibrate_uncertainty.BAND2
    d = str(tmp_path)
    cpp = _bench_doc(os.path.join(d, "cpp.json"), {"context": {}, "benchmarks": [
        _gbench_row("pvlstm/f32/H512/o4p4_attr/batch:64", 180.0)]})
    md = os.path.join(d, "benchmarks.md")
    argv = ["--cpp", cpp, "--md", md, "--plot", os.path.join(d, "p.png"), "--quick"]
    _bench_report(argv)
    assert "| float32, batch 64 ≤ 175 µs | 180.0 µs | **not met** |" in open(md).read()
    assert results_report.in_bands(0.70, 0.95) and not results_report.in_bands(0.70, 0.89)
    # A changed goal changes the verdicts, with no change to the report code.
    with open(report_md.TARGETS) as f:
        text = f.read()
    edited = os.path.join(d, "targets.toml")
    with open(edited, "w") as f:
        f.write(text.replace("f32_batch64_us = 175.0", "f32_batch64_us = 200.0")
                .replace("band2 = 0.90", "band2 = 0.85").replace("bookkeeping_p50 = 0.05", "bookkeeping_p50 = 0.5"))
    monkeypatch.setenv("BBOXPRED_TARGETS", edited)
    _bench_report(argv)
    assert "| float32, batch 64 ≤ 200 µs | 180.0 µs | met |" in open(md).read()
    assert results_report.in_bands(0.70, 0.89) and "±2σ ≥ 0.85" in results_report.bands_text()
    import replay_report
    row = {"name": "replay/scene", "frames": 10, "stream_rate_hz": 2.5, "iterations": 3, "update_p50_us": 110.0,
           "update_p99_us": 130.0, "predict_p50_us": 100.0, "predict_p99_us": 120.0, "bookkeeping_p50": 0.1,
           "ratio_p99": 1.2, "frames_per_s": 500.0}
    section = replay_report.section({"benchmarks": [row], "context": {}}, "scene", "cmd", "")
    assert "10.00 % (target ≤ 50 %: **met**)" in section and "(target ≤ 1.3: **met**)" in section, section


def test_results_report_reads_shipped_files_from_any_directory(tmp_path, monkeypatch):
    import results_report
    monkeypatch.chdir(tmp_path)
    files = results_report.shipped_weights()
    assert files and all(not os.path.isabs(f) for f in files)
    assert all(results_report.uncertainty_meta(f) is not None for f in files)


def test_results_report_jaad_recipes_by_seed(monkeypatch):
    import results_report
    base = {"lr": 1e-3, "lr_scheduler": "plateau", "monitor": "val_intent_auc", "batch_size": 100,
            "train": "x/jaad_train_16_16_16.csv"}
    runs = {"a.safetensors": {**base, "seed": 0}, "b.safetensors": {**base, "seed": 2},
            "c.safetensors": {**base, "seed": 1, "command": "train.py --grad-clip 1.0"},
            "d.safetensors": {**base, "train": "x/jaad_train_16_16_4.csv", "batch_size": 32},
            "e.safetensors": {**base, "seed": 0, "weight_decay": 0.5, "augment_hflip": True}}
    monkeypatch.setattr(results_report, "training", lambda p: runs[p])
    monkeypatch.setattr(results_report, "metadata", lambda p: {"hidden_size": "256" if p == "d.safetensors" else "512"})
    assert results_report.recipe_of("c.safetensors").endswith("gradient norm clipped at 1.0, seed 1")
    assert results_report.recipe_of("e.safetensors").endswith("mirrored windows, weight decay 0.5, chosen by val_intent_auc")
    assert results_report.shape_of("d.safetensors") == ", H 256, batch 32, trained on `jaad_train_16_16_4.csv`"
    assert results_report.shape_of("a.safetensors") == ""
    rows = [results_report.Row("pvlstm-" + p[0], "ok", "", "", {"model": p, "intention_auc": auc})
            for p, auc in (("b.safetensors", 0.6), ("a.safetensors", 0.7), ("c.safetensors", 0.5),
                           ("d.safetensors", 0.65))]
    lines = results_report.jaad_seed_lines(rows)
    assert len([x for x in lines if x.startswith("- ")]) == 1
    assert "AUC 0: 0.7000, 2: 0.6000; mean 0.6500, range 0.1000" in lines[-1]


def test_results_report_partitions_the_manifest_sets():
    import results_report
    keys = ["loso_eth", "jaad_16x16", "jaad_16x16_batch_mean", results_report.JAAD_TRIED, "sigma_hotel", "ethucy_8x12"]
    groups = results_report.partition({k: {} for k in keys})
    assert [sorted(g) for g in groups] == [["loso_eth"], sorted(keys[1:4]), ["sigma_hotel"], ["ethucy_8x12"]]


def test_results_report_judges_sigma_on_unseen_scenes():
    import results_report
    w = os.path.join(ROOT, "weights", "pvlstm_ethucy_8x12.safetensors")

    def row(scene, s1, s2):
        per_step = {"within_1sigma": s1, "within_2sigma": s2, "mean_std": [0.1] * len(s1)}
        un = {"within_1sigma": sum(s1) / len(s1), "within_2sigma": sum(s2) / len(s2), "mean_std": 0.1,
              "gaussian_nll": 1.0, "laplace_nll": 0.9}
        result = {"model": w, "input": f"x/{scene}.csv", "count": 10, "per_step": per_step, "uncertainty": un}
        return scene, results_report.Row("loso-last_observed_aug_scale", "ok", "", f"evaluate {scene}", result)

    rows = [row("eth", [0.5, 0.7], [0.8, 0.95]), row("hotel", [0.7, 0.79], [0.95, 0.97]),
            row("zara1", [0.7, 0.7], [0.93, 0.93])]
    judged = results_report.Unseen(rows)
    assert (judged.missed, judged.narrow, judged.wide) == (["eth", "hotel"], ["eth"], ["hotel"])
    assert judged.means == pytest.approx(((0.5 + 0.7 + 0.7 + 0.79 + 0.7 + 0.7) / 6,
                                          (0.8 + 0.95 * 2 + 0.97 + 0.93 * 2) / 6))
    text = "\n".join(results_report.unseen_scene_lines(rows))
    assert "met at every step on 1 of 3 scenes" in text and "recipe F" in text and "evaluate zara1" in text
    assert results_report.unseen_scene_lines([]) == []
    sets = {"sigma_hotel": {"loso-last_observed_aug_scale": rows[1][1]}}
    assert [s for s, _ in results_report.unseen_rows(sets)] == ["hotel"]


def test_train_resumes_a_checkpoint_from_before_task():
    import argparse
    import train
    ckpt = {"recipe": {"attribute": True, "lr": 0.1}, "data": {}}
    with pytest.raises(SystemExit) as e:  # only lr differs: the 3D attribute task is taken as recorded
        train.check_resumable(ckpt, "c.pt", argparse.Namespace(), {"task": "3D_bounding_box-attribute", "lr": 1.0},
                              {"data": {}})
    assert "--lr 0.1 -> 1.0" in str(e.value) and "--task" not in str(e.value)
    with pytest.raises(SystemExit, match="--task '3D_bounding_box-attribute' -> '3D_bounding_box'"):
        train.check_resumable(ckpt, "c.pt", argparse.Namespace(), {"task": "3D_bounding_box"}, {"data": {}})


def test_reference_tools_refuse_a_zero_batch_and_make_the_out_directory(tmp_path):
    r = run_tool("tools/metrics_ref.py", "--random", "5", "3", "--batch-size", "0")
    assert r.returncode == 2 and "--batch-size must be at least 1, got 0" in r.stderr, r.stderr
    det = tmp_path / "det.csv"
    det.write_text("timestamp,id,bounding_box\n1.0,7,[]\n")
    r = run_tool("tools/stream_reference.py", "--detections", str(det), "--fps", "10", "--observe", "3",
                 "--out", str(tmp_path / "w.csv"))
    assert r.returncode == 1 and f"{det}: no column x, y, z, w, h, d" in r.stderr, r.stderr
    det.write_text("timestamp,id,x,y,z,w,h,d\n" + "".join(f"{t / 10},7,{t}.0,0,1,0.5,1.7,0.5\n" for t in range(4)))
    out = tmp_path / "new" / "dir" / "windows.csv"
    r = run_tool("tools/stream_reference.py", "--detections", str(det), "--fps", "10", "--observe", "3",
                 "--out", str(out))
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert len(out.read_text().splitlines()) == 3  # the header and the windows ending at t = 0.2, 0.3

    # An --out that cannot be written (a directory, a path under a file): a message, no traceback.
    for bad in (tmp_path, det / "windows.csv"):
        r = run_tool("tools/stream_reference.py", "--detections", str(det), "--fps", "10", "--observe", "3",
                     "--out", str(bad))
        assert r.returncode == 1 and "Traceback" not in r.stderr and f"--out {bad}: " in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["det.csv", "new"]  # no temporary file left


def test_weights_card_finds_the_log_of_a_relocated_run_dir(tmp_path, monkeypatch):
    import weights_card
    monkeypatch.setenv("BBOXPRED_RUNS", str(tmp_path))
    cmd = "/usr/bin/python3 tools/train.py --out x.safetensors --run-dir '$BBOXPRED_RUNS/jaad_run'"
    assert weights_card.default_log(cmd) == os.path.join(str(tmp_path), "jaad_run", "log.jsonl")
    assert weights_card.default_log("train.py --run-dir /elsewhere/r") == "/elsewhere/r/log.jsonl"
    assert weights_card.default_log("train.py --run-dir=$BBOXPRED_RUNS/r") == os.path.join(str(tmp_path), "r",
                                                                                          "log.jsonl")
