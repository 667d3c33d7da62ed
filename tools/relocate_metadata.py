#!/usr/bin/python3
"""Replaces a directory prefix in the metadata of bboxpred weights files, in place.

    /usr/bin/python3 tools/relocate_metadata.py --from DIR --to '$BBOXPRED_SAMPLES' FILE...

Free-text metadata (`training`, `source`) may quote the command a file was trained
with, data paths included; a file committed to the repository must not name the
directories of the machine it was made on (tests/check_paths.sh). Every metadata value
has DIR/ replaced by TO/; the tensors' bytes and every other key are unchanged (the
header is rewritten, the data section copied), and the file is replaced atomically.
Prints each file's old and new sha256.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import struct
import sys
import tempfile


def relocate(path: str, old: str, new: str) -> bool:
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    meta = header.get("__metadata__", {})
    changed = {k: v.replace(old.rstrip("/") + "/", new.rstrip("/") + "/") for k, v in meta.items()}
    if changed == meta:
        return False
    header["__metadata__"] = changed
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=".relocate-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(struct.pack("<Q", len(text)) + text + raw[8 + n:])
        os.chmod(tmp, os.stat(path).st_mode & 0o777)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--from", dest="old", required=True, help="the directory prefix to replace")
    p.add_argument("--to", dest="new", required=True, help="its replacement, e.g. '$BBOXPRED_SAMPLES'")
    p.add_argument("files", nargs="+")
    args = p.parse_args(argv)
    for path in args.files:
        before = hashlib.sha256(open(path, "rb").read()).hexdigest()
        if relocate(path, args.old, args.new):
            after = hashlib.sha256(open(path, "rb").read()).hexdigest()
            print(f"{path}: sha256 {before} -> {after}")
        else:
            print(f"{path}: no metadata value holds {args.old}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
