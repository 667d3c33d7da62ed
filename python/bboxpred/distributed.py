"""Evaluation of a tracks CSV on a dask.distributed cluster (docs/distributed.md).

The CSV is cut into row ranges, one task each. A task runs ``bboxpred evaluate``'s own
engine (the command line's C++ code, compiled into this module) over its rows: it loads
the model from its path on the worker (never pickled), predicts, and fills the
accumulators of evaluate's metrics, which travel back as the library's state bytes.
The driver merges them in row order and finalizes them with evaluate's report, so the
result is the dict ``bboxpred evaluate --json`` prints, ``batch_mean`` included (each
task numbers its tracks by their row).

    python3 -m bboxpred.distributed --input CSV (--weights W | --baseline B |
        --predictions P) [--workers N] [--scheduler ADDRESS] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from . import _core

__all__ = ["evaluate_csv", "evaluate_rows", "main", "report"]

# Options of bboxpred evaluate, by their keyword names here.
_OPTIONS = ("horizon", "window", "attribute_target", "batch_mean", "crossing_threshold", "task", "double",
            "bf16", "int8", "kernel", "input_frame", "hardtanh_limit", "image_size", "strict", "no_self_test",
            "k", "miss_threshold")


def evaluate_rows(path: str, first_row: int, rows: int, *, _fault_marker: str | None = None,
                  **options: Any) -> bytes:
    """The part of rows [first_row, first_row + rows) of ``path``, as bytes for
    ``report``: what a task runs. options: as evaluate_csv's (a source among them)."""
    if _fault_marker is not None and not os.path.exists(_fault_marker):
        # Test hook: the first attempt dies with its worker process (never set otherwise).
        with open(_fault_marker, "w"):
            pass
        os._exit(70)
    return _core._evaluate_rows(path, first_row, rows, **options)


def _task(path: str, first_row: int, rows: int, fault_marker: str | None, options: dict[str, Any]):
    """A task: the part's bytes, or the message of a data error, returned rather than
    raised: Dask retries what raises, and a bad row fails the same way every time."""
    try:
        return evaluate_rows(path, first_row, rows, _fault_marker=fault_marker, **options)
    except _core.Error as e:
        return ("error", str(e))


def report(path: str, parts: list[bytes], per_step: bool = False, json_output: bool = True,
           **options: Any) -> str:
    """The parts merged in order and finalized: the JSON text (or the table) of
    ``bboxpred evaluate``."""
    return _core._evaluation_report(path, parts, per_step=per_step, json=json_output, **options)


def _client(scheduler: Any, workers: int, timeout: float):
    """The client (and the LocalCluster it made, to close); a scheduler that cannot be
    reached, or that has no worker within `timeout` seconds, is a bboxpred.Error."""
    from dask.distributed import Client, LocalCluster

    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster), cluster
    if isinstance(scheduler, Client):
        return scheduler, None
    try:
        client = Client(scheduler, timeout=timeout)
    except (OSError, ValueError, TypeError) as e:
        raise _core.Error(f"evaluate_csv: scheduler {scheduler!r}: {e}") from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError) as e:  # dask raises asyncio's / the builtin TimeoutError
        client.close()
        raise _core.Error(f"evaluate_csv: scheduler {scheduler!r} has no worker after {timeout:g} s") from e
    return client, None


def _plan(path: str, rows_per_task: int, options: dict[str, Any]) -> list[tuple[int, int]]:
    """The row ranges of the tasks, after the checks of the whole input that a task
    cannot make: the options (row 0 and the model are read once, here), the row counts."""
    if not isinstance(rows_per_task, int) or isinstance(rows_per_task, bool) or rows_per_task < 1:
        raise _core.Error(f"evaluate_csv: rows_per_task = {rows_per_task!r}: must be an int >= 1")
    batch = options.get("batch_mean")
    if batch is not None:
        _count(batch, "batch_mean", 1)
    # One pass over row 0 (of the input and of a predictions file) checks the options and
    # loads the model once; batch_mean aside, as one row cannot hold a whole batch.
    _core._evaluate_rows(path, 0, 1, **dict(options, batch_mean=None))
    rows = _core._count_rows(path)
    predictions = options.get("predictions")
    if predictions is not None:
        other = _core._count_rows(predictions)
        if other != rows:
            raise _core.Error(f"{os.fsdecode(predictions)}: {other} data rows, but {os.fsdecode(path)} has {rows} "
                              "(rows must match one to one)")
    if batch:  # no batch of --batch-mean spans two tasks
        rows_per_task = -(-rows_per_task // batch) * batch
    # The last range runs to the end (-1): it checks that a predictions file ends there too.
    return [(b, rows_per_task if b + rows_per_task < rows else -1) for b in range(0, rows, rows_per_task)]


def evaluate_csv(path: str, weights: str | None = None, baseline: str | None = None,
                 predictions: str | None = None, scheduler: Any = None, workers: int = 2,
                 rows_per_task: int = 4096, per_step: bool = False, retries: int = 2,
                 timeout: float = 60.0, **options: Any) -> dict[str, Any]:
    """The dict of ``bboxpred evaluate --json`` for the tracks CSV ``path`` against one of
    ``weights``, ``baseline`` or ``predictions``, computed on a dask.distributed cluster.

    scheduler: None (a LocalCluster of ``workers`` processes, closed afterwards), a
    scheduler address, or a ``dask.distributed.Client``. rows_per_task: rows per task
    (rounded up to a multiple of batch_mean). retries: how often a task that raised is
    run again (a task whose worker dies is rerun on another in any case; a data error
    is raised at once). timeout: seconds to reach a scheduler and to wait for its
    first worker. options:
    evaluate's options by keyword (horizon, window, attribute_target, batch_mean,
    crossing_threshold, k, miss_threshold, and for weights task, double, bf16, int8,
    kernel, input_frame, hardtanh_limit, image_size, strict, no_self_test). Errors of
    the data and the options raise bboxpred.Error before any task runs, where they can
    be seen on the whole input, else from the task that meets them.
    """
    return json.loads(_evaluate(path, weights, baseline, predictions, scheduler, workers, rows_per_task,
                                per_step, retries, True, timeout=timeout, **options))


def _count(value: Any, name: str, least: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < least:
        raise _core.Error(f"evaluate_csv: {name} = {value!r}: must be an int >= {least}")
    return value


def _evaluate(path, weights, baseline, predictions, scheduler, workers, rows_per_task, per_step, retries,
              json_output, _fault_marker=None, timeout=60.0, **options) -> str:
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"evaluate_csv: unknown option(s) {', '.join(unknown)}")
    _count(workers, "workers", 1)
    _count(retries, "retries", 0)
    # The tasks get absolute paths (a worker's working directory may not be the
    # driver's); the report names the files as they were given, as evaluate does.
    given = dict(options, weights=weights, baseline=baseline, predictions=predictions)
    shown_path = path
    path, weights, predictions = (None if p is None else os.path.abspath(p) for p in (path, weights, predictions))
    options = dict(options, weights=weights, baseline=baseline, predictions=predictions)
    ranges = _plan(path, rows_per_task, options)
    client, cluster = _client(scheduler, workers, timeout)
    try:
        futures = client.map(lambda r: _task(path, r[0], r[1], _fault_marker, options), ranges, pure=False,
                             retries=retries)
        parts = client.gather(futures)
    finally:
        if client is not scheduler:  # a client the caller passed stays open
            client.close()
        if cluster is not None:
            cluster.close()
    for p in parts:
        if isinstance(p, tuple):
            raise _core.Error(p[1])
    return report(shown_path, parts, per_step=per_step, json_output=json_output, **given)



def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python3 -m bboxpred.distributed",
                                description="bboxpred evaluate on a dask.distributed cluster: the same output")
    p.add_argument("--input", required=True, help="tracks CSV (bboxpred evaluate --input)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--weights", help="a weights file, loaded on each worker")
    src.add_argument("--baseline", choices=("zero-velocity", "constant-velocity"))
    src.add_argument("--predictions", help="a predictions CSV, one row per input row")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (without --scheduler)")
    p.add_argument("--scheduler", help="address of a running scheduler, e.g. tcp://host:8786")
    p.add_argument("--rows-per-task", type=int, default=4096)
    p.add_argument("--json", action="store_true", help="one JSON object, as bboxpred evaluate --json")
    p.add_argument("--per-step", action="store_true")
    for flag, kind in (("--batch-mean", int), ("--horizon", int), ("--window", int), ("--k", int),
                       ("--attribute-target", str), ("--crossing-threshold", float), ("--miss-threshold", float),
                       ("--task", str), ("--kernel", str), ("--input-frame", str), ("--hardtanh-limit", float),
                       ("--image-size", str)):
        p.add_argument(flag, type=kind, help="as bboxpred evaluate's")
    for flag in ("--double", "--bf16", "--int8", "--strict", "--no-self-test"):
        p.add_argument(flag, action="store_true", default=None, help="as bboxpred evaluate's")
    return p


def main(argv: list[str] | None = None) -> int:
    a = vars(_parser().parse_args(argv))
    fixed = {k: a.pop(k) for k in ("input", "weights", "baseline", "predictions", "scheduler", "workers",
                                   "rows_per_task", "per_step", "json")}
    options = {k: v for k, v in a.items() if v is not None}
    try:
        text = _evaluate(fixed["input"], fixed["weights"], fixed["baseline"], fixed["predictions"],
                         fixed["scheduler"], fixed["workers"], fixed["rows_per_task"], fixed["per_step"], 2,
                         fixed["json"], **options)
    except _core.Error as e:
        print(f"python3 -m bboxpred.distributed: error: {e}", file=sys.stderr)
        return 1
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
