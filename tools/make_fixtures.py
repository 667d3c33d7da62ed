#!/usr/bin/python3
"""Write the golden weights files of the C++ parity tests.

Each fixture is a PV-LSTM with PyTorch's default initialisation under a seed
derived from its name, written by export_weights.export() with a self-test of
5 tracks. Two sets:

  --set committed   a small covering set, written to tests/fixtures/ (with its
                    README.md); keep it under about 6 MB
  --set full        the product of the configurations, hidden size 512
                    included, for the live tests of a build directory (--out)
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
import pvlstm_torch  # noqa: E402
import safetensors_io  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMITTED_DIR = os.path.join(ROOT, "tests", "fixtures")
SELFTEST_COUNT = 5
# Tensors a public checkpoint holds but the 3D task never reads.
UNUSED = ("crossing_decoder.", "fc_crossing.")
ATTRIBUTE = ("attrib_decoder.", "pos_embedding.", "fc_attrib.")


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
    # "all": every tensor of the public module; "used": without crossing_*;
    # "minimal": only what the task reads.
    tensors: str = "all"

    @property
    def name(self) -> str:
        parts = [f"h{self.hidden}", f"o{self.observe}p{self.predict}"]
        if self.attribute:
            parts.append("attr")
        parts.append({"last_velocity": "last", "feedback": "feedback"}[self.decoder])
        if self.plstm:
            parts.append("plstm")
        if self.dtype != "F32":
            parts.append(self.dtype.lower())
        if self.clamp != "reference":
            parts.append("noclamp")
        if self.input_frame != "absolute":
            parts.append("relative")
        if self.tensors != "all":
            parts.append(self.tensors)
        return "_".join(parts) + ".safetensors"

    @property
    def task(self) -> str:
        return "3D_bounding_box-attribute" if self.attribute else "3D_bounding_box"

    @property
    def seed(self) -> int:
        # From the name, so that adding a fixture never changes the others.
        return zlib.crc32(self.name.encode()) & 0x7FFFFFFF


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
    ]


def full_set() -> list[Fixture]:
    out = []
    horizons = ((4, 4), (15, 60))
    for hidden, (o, p), attr, dec, plstm in itertools.product(
            (96, 100), horizons, (False, True), pvlstm_torch.DECODERS, (False, True)):
        out.append(Fixture(hidden, o, p, attr, dec, plstm))
    for hidden, (o, p), attr, dtype in itertools.product((96, 100), horizons, (False, True),
                                                         ("F64", "F16", "BF16")):
        out.append(Fixture(hidden, o, p, attr, "last_velocity", dtype=dtype))
    for hidden, (o, p), attr in itertools.product((96, 100), horizons, (False, True)):
        out.append(Fixture(hidden, o, p, attr, "feedback", clamp="none"))
        out.append(Fixture(hidden, o, p, attr, "last_velocity", tensors="minimal"))
        out.append(Fixture(hidden, o, p, attr, "feedback", input_frame="last_observed"))
    for dec in pvlstm_torch.DECODERS:
        out.append(Fixture(512, 4, 4, True, dec))
        out.append(Fixture(512, 15, 60, False, dec))
    out.append(Fixture(512, 15, 60, True, "last_velocity"))
    return out


def selftest_seed(fx: Fixture, state: dict[str, torch.Tensor], tries: int = 64) -> int:
    """The first self-test seed from fx.seed on whose tracks the clamp matters:
    random weights drift the edge tracks inward as often as outward, so a fixed
    seed would leave the clamp untested in many files."""
    stored = {k: safetensors_io.round_trip(v, fx.dtype) for k, v in state.items()}
    model = pvlstm_torch.model_from_tensors(stored, torch.float64, fx.attribute)
    for seed in range(fx.seed, fx.seed + tries):
        observed = export_weights.synthetic_tracks(SELFTEST_COUNT, fx.observe, seed)
        # The unclamped boxes tell both whether a clamp would bite and, for a
        # clamp-free fixture, whether leaving it out is visible.
        boxes, _ = pvlstm_torch.predict_boxes(model, observed, fx.predict, fx.decoder, False, clamp=False)
        if (boxes[..., :2].abs() > pvlstm_torch.CLAMP_LIMIT).any():
            return seed
    return fx.seed


def write(fx: Fixture, directory: str) -> dict[str, str]:
    torch.manual_seed(fx.seed)
    state = pvlstm_torch.PVLSTM(fx.hidden, plstm=fx.plstm).state_dict()
    drop: tuple[str, ...] = ()
    if fx.tensors in ("used", "minimal"):
        drop += UNUSED
    if fx.tensors == "minimal" and not fx.attribute:
        drop += ATTRIBUTE
    state = {k: v for k, v in state.items() if not k.startswith(drop)}
    test_seed = selftest_seed(fx, state)
    source = (f"random weights: PyTorch default initialisation of the PV-LSTM module after "
              f"torch.manual_seed({fx.seed}), torch {torch.__version__}; self-test seed {test_seed}")
    return export_weights.export(
        state, os.path.join(directory, fx.name), fx.task, fx.observe, fx.predict, decoder=fx.decoder,
        clamp=fx.clamp, dtype=fx.dtype, selftest_count=SELFTEST_COUNT, seed=test_seed, input_frame=fx.input_frame,
        extra_metadata={"producer": "bboxpred tools/make_fixtures.py", "source": source,
                        "training": "none (test fixture)"})


def clamp_hits(metadata: dict[str, str]) -> int:
    """Predicted x or y values on or beyond the clamp limit."""
    test = json.loads(metadata["selftest"])
    return sum(abs(v) >= pvlstm_torch.CLAMP_LIMIT
               for track in test["predicted"] for box in track for v in box[:2])


def readme(rows: list[tuple[Fixture, dict[str, str], int]]) -> str:
    lines = [
        "# Parity-test fixtures",
        "",
        "Golden bboxpred weights files (docs/weights-format.md) for the C++ parity tests. Each",
        "holds a PV-LSTM with **random weights** (PyTorch's default initialisation, seeded from",
        "the file name; no training, no data) and a self-test: 5 synthetic pedestrian tracks",
        "(the last walking outward near x = 99.5 m, the one before near x = -99.5 m, to reach",
        "the [-100, 100] clamp) with the boxes, and attribute probabilities, that PyTorch predicts",
        "for them in float64 from the weights as stored. `f32_error` is the largest absolute",
        "difference of PyTorch's float32 forward from that run.",
        "",
        "They were written by tools/export_weights.py (through tools/make_fixtures.py) and",
        "checked by tools/check_selftest.py. Regenerate them from the repository root with:",
        "",
        "    /usr/bin/python3 tools/make_fixtures.py --set committed",
        "",
        "and check them with:",
        "",
        "    /usr/bin/python3 tools/check_selftest.py tests/fixtures/*.safetensors",
        "",
        "Tensors: `all` is every tensor of the public module (crossing head included, as in a",
        "public checkpoint); `used` leaves out `crossing_decoder.*` and `fc_crossing.*`;",
        "`minimal` also leaves out the attribute head of a non-attribute model. P-LSTM files",
        "have no `pos_encoder.*` tensors. Clamp hits: predicted x or y values at +-100 or beyond",
        "(beyond only with clamp `none`). Random weights drift the edge tracks inward as often as",
        "outward, so the self-test seed of each file is the first from the file's seed whose",
        "tracks reach the limit; 0 hits means none of the 64 seeds tried did. Input frame",
        "`last_observed` (name part `relative`): the network sees each track relative to its",
        "last observed centre (metadata `input_frame`), so its clamp, applied in that frame,",
        "does not bite.",
        "",
        "| file | hidden | observe/predict | task | decoder | P-LSTM | dtype | clamp | input frame | tensors "
        "| bytes | f32_error | f32_attr_error | clamp hits |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for fx, meta, size in rows:
        test = json.loads(meta["selftest"])
        attr_err = f"{test['f32_attr_error']:.3g}" if "f32_attr_error" in test else "-"
        lines.append(f"| `{fx.name}` | {fx.hidden} | {fx.observe}/{fx.predict} | {fx.task} | {fx.decoder} "
                     f"| {'yes' if fx.plstm else 'no'} | {fx.dtype} | {fx.clamp} | {fx.input_frame} | {fx.tensors} | {size} "
                     f"| {test['f32_error']:.3g} | {attr_err} | {clamp_hits(meta)} |")
    total = sum(size for _, _, size in rows)
    lines += ["", f"Total: {total} bytes.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", choices=("committed", "full"), required=True, dest="which")
    p.add_argument("--out", help=f"output directory (default for --set committed: {COMMITTED_DIR})")
    p.add_argument("--list", action="store_true", help="print the file names and exit")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    fixtures = committed_set() if args.which == "committed" else full_set()
    if args.list:
        print("\n".join(fx.name for fx in fixtures))
        return 0
    if args.which == "full" and not args.out:
        p.error("--set full needs --out DIR")
    out = args.out or COMMITTED_DIR
    os.makedirs(out, exist_ok=True)
    rows = []
    for fx in fixtures:
        meta = write(fx, out)
        size = os.path.getsize(os.path.join(out, fx.name))
        rows.append((fx, meta, size))
        test = json.loads(meta["selftest"])
        print(f"{fx.name}: {size} bytes, f32_error {test['f32_error']:.3g}"
              + (f", f32_attr_error {test['f32_attr_error']:.3g}" if "f32_attr_error" in test else "")
              + f", clamp hits {clamp_hits(meta)}")
    total = sum(r[2] for r in rows)
    print(f"{len(rows)} files, {total} bytes in {out}")
    if args.which == "committed":
        with open(os.path.join(out, "README.md"), "w", encoding="utf-8") as f:
            f.write(readme(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
