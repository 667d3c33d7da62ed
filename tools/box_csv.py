"""Read and write pedestrian box samples in the public PV-LSTM repository's CSV form.

The public code (vita-epfl/bounding-box-prediction) writes one sample per row with pandas
`to_csv(index=False)`: list cells hold the Python `str()` of the list, quoted. The csv module
with minimal quoting and '\\n' line ends writes the same bytes, so no pandas is needed.
"""
from __future__ import annotations

import ast
import csv
import json
import os
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Sequence

from report_md import root_dir

if TYPE_CHECKING:
    import argparse

    import numpy as np

# Order of the one-hot vectors: the public nuScenes preprocessor's attribute_mapping.
ATTRIBUTES: tuple[str, ...] = ("standing", "moving", "sitting_lying_down")
COLUMNS: tuple[str, ...] = ("ID", "scene", "frame", "bounding_box", "future_bounding_box",
                            "label", "future_label", "attribute", "future_attribute")


@dataclass
class Sample:
    """One pedestrian window: T_obs observed then T_pred future frames."""

    ped_id: str
    scene: str
    frames: list[int]
    boxes: list[list[float]]  # T_obs + T_pred boxes [x, y, z, w, h, d]
    attributes: list[str]     # one per box
    observe: int

    def row(self) -> list[str]:
        if not (len(self.frames) == len(self.boxes) == len(self.attributes)):
            raise ValueError(f"sample {self.ped_id}: frames, boxes and attributes differ in length")
        if unknown := set(self.attributes) - set(ATTRIBUTES):
            raise ValueError(f"unknown attribute {unknown.pop()!r}, expected one of {ATTRIBUTES}")
        t = self.observe
        # float() so that numpy scalars print as plain Python reprs, which round-trip.
        boxes = [[float(v) for v in b] for b in self.boxes]
        labels = [[int(a == b) for b in ATTRIBUTES] for a in self.attributes]
        return [self.ped_id, self.scene, str([int(f) for f in self.frames]), str(boxes[:t]), str(boxes[t:]),
                str(labels[:t]), str(labels[t:]), str(self.attributes[:t]), str(self.attributes[t:])]


def data_dir_option(p: argparse.ArgumentParser, name: str, what: str) -> None:
    """--data-dir for a data tool: $BBOXPRED_DATA/<name>, required when that is unset."""
    data = root_dir("BBOXPRED_DATA")
    p.add_argument("--data-dir", default=os.path.join(data, name) if data else None, required=not data,
                   help=f"{what} (default $BBOXPRED_DATA/{name}: %(default)s)")


def samples_dir(name: str) -> str:
    """Where the data tools write by default: $BBOXPRED_SAMPLES/<name>, else out/samples/<name>."""
    return os.path.join(root_dir("BBOXPRED_SAMPLES"), name)


def write_csvs(files: dict[str, tuple[Sequence[str], Iterable[Sequence[object]]]]) -> dict[str, int]:
    """Each path's rows under its header, as pandas' to_csv writes them; every file under a
    temporary name first, then all renamed, so that readers never see a half-written file
    or set. Returns the row counts."""
    tmps: list[tuple[str, str]] = []
    counts: dict[str, int] = {}
    try:
        for path, (header, rows) in files.items():
            tmps.append((f"{path}.tmp{os.getpid()}", path))
            with open(tmps[-1][0], "w", newline="") as f:
                w = csv.writer(f, lineterminator="\n")
                w.writerow(header)
                counts[path] = 0
                for row in rows:
                    w.writerow(row)
                    counts[path] += 1
        for tmp, path in tmps:
            os.replace(tmp, path)
    finally:
        for tmp, _ in tmps:
            if os.path.exists(tmp):
                os.remove(tmp)
    return counts


def write_csv(path: str, header: Sequence[str], rows: Iterable[Sequence[object]]) -> int:
    return write_csvs({path: (header, rows)})[path]


def write_samples(path: str, samples: Iterable[Sample]) -> int:
    return write_csv(path, COLUMNS, (s.row() for s in samples))


class NestingError(ValueError):
    """A list cell nested deeper than the parsers' recursion or stack allows."""


def _parse_list(cell: str) -> object:
    # The parsers recurse once per '[' (and literal_eval's once per unary operator): a
    # hostile cell of thousands raises RecursionError, or MemoryError when the parser's
    # stack overflows, neither of them a ValueError. Catching them (rather than scanning
    # every cell first) keeps the common case as fast as json.loads alone.
    try:
        return _parse_list_unguarded(cell)
    except (RecursionError, MemoryError):
        raise NestingError("lists or expressions nested too deep") from None


def _parse_list_unguarded(cell: str) -> object:
    # Numeric lists printed by Python are JSON except for inf/nan; json is ~10x faster
    # than literal_eval on large files.
    try:
        return json.loads(cell)
    except ValueError:
        pass
    try:
        return ast.literal_eval(cell)
    except (ValueError, SyntaxError):
        # Python prints non-finite floats as nan / inf, which neither parser takes; read
        # them, so that the caller can say which value is non-finite.
        return json.loads(re.sub(r"\bnan\b", "NaN", re.sub(r"\binf\b", "Infinity", cell)))


def read_columns(path: str, columns: Sequence[str], with_lines: bool = False) -> dict[str, list[object]]:
    """The named columns of a sample CSV, list cells parsed; with_lines adds "line", the
    file line each row ends on, for error messages."""
    csv.field_size_limit(1 << 30)
    out: dict[str, list[object]] = {c: [] for c in columns}
    lines: list[int] = []
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        missing = [c for c in columns if c not in (r.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing columns {missing}")
        twice = [c for c in columns if r.fieldnames.count(c) > 1]
        if twice:  # DictReader would keep the last silently; bboxpred's readers refuse it too
            raise ValueError(f"{path}: the header names column {twice[0]!r} more than once")
        for row in r:
            for c in columns:
                cell = row[c]
                if cell is None:
                    raise ValueError(f"{path}:{r.line_num}: row has fewer cells than the header")
                try:
                    out[c].append(_parse_list(cell) if cell[:1] == "[" else cell)
                except NestingError as e:
                    raise ValueError(f"{path}:{r.line_num}: column {c}: {e}") from None
                except (ValueError, SyntaxError):
                    raise ValueError(f"{path}:{r.line_num}: column {c}: cannot parse {cell[:40]!r}") from None
            lines.append(r.line_num)
    if with_lines:
        out["line"] = lines
    return out


def table_cell(path: str, line: int, col: str, cell: object, shape: tuple[int, int], hint: str,
               label: bool = False) -> np.ndarray:
    """One list cell as a float64 table of `shape`; label: at least shape[0] rows (cut to
    it), all in [0, 1]. ValueError naming the file's line otherwise."""
    import numpy as np  # the CSV helpers above need no numpy

    try:
        a = np.asarray(cell, dtype=np.float64)
    except (ValueError, TypeError):  # ragged lists, strings
        a = None
    if a is None or a.ndim != 2 or a.shape[1] != shape[1] or not (
            a.shape[0] >= shape[0] if label else a.shape[0] == shape[0]):
        got = "not a numeric table" if a is None else f"of shape {a.shape}"
        raise ValueError(f"{path}:{line}: column {col} is {got}, expected {shape}{hint}")
    a = a[:shape[0]]
    if not np.isfinite(a).all():
        raise ValueError(f"{path}:{line}: non-finite value in column {col}")
    if label and ((a < 0) | (a > 1)).any():
        raise ValueError(f"{path}:{line}: column {col} holds values outside [0, 1]")
    return a
