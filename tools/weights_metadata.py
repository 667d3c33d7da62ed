#!/usr/bin/python3
"""Edits the metadata of bboxpred weights files in place: sets keys, or replaces a
directory prefix in every value (a committed file must not name the machine's
directories: tests/check_paths.sh). The header is rewritten, the tensors' bytes copied,
the file replaced atomically; prints each file's old and new sha256.

    /usr/bin/python3 tools/weights_metadata.py --set fps=2.5 FILE...
    /usr/bin/python3 tools/weights_metadata.py --from DIR --to '$BBOXPRED_SAMPLES' FILE...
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


def edit(path: str, change) -> bool:
    """Applies change(metadata) -> new metadata to `path`; False when nothing changed."""
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    meta = header.get("__metadata__", {})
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
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return True


def relocate(path: str, old: str, new: str) -> bool:
    prefix, to = old.rstrip("/") + "/", new.rstrip("/") + "/"
    return edit(path, lambda meta: {k: v.replace(prefix, to) for k, v in meta.items()})


def set_keys(path: str, pairs: dict[str, str]) -> bool:
    return edit(path, lambda meta: {**meta, **pairs})


def parse_pair(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key or not value:
        raise argparse.ArgumentTypeError(f"'{text}' is not KEY=VALUE")
    return key, value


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
    for path in args.files:
        before = sha256(path)
        done = set_keys(path, dict(args.pairs)) if args.pairs else relocate(path, args.old, args.new)
        print(f"{path}: sha256 {before} -> {sha256(path)}" if done else f"{path}: unchanged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
