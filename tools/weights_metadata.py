#!/usr/bin/python3
"""Edits the metadata of bboxpred weights files in place: sets keys, or replaces a
directory prefix in every value (a committed file must not name the machine's
directories: tests/check_paths.sh). The header is rewritten, the tensors' bytes copied,
the file replaced atomically; prints each file's old and new sha256.

    [PYTHONPATH=<build>/python] /usr/bin/python3 tools/weights_metadata.py --set fps=2.5 FILE...
    /usr/bin/python3 tools/weights_metadata.py --from DIR --to '$BBOXPRED_SAMPLES' FILE...

The edited file is checked before it replaces FILE: loaded with the bboxpred module's
own loader when the module is importable, else by the rules of docs/weights-format.md
for the keys this tool knows (KEY_RULES). A file that is not safetensors, a missing
file and a result the check refuses are one error line each; FILE is then unchanged.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import struct
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from report_md import sha256  # noqa: E402
from safetensors_io import SafetensorsError, parse_header  # noqa: E402

MAX_STEPS = 1000  # the loader's Limits::maxSteps, of observe and predict
TASK_DIMS = {"3D_bounding_box": 6, "3D_bounding_box-attribute": 6, "2D_bounding_box-intention": 4}


class EditError(ValueError):
    """A file that cannot be edited, or an edit whose result would not load."""


def refused(path: str, why: str) -> EditError:
    return EditError(f"{path}: the edited file would not load, left unchanged: {why}")


def edit(path: str, change, check=None) -> bool:
    """Applies change(metadata) -> new metadata to `path`; False when nothing changed.
    check(candidate path), when given, runs on the rewritten file before it replaces
    `path` and raises to keep `path` as it was."""
    with open(path, "rb") as f:
        raw = f.read()
    try:  # the reference reader's checks: a clean error on a file that is no safetensors
        parse_header(raw)
    except SafetensorsError as e:
        raise EditError(f"{path}: not a safetensors file: {e}") from None
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    meta = header.get("__metadata__") or {}  # parse_header takes a null one too
    changed = change(dict(meta))
    if changed == meta:
        return False
    header["__metadata__"] = changed
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=".metadata-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(struct.pack("<Q", len(text)) + text + raw[8 + n:])
        os.chmod(tmp, os.stat(path).st_mode & 0o777)
        if check is not None:
            check(tmp)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return True


def relocate(path: str, old: str, new: str, check=None) -> bool:
    prefix, to = old.rstrip("/") + "/", new.rstrip("/") + "/"
    return edit(path, lambda meta: {k: v.replace(prefix, to) for k, v in meta.items()}, check)


def set_keys(path: str, pairs: dict[str, str], check=None) -> bool:
    return edit(path, lambda meta: {**meta, **pairs}, check)


def loader_check(path: str):
    """check() for edit: the candidate loads with bboxpred.PVLSTM.load (every key, the
    self-test recomputed), its messages naming `path` rather than the temporary."""
    import bboxpred

    def check(candidate: str) -> None:
        try:
            bboxpred.PVLSTM.load(candidate)
        except bboxpred.Error as e:
            why = str(e).replace(candidate, path)
            raise refused(path, why[len(path) + 2:] if why.startswith(path + ": ") else why) from None
    return check


def _positive(v: str) -> bool:
    # What the loader's std::stod takes, stricter (no spaces, sign, hex, inf or nan):
    # refusing a value the loader would take is safe, the reverse is not.
    return bool(re.fullmatch(r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?", v)) and 0 < float(v) < math.inf


def _steps(v: str) -> bool:
    return bool(re.fullmatch(r"\d+", v)) and 0 < int(v) <= MAX_STEPS


# docs/weights-format.md, per key: (the rule, what the loader wants, 2D only).
KEY_RULES = {
    "observe": (_steps, f"an integer in [1, {MAX_STEPS}]", False),
    "predict": (_steps, f"an integer in [1, {MAX_STEPS}]", False),
    "fps": (_positive, "a finite decimal > 0", False),
    "hardtanh_limit": (_positive, "a finite decimal > 0", True),
    "crossing_threshold": (lambda v: _positive(v) and float(v) < 1, "a decimal in (0, 1)", True),
    "image_size": (lambda v: len(v.split("x")) == 2 and all(map(_positive, v.split("x"))), "<W>x<H>", True),
    "clamp": (lambda v: v in ("reference", "none"), "reference or none", False),
    "decoder": (lambda v: v in ("last_velocity", "feedback"), "last_velocity or feedback", False),
    "input_frame": (lambda v: v in ("absolute", "last_observed"), "absolute or last_observed", False),
    "task": (lambda v: v in TASK_DIMS, " or ".join(TASK_DIMS), False),
    "box_dim": (lambda v: v in ("4", "6"), "4 or 6", False),
}


# Keys whose change the rules above cannot judge without the module: the self-test's
# prediction depends on the first six (a changed value fails the loader's self-test),
# and the last two are JSON documents only the loader validates.
NEEDS_LOADER = ("decoder", "clamp", "input_frame", "hardtanh_limit", "image_size", "predict",
                "selftest", "uncertainty")


def key_problem(meta: dict[str, str], dim: int | None) -> str | None:
    """What the loader would refuse in `meta` by KEY_RULES and the tensors' box
    dimension `dim` (None: unknown), or None."""
    for key, (ok, want, two_d) in KEY_RULES.items():
        if key not in meta:
            continue
        if not ok(meta[key]):
            return f"metadata '{key}' = {meta[key][:40]!r} is not {want}"
        if two_d and dim == 6:
            return f"metadata '{key}' belongs to the 2D task, but the tensors are 3D"
    stated = {"box_dim": meta.get("box_dim"), "task": str(TASK_DIMS.get(meta.get("task", "")))}
    for key, stated_dim in stated.items():  # the box dimension each key implies
        if key in meta and dim is not None and stated_dim != str(dim):
            return f"metadata '{key}' = {meta[key][:40]!r} disagrees with the {dim}-wide tensors"
    if meta.get("input_frame") == "last_observed" and dim == 4:
        return "metadata 'input_frame' = 'last_observed' is 3D only"
    return None


def key_check(path: str):
    """check() for edit without the module: key_problem on the candidate, and no change
    to a key of NEEDS_LOADER (stricter than the loader, never laxer)."""
    def check(candidate: str) -> None:
        with open(path, "rb") as f:  # still the original: the candidate has not replaced it
            original = parse_header(f.read())[1]
        with open(candidate, "rb") as f:
            header, meta, _ = parse_header(f.read())
        changed = [k for k in NEEDS_LOADER if meta.get(k) != original.get(k)]
        if changed:
            raise EditError(f"{path}: left unchanged: a change of metadata '{changed[0]}' needs the bboxpred "
                            "module's loader to check it (PYTHONPATH=<build>/python)")
        problem = key_problem(meta, header.get("fc_speed.weight", {}).get("shape", [None])[0])
        if problem:
            raise refused(path, problem)
    return check


def candidate_check(path: str):
    """The loader's check when the module is importable, else key_check."""
    try:
        import bboxpred  # noqa: F401
    except ImportError:
        return key_check(path)
    return loader_check(path)


def parse_pair(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key or not value:
        raise argparse.ArgumentTypeError(f"'{text}' is not KEY=VALUE")
    try:  # undecodable argv bytes arrive as lone surrogates, which no UTF-8 header holds
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise argparse.ArgumentTypeError(f"{text!r} is not valid UTF-8") from None
    return key, value


def edit_file(path: str, args: argparse.Namespace) -> str:
    """One file's edit, checked (candidate_check); the line to print."""
    before = sha256(path)
    check = candidate_check(path)
    if args.pairs:
        done = set_keys(path, dict(args.pairs), check)
    else:
        done = relocate(path, args.old, args.new, check)
    return f"{path}: sha256 {before} -> {sha256(path)}" if done else f"{path}: unchanged"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", dest="pairs", type=parse_pair, action="append", metavar="KEY=VALUE",
                   help="set a metadata key (repeatable)")
    p.add_argument("--from", dest="old", help="the directory prefix to replace")
    p.add_argument("--to", dest="new", help="its replacement, e.g. '$BBOXPRED_SAMPLES'")
    p.add_argument("files", nargs="+")
    args = p.parse_args(argv)
    if bool(args.pairs) == (args.old is not None) or (args.old is None) != (args.new is None):
        p.error("give --set KEY=VALUE, or --from DIR with --to TO")
    status = 0
    for path in args.files:  # each file on its own: one bad file leaves the others edited
        try:
            print(edit_file(path, args))
        except EditError as e:
            print(f"weights_metadata.py: error: {e}", file=sys.stderr)
            status = 1
        except OSError as e:
            print(f"weights_metadata.py: error: {path}: {e.strerror or e}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
