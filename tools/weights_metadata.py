#!/usr/bin/python3
"""Edits the metadata of bboxpred weights files in place: sets keys, or replaces a
directory prefix in every value (a committed file must not name the machine's
directories: tests/check_paths.sh). The header is rewritten, the tensors' bytes copied,
the file replaced atomically; prints each file's old and new sha256.

    PYTHONPATH=<build>/python /usr/bin/python3 tools/weights_metadata.py --set fps=2.5 FILE...
    PYTHONPATH=<build>/python /usr/bin/python3 tools/weights_metadata.py --from DIR --to '$BBOXPRED_SAMPLES' FILE...

The edited file is checked before it replaces FILE: it must load with the bboxpred
module's own loader, so the module must be importable. A file that is not safetensors, a
missing file and a result the loader refuses are one error line each; FILE is then
unchanged.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from report_md import sha256  # noqa: E402
from safetensors_io import SafetensorsError, parse_header  # noqa: E402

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
    """check() for edit: the candidate must load with bboxpred.PVLSTM.load (every key, the
    self-test recomputed). The loader alone decides, so this tool keeps no copy of its
    rules; messages name `path` rather than the temporary."""
    def check(candidate: str) -> None:
        try:
            import bboxpred
        except ImportError:
            raise EditError(f"{path}: left unchanged: the bboxpred module checks the edited file, and it is "
                            "not importable (PYTHONPATH=<build>/python)") from None
        try:
            bboxpred.PVLSTM.load(candidate)
        except bboxpred.Error as e:
            why = str(e).replace(candidate, path)
            raise refused(path, why[len(path) + 2:] if why.startswith(path + ": ") else why) from None
    return check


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
    """One file's edit, checked by the loader (loader_check); the line to print."""
    before = sha256(path)
    check = loader_check(path)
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
