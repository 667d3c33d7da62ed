#!/usr/bin/python3
"""Minimal safetensors reader and writer (F32, F64, F16, BF16) without the
`safetensors` package, which Debian 12 does not ship.

The writer follows the reference implementation's layout byte for byte:
8-byte little-endian header length, compact JSON header with `__metadata__`
first, header padded with spaces to a multiple of 8, tensors stored
contiguously, sorted by dtype (widest first, BF16 before F16) and then by name.
Metadata keys are written sorted so that equal inputs give equal files.

Run as a script to print the header of a file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import struct
import sys
from typing import Any, Mapping

import numpy as np

# name -> (little-endian storage dtype, rank in the reference implementation's
# Dtype enum, whose descending order decides the tensor order in the file)
_DTYPES: dict[str, tuple[np.dtype, int]] = {
    "F16": (np.dtype("<f2"), 0),
    "BF16": (np.dtype("<u2"), 1),
    "F32": (np.dtype("<f4"), 2),
    "F64": (np.dtype("<f8"), 3),
}
DTYPES = tuple(_DTYPES)

# The reference reader refuses larger headers.
MAX_HEADER_SIZE = 100_000_000
# The C++ loader refuses JSON (the header, the self-test, ...) nested deeper.
MAX_JSON_DEPTH = 16


class SafetensorsError(ValueError):
    pass


def _bf16_bits(a: np.ndarray) -> np.ndarray:
    """Round to bfloat16 (nearest, ties to even) and return the bit patterns."""
    a = np.asarray(a)
    shape = a.shape
    flat = a.reshape(-1)
    if flat.dtype == np.float64:
        # Going through float32 with plain rounding could round twice; rounding
        # to odd first keeps the final nearest-even rounding exact.
        f = flat.astype(np.float32)
        bits = f.view(np.uint32).copy()
        wide = f.astype(np.float64)
        fix = (wide != flat) & np.isfinite(flat) & ((bits & 1) == 0)
        too_far = np.abs(wide) > np.abs(flat)
        bits[fix & too_far] -= np.uint32(1)
        bits[fix & ~too_far] += np.uint32(1)
        f = bits.view(np.float32)
    else:
        f = flat.astype(np.float32)
    u = f.view(np.uint32).astype(np.uint64)
    rounded = (u + 0x7FFF + ((u >> 16) & 1)) >> 16
    # Rounding a NaN's payload could turn it into infinity; keep it a quiet NaN.
    quiet_nan = (u >> 16) | 0x40
    return np.where(np.isnan(f), quiet_nan, rounded).astype("<u2").reshape(shape)


def _as_numpy(t: Any) -> tuple[np.ndarray, str | None]:
    """Array and the dtype name it naturally maps to (None if unsupported)."""
    if type(t).__module__.split(".")[0] == "torch":
        import torch  # only needed when torch tensors are passed

        t = t.detach().cpu()
        if t.dtype == torch.bfloat16:
            return t.float().numpy(), "BF16"
        t = t.numpy()
    a = np.asarray(t)
    natural = None
    if a.dtype.kind == "f":
        natural = {2: "F16", 4: "F32", 8: "F64"}.get(a.dtype.itemsize)
    return a, natural


def encode(a: np.ndarray, dtype: str) -> bytes:
    """The little-endian, row-major bytes of `a` converted to `dtype`."""
    if dtype not in _DTYPES:
        raise SafetensorsError(f"unsupported dtype {dtype!r} (supported: {', '.join(DTYPES)})")
    if not np.issubdtype(np.asarray(a).dtype, np.floating):
        raise SafetensorsError(f"cannot store a {np.asarray(a).dtype} array as {dtype}")
    # Out-of-range values become infinities, as in every other converter;
    # callers that care check finiteness after the round trip.
    with np.errstate(over="ignore"):
        if dtype == "BF16":
            return np.ascontiguousarray(_bf16_bits(a)).tobytes()
        return np.ascontiguousarray(np.asarray(a).astype(_DTYPES[dtype][0])).tobytes()


def decode(data: bytes, dtype: str, shape: list[int] | tuple[int, ...]) -> np.ndarray:
    """Native-endian array from stored bytes; BF16 is widened (exactly) to float32."""
    store = _DTYPES[dtype][0]
    a = np.frombuffer(data, dtype=store).reshape(shape)
    if dtype == "BF16":
        return (a.reshape(-1).astype(np.uint32) << 16).view(np.float32).reshape(a.shape)
    return a.astype(store.newbyteorder("="))


def round_trip(a: Any, dtype: str) -> np.ndarray:
    """What `a` becomes once stored as `dtype` and read back, as float64."""
    arr, _ = _as_numpy(a)
    return decode(encode(arr, dtype), dtype, arr.shape).astype(np.float64)


def serialize(tensors: Mapping[str, Any], metadata: Mapping[str, str] | None = None,
              dtype: str | None = None) -> bytes:
    """The bytes of a safetensors file. `dtype` converts every tensor; without it
    each tensor keeps its own floating-point type."""
    entries = []
    for name, t in tensors.items():
        if not isinstance(name, str) or name == "__metadata__":
            raise SafetensorsError(f"invalid tensor name {name!r}")
        arr, natural = _as_numpy(t)
        target = dtype or natural
        if target is None:
            raise SafetensorsError(f"tensor {name!r}: unsupported dtype {arr.dtype}")
        if target not in _DTYPES:
            raise SafetensorsError(f"unsupported dtype {target!r} (supported: {', '.join(DTYPES)})")
        entries.append((-_DTYPES[target][1], name, target, arr))
    entries.sort(key=lambda e: (e[0], e[1]))

    header: dict[str, Any] = {}
    if metadata is not None:
        for k, v in metadata.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise SafetensorsError(f"metadata must map str to str, got {k!r}: {type(v).__name__}")
        header["__metadata__"] = {k: metadata[k] for k in sorted(metadata)}
    blobs = []
    offset = 0
    for _, name, target, arr in entries:
        blob = encode(arr, target)
        header[name] = {"dtype": target, "shape": [int(s) for s in arr.shape],
                        "data_offsets": [offset, offset + len(blob)]}
        offset += len(blob)
        blobs.append(blob)
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    raw = text.encode("utf-8")
    raw += b" " * (-len(raw) % 8)
    if len(raw) > MAX_HEADER_SIZE:
        raise SafetensorsError(f"header of {len(raw)} bytes exceeds {MAX_HEADER_SIZE}")
    return struct.pack("<Q", len(raw)) + raw + b"".join(blobs)


def save_file(tensors: Mapping[str, Any], path: str | os.PathLike,
              metadata: Mapping[str, str] | None = None, dtype: str | None = None) -> None:
    """Write atomically: readers never see a half-written file, and a failure
    leaves any previous file in place."""
    data = serialize(tensors, metadata, dtype)
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(directory, f".{os.path.basename(path)}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
    # os.open honours the umask, unlike tempfile's 0600 files.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise SafetensorsError(f"duplicate key {k!r} in header")
        out[k] = v
    return out


def loads_json(text: str, where: str, **kwargs: Any) -> Any:
    """json.loads(text), refusing nesting deeper than MAX_JSON_DEPTH as the C++ loader
    does, with its message: a hostile file of thousands of '[' otherwise escapes as
    Python's RecursionError, and a shallower one the parser takes would pass here but
    fail there. `where` ("header", "metadata 'selftest'") starts the messages."""
    deep = SafetensorsError(f"{where}: JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        value = json.loads(text, **kwargs)
    except RecursionError:
        raise deep from None
    except json.JSONDecodeError as e:
        raise SafetensorsError(f"{where} is not valid JSON: {e}") from None
    # Iterative, so that the check itself cannot recurse. As nlohmann's parser counts
    # for the C++ loader: the root is level 0, and every value (a scalar too) one level
    # below its container.
    stack = [(value, 0)]
    while stack:
        v, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise deep
        children = v.values() if isinstance(v, dict) else v if isinstance(v, list) else ()
        stack.extend((c, depth + 1) for c in children)
    return value


def parse_header(buf: bytes) -> tuple[dict[str, dict[str, Any]], dict[str, str], int]:
    """(tensor entries, metadata, start of the data area), validated the way the
    reference reader does."""
    if len(buf) < 8:
        raise SafetensorsError("file shorter than the 8-byte header length")
    (n,) = struct.unpack("<Q", buf[:8])
    if n > MAX_HEADER_SIZE:
        raise SafetensorsError(f"header length {n} exceeds {MAX_HEADER_SIZE}")
    if 8 + n > len(buf):
        raise SafetensorsError(f"header length {n} runs past the end of the file")
    try:
        text = buf[8:8 + n].decode("utf-8")
    except UnicodeDecodeError as e:
        raise SafetensorsError(f"header is not UTF-8: {e}") from None
    if not text.startswith("{"):
        raise SafetensorsError("header does not start with '{'")
    header = loads_json(text, "header", object_pairs_hook=_no_duplicates)
    if not isinstance(header, dict):
        raise SafetensorsError("header is not a JSON object")
    metadata = header.pop("__metadata__", None) or {}
    if not isinstance(metadata, dict) or not all(isinstance(v, str) for v in metadata.values()):
        raise SafetensorsError("__metadata__ must map strings to strings")

    data_len = len(buf) - 8 - n
    entries = []
    for name, info in header.items():
        if not isinstance(info, dict) or set(info) != {"dtype", "shape", "data_offsets"}:
            raise SafetensorsError(f"tensor {name!r}: entry must have exactly dtype, shape, data_offsets")
        dt, shape, offs = info["dtype"], info["shape"], info["data_offsets"]
        if dt not in _DTYPES:
            raise SafetensorsError(f"tensor {name!r}: unsupported dtype {dt!r}")
        if (not isinstance(shape, list)
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)):
            raise SafetensorsError(f"tensor {name!r}: invalid shape {shape!r}")
        if (not isinstance(offs, list) or len(offs) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) for o in offs)):
            raise SafetensorsError(f"tensor {name!r}: invalid data_offsets {offs!r}")
        entries.append((offs[0], offs[1], name, dt, shape))
    entries.sort()
    position = 0
    for begin, end, name, dt, shape in entries:
        if begin != position or end < begin:
            raise SafetensorsError(f"tensor {name!r}: data_offsets {[begin, end]} leave a gap or overlap")
        if end - begin != int(np.prod(shape, dtype=np.int64)) * _DTYPES[dt][0].itemsize:
            raise SafetensorsError(f"tensor {name!r}: {end - begin} bytes do not hold {dt} {shape}")
        position = end
    if position != data_len:
        raise SafetensorsError(f"tensor data covers {position} bytes but the file holds {data_len}")
    return header, metadata, 8 + n


def load_bytes(buf: bytes) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    header, metadata, start = parse_header(buf)
    tensors = {}
    for name, info in header.items():
        b, e = info["data_offsets"]
        tensors[name] = decode(buf[start + b:start + e], info["dtype"], info["shape"])
    return tensors, metadata


def read_header(path: str | os.PathLike) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """Tensor entries (dtype, shape, data_offsets) and metadata of a file."""
    with open(path, "rb") as f:
        return parse_header(f.read())[:2]


def load_file(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """(tensors, metadata). F16 loads as float16, BF16 as float32 (exact)."""
    with open(path, "rb") as f:
        return load_bytes(f.read())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Print the header (dtypes, shapes, metadata) of safetensors "
                                            "files (metadata values cut at 100 characters).")
    p.add_argument("files", nargs="+", help="safetensors files")
    args = p.parse_args(argv)
    status = 0
    for path in args.files:
        try:
            header, metadata = read_header(path)
        except (OSError, SafetensorsError) as e:
            print(f"{path}: error: {e}", file=sys.stderr)
            status = 1
            continue
        print(f"{path}:")
        for name, info in sorted(header.items(), key=lambda kv: kv[1]["data_offsets"]):
            print(f"  {name}: {info['dtype']} {info['shape']}")
        for k, v in metadata.items():
            print(f"  [{k}] {v if len(v) <= 100 else v[:97] + '...'}")
    return status


if __name__ == "__main__":
    sys.exit(main())
