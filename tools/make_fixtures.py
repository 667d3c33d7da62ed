#!/usr/bin/python3
"""Write the golden weights files of the C++ parity tests: PV-LSTMs with PyTorch's
default initialisation under a seed derived from the name, exported with a self-test of
5 tracks (tests/fixtures/README.md tells the rest). Two sets:

  --set committed   a small covering set, written to tests/fixtures/ with its README.md
  --set full        every configuration, hidden size 512 included, for the live tests of
                    a build directory (--out)
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import sys
import zlib

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export_weights  # noqa: E402
import report_md  # noqa: E402
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMITTED_DIR = os.path.join(ROOT, "tests", "fixtures")
SELFTEST_COUNT = 5
# Tensors a public checkpoint holds but the 3D task never reads.
UNUSED = ("crossing_decoder.", "fc_crossing.")
ATTRIBUTE = ("attrib_decoder.", "pos_embedding.", "fc_attrib.")
CROSSING_GAIN = 20.0


@dataclasses.dataclass(frozen=True)
class Fixture:
    hidden: int
    observe: int
    predict: int
    attribute: bool
    decoder: str
    plstm: bool = False
    dtype: str = "F32"
    clamp: str = "reference"
    input_frame: str = "absolute"
    tensors: str = "all"  # "used": without crossing_* (3D) or attrib_* (2D); "minimal": what the task reads
    # The 2D task (box size 4); state_2d() applies the gains.
    two_d: bool = False
    hardtanh_limit: float = 100.0
    speed_gain: float = 1.0
    scaled_inputs: bool = False
    selftest_speed: float = 1.0  # walking speed factor of the self-test tracks
    plain: bool = False  # no metadata: the tensors of the file without `_plain`

    @property
    def name(self) -> str:
        optional = [(self.two_d, "2d"), (self.attribute, "attr"),
                    (True, self.decoder.replace("_velocity", "")),
                    (self.hardtanh_limit != 100.0, f"ht{export_weights.format_number(self.hardtanh_limit)}"),
                    (self.plstm, "plstm"), (self.dtype != "F32", self.dtype.lower()),
                    (self.clamp != "reference", "noclamp"), (self.input_frame != "absolute", "relative"),
                    (self.tensors != "all", self.tensors), (self.plain, "plain")]
        parts = [f"h{self.hidden}", f"o{self.observe}p{self.predict}"] + [part for on, part in optional if on]
        return "_".join(parts) + ".safetensors"

    @property
    def task(self) -> str:
        if self.two_d:
            return pvlstm_torch.TASK_2D
        return "3D_bounding_box-attribute" if self.attribute else "3D_bounding_box"

    @property
    def seed(self) -> int:
        # From the name, so that adding a fixture never changes the others; a plain
        # file has the seed, and so the tensors, of its exported twin.
        name = self.name.replace("_plain", "")
        return zlib.crc32(name.encode()) & 0x7FFFFFFF

    @property
    def init(self) -> str:
        """How the tensors were made, for the README and the 'source' metadata."""
        parts = ["default", f"fc_crossing x{CROSSING_GAIN:g}"]
        if self.scaled_inputs:
            parts.append("inputs scaled")
        if self.speed_gain != 1.0:
            parts.append(f"fc_speed x{export_weights.format_number(self.speed_gain)}")
        return ", ".join(parts)


def committed_set() -> list[Fixture]:
    """Every value of each axis at least once, and most pairs of them."""
    return [
        Fixture(96, 4, 4, True, "last_velocity"),
        Fixture(96, 4, 4, False, "last_velocity", tensors="minimal"),
        Fixture(100, 4, 4, False, "feedback", tensors="used"),
        Fixture(100, 15, 60, False, "last_velocity"),
        Fixture(96, 15, 60, True, "feedback", dtype="F64", tensors="used"),
        Fixture(100, 4, 4, True, "feedback", plstm=True, tensors="used"),
        Fixture(96, 15, 60, True, "last_velocity", dtype="BF16"),
        Fixture(100, 15, 60, False, "feedback", dtype="F16", clamp="none", tensors="used"),
        Fixture(96, 8, 12, True, "last_velocity", input_frame="last_observed"),
    ] + committed_2d()


def fixture_2d(hidden: int, decoder: str, observe: int = 16, predict: int = 16, **options) -> Fixture:
    return Fixture(hidden, observe, predict, False, decoder, two_d=True, **options)


def committed_2d() -> list[Fixture]:
    """The 2D task: the compiled hidden sizes 96 and 100 stored at half width (F16 and
    BF16 keep the set small), an odd size (21 = 16 + 5: a full 16-lane and 8-lane pass and
    a remainder) in F32, the hardtanh saturated (limit 2 px, fast tracks) and not, the
    image clamp reached in every file, the last_velocity override, and a plain file
    without metadata (the exported twin's tensors)."""
    return [
        fixture_2d(96, "feedback", hardtanh_limit=2.0, speed_gain=20.0, scaled_inputs=True, selftest_speed=4.0,
                   dtype="F16", tensors="used"),
        fixture_2d(100, "last_velocity", speed_gain=4.0, dtype="BF16", tensors="used"),
        fixture_2d(21, "feedback", speed_gain=4.0, scaled_inputs=True),
        fixture_2d(21, "feedback", speed_gain=4.0, scaled_inputs=True, plain=True),
    ]


def full_set() -> list[Fixture]:
    sizes, horizons, bools = (96, 100), ((4, 4), (15, 60)), (False, True)
    out = [Fixture(hidden, o, p, attr, dec, plstm) for hidden, (o, p), attr, dec, plstm
           in itertools.product(sizes, horizons, bools, pvlstm_torch.DECODERS, bools)]
    out += [Fixture(hidden, o, p, attr, "last_velocity", dtype=dtype) for hidden, (o, p), attr, dtype
            in itertools.product(sizes, horizons, bools, ("F64", "F16", "BF16"))]
    for hidden, (o, p), attr in itertools.product(sizes, horizons, bools):
        out += [Fixture(hidden, o, p, attr, "feedback", clamp="none"),
                Fixture(hidden, o, p, attr, "last_velocity", tensors="minimal"),
                Fixture(hidden, o, p, attr, "feedback", input_frame="last_observed")]
    for dec in pvlstm_torch.DECODERS:
        out += [Fixture(512, 4, 4, True, dec), Fixture(512, 15, 60, False, dec)]
    return out + [Fixture(512, 15, 60, True, "last_velocity")] + full_2d()


def full_2d() -> list[Fixture]:
    out = [fixture_2d(hidden, dec, o, p, hardtanh_limit=limit, speed_gain=20.0 if limit < 100 else 4.0,
                      scaled_inputs=True, selftest_speed=4.0 if limit < 100 else 1.0)
           for hidden, (o, p), dec, limit
           in itertools.product((96, 100), ((16, 16), (8, 12)), pvlstm_torch.DECODERS, (100.0, 2.0))]
    out += [fixture_2d(hidden, "feedback", speed_gain=4.0, dtype=dtype)
            for hidden, dtype in itertools.product((96, 100), ("F64", "F16", "BF16"))]
    for hidden in (96, 100):
        out += [fixture_2d(hidden, "feedback", speed_gain=4.0, clamp="none"),
                fixture_2d(hidden, "last_velocity", tensors="minimal")]
    # The plain twin of h100_o16p16_2d_feedback (same tensors, no metadata).
    out.append(fixture_2d(100, "feedback", speed_gain=4.0, scaled_inputs=True, plain=True))
    out += [fixture_2d(512, dec, speed_gain=4.0, scaled_inputs=True) for dec in pvlstm_torch.DECODERS]
    # H 512 needs a larger gain for its velocities to reach 2 px (100 of 320 components do).
    out.append(fixture_2d(512, "feedback", hardtanh_limit=2.0, speed_gain=60.0, scaled_inputs=True,
                          selftest_speed=4.0))
    return out


def selftest_seed(fx: Fixture, state: dict[str, torch.Tensor], tries: int = 64) -> int:
    """The first self-test seed from fx.seed whose unclamped predictions reach the clamp
    (3D: x or y beyond +-CLAMP_LIMIT; 2D: outside the image): random weights drift the
    edge tracks inward as often as outward, so a fixed seed would leave the clamp untested
    in many files. For a clamp-free fixture, it makes leaving the clamp out visible."""
    stored = {k: safetensors_io.round_trip(v, fx.dtype) for k, v in state.items()}
    model = pvlstm_torch.model_from_tensors(stored, torch.float64, fx.attribute, crossing=fx.two_d)
    for seed in range(fx.seed, fx.seed + tries):
        if fx.two_d:
            observed = export_weights.synthetic_tracks_2d(SELFTEST_COUNT, fx.observe, seed,
                                                          speed_scale=fx.selftest_speed)
            boxes, _ = pvlstm_torch.predict_2d(model, observed, fx.predict, fx.decoder, False, fx.hardtanh_limit)
            (x, y), (w, h) = (boxes[..., 0], boxes[..., 1]), pvlstm_torch.IMAGE_SIZE
            reached = (x < 0) | (x > w) | (y < 0) | (y > h)
        else:
            observed = export_weights.synthetic_tracks(SELFTEST_COUNT, fx.observe, seed)
            boxes, _ = pvlstm_torch.predict_boxes(model, observed, fx.predict, fx.decoder, False, clamp=False)
            reached = boxes[..., :2].abs() > pvlstm_torch.CLAMP_LIMIT
        if reached.any():
            return seed
    return fx.seed


def state_2d(fx: Fixture) -> dict[str, torch.Tensor]:
    """The default initialisation, then the gains and input scaling that README_2D explains."""
    torch.manual_seed(fx.seed)
    state = pvlstm_torch.PVLSTM(fx.hidden, box_dim=4).state_dict()
    if fx.scaled_inputs:
        for prefix, magnitude in (("pos_encoder.weight_ih", 1000.0), ("crossing_decoder.weight_ih", 1000.0),
                                  ("speed_encoder.weight_ih", 10.0), ("speed_decoder.weight_ih", 10.0)):
            for k in state:
                if k.startswith(prefix):
                    state[k] = state[k] / magnitude
        for k in ("pos_embedding.0.weight", "pos_embedding.0.bias"):
            state[k] = state[k] * 1000.0
    for k in ("fc_speed.weight", "fc_speed.bias"):
        state[k] = state[k] * fx.speed_gain
    for k in ("fc_crossing.0.weight", "fc_crossing.0.bias"):
        state[k] = state[k] * CROSSING_GAIN
    drop = ("attrib_decoder.", "fc_attrib.") if fx.tensors != "all" else ()
    return {k: v for k, v in state.items() if not k.startswith(drop)}


def hardtanh_hits(path: str) -> int:
    """Predicted velocity components at exactly +-L on the file's self-test (the
    hardtanh saturated; a raw value of exactly L is not expected otherwise)."""
    tensors, meta = safetensors_io.load_file(path)
    test = json.loads(meta["selftest"])
    limit = float(meta["hardtanh_limit"])
    model = pvlstm_torch.model_from_tensors(tensors, torch.float64, crossing=True)
    obs = torch.tensor(test["observed"], dtype=torch.float64)
    speed, pos = pvlstm_torch.boxes_to_inputs(obs)
    with torch.no_grad():
        vel, _ = model(speed, pos, int(meta["predict"]), meta["decoder"], crossing=True, hardtanh_limit=limit)
    return int((vel.abs() == limit).sum())


def state_3d(fx: Fixture) -> dict[str, torch.Tensor]:
    torch.manual_seed(fx.seed)
    state = pvlstm_torch.PVLSTM(fx.hidden, plstm=fx.plstm).state_dict()
    drop = UNUSED if fx.tensors != "all" else ()
    if fx.tensors == "minimal" and not fx.attribute:
        drop += ATTRIBUTE
    return {k: v for k, v in state.items() if not k.startswith(drop)}


def write(fx: Fixture, directory: str) -> dict[str, str]:
    state = state_2d(fx) if fx.two_d else state_3d(fx)
    path = os.path.join(directory, fx.name)
    if fx.plain:
        safetensors_io.save_file(state, path)  # what save_file(net.state_dict()) writes: no metadata
        return {}
    test_seed = selftest_seed(fx, state)
    if fx.two_d:
        source = (f"random weights: PyTorch default initialisation of the PV-LSTM module (box size 4) after "
                  f"torch.manual_seed({fx.seed}), torch {torch.__version__}, then {fx.init} "
                  f"(tools/make_fixtures.py); self-test seed {test_seed}, track speed x{fx.selftest_speed:g}")
    else:
        source = (f"random weights: PyTorch default initialisation of the PV-LSTM module after "
                  f"torch.manual_seed({fx.seed}), torch {torch.__version__}; self-test seed {test_seed}")
    return export_weights.export(
        state, path, fx.task, fx.observe, fx.predict, decoder=fx.decoder, clamp=fx.clamp, dtype=fx.dtype,
        selftest_count=SELFTEST_COUNT, seed=test_seed, input_frame=fx.input_frame,
        hardtanh_limit=fx.hardtanh_limit if fx.two_d else None, selftest_speed=fx.selftest_speed,
        extra_metadata={"producer": "bboxpred tools/make_fixtures.py", "source": source,
                        "training": "none (test fixture)"})


def clamp_hits(metadata: dict[str, str]) -> int:
    """Predicted x or y values on or beyond the clamp limit (2D: the image edges)."""
    test = json.loads(metadata["selftest"])
    if metadata.get("task") == pvlstm_torch.TASK_2D:
        w, h = pvlstm_torch.IMAGE_SIZE
        return sum((b[0] <= 0 or b[0] >= w) + (b[1] <= 0 or b[1] >= h) for track in test["predicted"] for b in track)
    return sum(abs(v) >= pvlstm_torch.CLAMP_LIMIT
               for track in test["predicted"] for box in track for v in box[:2])


# The README's text (tests/fixtures/README.md), each part before its table.
README_3D = """# Parity-test fixtures

Golden bboxpred weights files (docs/weights-format.md) for the C++ parity tests. Each
holds a PV-LSTM with **random weights** (PyTorch's default initialisation, seeded from
the file name; no training, no data) and a self-test: 5 synthetic pedestrian tracks
(the last walking outward near x = 99.5 m, the one before near x = -99.5 m, to reach
the [-100, 100] clamp) with the boxes, and attribute probabilities, that PyTorch predicts
for them in float64 from the weights as stored. `f32_error` is the largest absolute
difference of PyTorch's float32 forward from that run.

They were written by tools/export_weights.py (through tools/make_fixtures.py) and
checked by tools/check_selftest.py. Regenerate them from the repository root with:

    /usr/bin/python3 tools/make_fixtures.py --set committed

and check them with:

    /usr/bin/python3 tools/check_selftest.py tests/fixtures/*.safetensors

Tensors: `all` is every tensor of the public module (crossing head included, as in a
public checkpoint); `used` leaves out `crossing_decoder.*` and `fc_crossing.*`;
`minimal` also leaves out the attribute head of a non-attribute model. P-LSTM files
have no `pos_encoder.*` tensors. Clamp hits: predicted x or y values at +-100 or beyond
(beyond only with clamp `none`). Random weights drift the edge tracks inward as often as
outward, so the self-test seed of each file is the first from the file's seed whose
tracks reach the limit; 0 hits means none of the 64 seeds tried did. Input frame
`last_observed` (name part `relative`): the network sees each track relative to its
last observed centre (metadata `input_frame`), so its clamp, applied in that frame,
does not bite.
"""
README_2D = """
## 2D task (`2d`: 2D_bounding_box-intention)

Boxes (x, y, w, h) in pixels of a 1920 x 1080 frame (metadata `image_size`), velocities
bounded by hardtanh(+-L) (`hardtanh_limit`, name part `ht<L>` when not 100) and the
crossing head. Self-test: 5 synthetic tracks at 30 fps, the last walking out of the
right edge, the one before out of the left edge, the one before that out of the bottom,
with the boxes and crossing probabilities PyTorch predicts in float64 from the stored
weights (`f32_crossing_error`: PyTorch float32's largest crossing difference). Init:
PyTorch's default initialisation seeded from the file name, then `fc_X x G` multiplies
that layer's weight and bias by G (fc_speed: random velocities of a few pixels per
frame, to reach the hardtanh and the image edges; fc_crossing: probabilities far from
a tie), and `inputs scaled` divides pos_encoder's and crossing_decoder's weight_ih by
1000 and speed_encoder's and speed_decoder's by 10 (the size of their inputs), so that
the gates are not saturated, and multiplies pos_embedding by 1000 (the crossing
decoder's fed-back input); without it the gates saturate, as in an untrained public
model on pixel inputs. Track speed: the self-test
tracks' walking speed factor. Tensors `used` / `minimal`: without `attrib_decoder.*`
and `fc_attrib.*`. Clamp hits: predicted x or y on or beyond an image edge; the
self-test seed is the first from the file's seed whose unclamped predictions leave the
image. Hardtanh hits: predicted velocity components at exactly +-L (saturated).

The `_plain` file is the tensors of the file without `_plain` (same seed), written by
`save_file(state_dict)` without any metadata, as a user's own conversion would be: a
loader needs `--task 2D_bounding_box-intention` and a horizon for it, and then predicts
its twin's self-test (decoder feedback, hardtanh 100, 1920x1080 by default).
"""
HEAD_3D = ["file", "hidden", "observe/predict", "task", "decoder", "P-LSTM", "dtype", "clamp", "input frame",
           "tensors", "bytes", "f32_error", "f32_attr_error", "clamp hits"]
HEAD_2D = ["file", "hidden", "observe/predict", "decoder", "hardtanh L", "init", "track speed", "dtype", "clamp",
           "tensors", "bytes", "f32_error", "f32_crossing_error", "clamp hits", "hardtanh hits"]


def readme_row(fx: Fixture, meta: dict[str, str], size: int, hits: int) -> list:
    if fx.plain:
        return [f"`{fx.name}`", fx.hidden, "-", "-", "-", fx.init, "-", "F32", "-", "all (no metadata)", size,
                "-", "-", "-", "-"]
    test = json.loads(meta["selftest"])
    head, error = [f"`{fx.name}`", fx.hidden, f"{fx.observe}/{fx.predict}"], f"{test['f32_error']:.3g}"
    if fx.two_d:
        return head + [fx.decoder, export_weights.format_number(fx.hardtanh_limit), fx.init, f"{fx.selftest_speed:g}",
                       fx.dtype, fx.clamp, fx.tensors, size, error, f"{test['f32_crossing_error']:.3g}",
                       clamp_hits(meta), hits]
    attr_error = f"{test['f32_attr_error']:.3g}" if "f32_attr_error" in test else "-"
    return head + [fx.task, fx.decoder, "yes" if fx.plstm else "no", fx.dtype, fx.clamp, fx.input_frame, fx.tensors,
                   size, error, attr_error, clamp_hits(meta)]


def readme(rows: list[tuple[Fixture, dict[str, str], int, int]]) -> str:
    rows_3d, rows_2d = [r for r in rows if not r[0].two_d], [r for r in rows if r[0].two_d]
    lines = (README_3D.split("\n") + report_md.table(HEAD_3D, [readme_row(*r) for r in rows_3d], "l" * 14)
             + README_2D.split("\n") + report_md.table(HEAD_2D, [readme_row(*r) for r in rows_2d], "l" * 15))
    lines += ["", f"Total: {sum(r[2] for r in rows)} bytes ({sum(r[2] for r in rows_2d)} of them 2D).", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", choices=("committed", "full"), required=True, dest="which")
    p.add_argument("--out", help="output directory (default for --set committed: tests/fixtures)")
    args = p.parse_args(argv)
    if args.which == "full" and not args.out:
        p.error("--set full needs --out DIR")
    torch.set_num_threads(1)
    out = args.out or COMMITTED_DIR
    os.makedirs(out, exist_ok=True)
    rows = []
    for fx in committed_set() if args.which == "committed" else full_set():
        meta = write(fx, out)
        path = os.path.join(out, fx.name)
        size = os.path.getsize(path)
        hits = hardtanh_hits(path) if fx.two_d and not fx.plain else 0
        rows.append((fx, meta, size, hits))
        if fx.plain:
            print(f"{fx.name}: {size} bytes, no metadata")
            continue
        if fx.two_d and fx.hardtanh_limit < 100 and hits == 0:
            print(f"make_fixtures.py: warning: {fx.name}: the hardtanh never saturates (raise its speed_gain)",
                  file=sys.stderr)
        test = json.loads(meta["selftest"])
        print(f"{fx.name}: {size} bytes, f32_error {test['f32_error']:.3g}"
              + "".join(f", {k} {test[k]:.3g}" for k in ("f32_attr_error", "f32_crossing_error") if k in test)
              + f", clamp hits {clamp_hits(meta)}" + (f", hardtanh hits {hits}" if fx.two_d else ""))
    print(f"{len(rows)} files, {sum(r[2] for r in rows)} bytes in {out}")
    if args.which == "committed":
        with open(os.path.join(out, "README.md"), "w", encoding="utf-8") as f:
            f.write(readme(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
