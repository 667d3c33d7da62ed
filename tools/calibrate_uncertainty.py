#!/usr/bin/python3
"""Fits a per-track, per-step, per-coordinate standard deviation of a weights file's
predictions on validation residuals, sigma[k, h, d] = a[h][d] + b[h][d] * speed_k, and
writes a copy of the file with it in the metadata key `uncertainty`.

    PYTHONPATH=<build>/python /usr/bin/python3 tools/calibrate_uncertainty.py \\
        WEIGHTS VALIDATION_CSV -o OUT [--folds 5] [--level 0.93] [--force] [--check]

The model, the fit (quantile regression of |residual| at --level, sigma = quantile / 2),
the metadata format and the targets --check tests: tools/README.md, "Calibrated
uncertainty", and docs/uncertainty.md. OUT is a byte-identical copy of WEIGHTS but for
that key, written atomically; it must not be WEIGHTS or VALIDATION_CSV (links included),
and an existing OUT needs --force.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import read_columns, table_cell  # noqa: E402
from report_md import same_file, table as md_table  # noqa: E402
from weights_metadata import EditError, edit  # noqa: E402

KEY = "uncertainty"
DEFAULT_LEVEL = 0.93
FLOOR = 1e-6          # a >= FLOOR x the mean |residual| of its (h, d)
BAND1 = (0.63, 0.78)  # share within +-1 sigma
BAND2 = 0.90          # share within +-2 sigma, at least


class InputError(ValueError):
    """A bad argument or input file, reported without a traceback."""


def observed_speed(obs: np.ndarray) -> np.ndarray:
    """[N]: the norm of the last observed step of the box centres (x, y, z for D = 6,
    x, y for D = 4), in the boxes' units per frame."""
    obs = np.asarray(obs, dtype=np.float64)
    centre = obs.shape[2] // 2
    return np.linalg.norm(obs[:, -1, :centre] - obs[:, -2, :centre], axis=1)


def read_tracks(path: str, observe: int, horizon: int, box_dim: int
                ) -> tuple[np.ndarray, np.ndarray, list[object], list[str]]:
    """obs [N, observe, D], future [N, horizon, D] (float64), one group key per row:
    (scene, ID) when the CSV has those columns, ID alone, else the row number (a
    pedestrian's windows stay in one cross-validation fold), and each row's "path:line"
    for error messages."""
    try:
        with open(path, newline="") as f:
            header = next(csv.reader(f), [])
        keys = [c for c in ("scene", "ID") if c in header]
        data = read_columns(path, ["bounding_box", "future_bounding_box", *keys], with_lines=True)
        if not data["line"]:
            raise InputError(f"{path}: no rows")
        obs, future = (np.stack([table_cell(path, line, col, cell, (steps, box_dim), " for this weights file")
                                 for line, cell in zip(data["line"], data[col])])
                       for col, steps in (("bounding_box", observe), ("future_bounding_box", horizon)))
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    except ValueError as e:
        raise InputError(str(e)) from None
    # The model reads float32: a finite float64 beyond its range would reach it as inf.
    big = np.flatnonzero((np.abs(obs) > np.finfo(np.float32).max).any(axis=(1, 2)))
    if big.size:
        raise InputError(f"{path}:{data['line'][big[0]]}: column bounding_box holds a value beyond "
                         "float32's range, which the model reads")
    groups = list(zip(*(data[k] for k in keys))) if keys else list(range(len(data["line"])))
    return obs, future, groups, [f"{path}:{line}" for line in data["line"]]


def assign_folds(groups: list[object], folds: int, seed: int = 0) -> np.ndarray:
    """[N] fold of each row: the sorted distinct groups, shuffled by `seed`, dealt out in
    turn, so that every fold holds whole groups and a rerun gives the same folds."""
    distinct = sorted(set(groups), key=repr)
    if folds < 2:
        raise InputError(f"--folds {folds}: at least 2")
    if len(distinct) < folds:
        raise InputError(f"{len(distinct)} tracks (groups) for {folds} folds")
    order = np.random.default_rng(seed).permutation(len(distinct))
    fold_of = {distinct[i]: j % folds for j, i in enumerate(order)}
    return np.array([fold_of[g] for g in groups], dtype=np.int64)


def quantile_line(y: np.ndarray, speed: np.ndarray, tau: float, floor: float) -> tuple[float, float]:
    """(a, b) minimising the pinball loss of y against a + b speed subject to a >= floor
    and b >= 0: the linear programme min tau 1'u + (1 - tau) 1'v subject to
    a + b speed + u - v = y, u, v >= 0, solved by HiGHS on y and speed divided by their
    mean absolute values (so that its absolute tolerances are relative ones)."""
    from scipy import sparse
    from scipy.optimize import linprog

    y = np.asarray(y, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    n = y.size
    if n == 0:
        raise InputError("no rows to fit")
    ys = float(np.mean(np.abs(y)))
    ss = float(np.mean(np.abs(speed)))
    if ys == 0.0:
        return floor, 0.0
    if ss == 0.0:  # no speed to regress on: the constant fit
        return quantile_constant(y, tau, floor), 0.0
    yn, sn = y / ys, speed / ss
    cost = np.concatenate([[0.0, 0.0], np.full(n, tau), np.full(n, 1.0 - tau)])
    eye = sparse.identity(n, format="csr")
    a_eq = sparse.hstack([sparse.csr_matrix(np.column_stack([np.ones(n), sn])), eye, -eye], format="csr")
    bounds = [(floor / ys, None), (0.0, None)] + [(0.0, None)] * (2 * n)
    res = linprog(cost, A_eq=a_eq, b_eq=yn, bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"quantile regression: HiGHS did not solve it ({res.message})")
    return max(float(res.x[0]) * ys, floor), max(float(res.x[1]) * ys / ss, 0.0)


def quantile_constant(y: np.ndarray, tau: float, floor: float) -> float:
    """The constant minimising the pinball loss subject to >= floor: the smallest y whose
    empirical distribution reaches tau (a minimiser; the loss is convex, so clipping it at
    the floor is the constrained one)."""
    return max(float(np.quantile(np.asarray(y, dtype=np.float64), tau, method="inverted_cdf")), floor)


def fit_sigma(absr: np.ndarray, speed: np.ndarray, tau: float, affine: bool = True
              ) -> tuple[np.ndarray, np.ndarray]:
    """a, b [H, D] of sigma = a + b speed = the tau quantile of |residual| / 2 (b = 0
    with affine=False: the constant per-step baseline). absr: [N, H, D]. The floor of a is
    FLOOR x the mean |residual| of its (h, d); where that is 0, of all; where all are, FLOOR."""
    _, horizon, dim = absr.shape
    scale, overall = absr.mean(axis=0), float(absr.mean())
    lo = FLOOR * np.where(scale > 0, scale, overall if overall > 0 else 1.0)
    a, b = np.zeros((horizon, dim)), np.zeros((horizon, dim))
    for h in range(horizon):
        for d in range(dim):
            y = absr[:, h, d]
            if affine:
                q_a, q_b = quantile_line(y, speed, tau, 2.0 * lo[h, d])
            else:
                q_a, q_b = quantile_constant(y, tau, 2.0 * lo[h, d]), 0.0
            a[h, d], b[h, d] = q_a / 2.0, q_b / 2.0
    return a, b


def sigma_of(a: np.ndarray, b: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """[N, H, D] = a + b speed_k."""
    return a[None] + b[None] * np.asarray(speed, dtype=np.float64)[:, None, None]


def cross_validate(absr: np.ndarray, speed: np.ndarray, fold: np.ndarray, tau: float) -> dict:
    """Every row's sigma from the fits on the other folds, affine and constant; per step:
    the shares within +-1 and +-2 sigma, and the mean sigma."""
    sig = {"affine": np.empty_like(absr), "constant": np.empty_like(absr)}
    for f in np.unique(fold):
        train, test = fold != f, fold == f
        for name, affine in (("affine", True), ("constant", False)):
            a, b = fit_sigma(absr[train], speed[train], tau, affine)
            sig[name][test] = sigma_of(a, b, speed[test])
    out = {"folds": int(np.unique(fold).size)}
    for name, s in sig.items():
        out[name] = {"sigma1": (absr <= s).mean(axis=(0, 2)), "sigma2": (absr <= 2.0 * s).mean(axis=(0, 2)),
                     "width": s.mean(axis=(0, 2))}
    return out


def _finite_list(x: np.ndarray) -> list:
    x = np.asarray(x, dtype=np.float64)
    if not np.isfinite(x).all():
        raise RuntimeError("a non-finite value in the fit")
    return x.tolist()


def uncertainty_value(a: np.ndarray, b: np.ndarray, rows: int, csv_path: str, cv: dict) -> str:
    """The metadata value (compact JSON) of the format docs/uncertainty.md describes."""
    if not ((a > 0).all() and (b >= 0).all()):
        raise RuntimeError("fit out of its constraints (a > 0, b >= 0)")
    af, co = cv["affine"], cv["constant"]
    value = {"version": 1, "model": "affine_speed", "distribution": "laplace", "a": _finite_list(a),
             "b": _finite_list(b), "fitted_on": {"rows": int(rows), "csv": os.path.basename(csv_path)},
             "coverage": {"folds": cv["folds"], "sigma1": _finite_list(af["sigma1"]),
                          "sigma2": _finite_list(af["sigma2"]), "width_affine": _finite_list(af["width"]),
                          "width_constant": _finite_list(co["width"])}}
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def band_misses(cv: dict) -> list[str]:
    """The steps (1-based) and bands the affine model's cross-validated coverage misses."""
    misses = []
    for h, (c1, c2) in enumerate(zip(cv["affine"]["sigma1"], cv["affine"]["sigma2"])):
        if not BAND1[0] <= c1 <= BAND1[1]:
            misses.append(f"step {h + 1}: +-1 sigma holds {c1:.3f}, outside [{BAND1[0]}, {BAND1[1]}]")
        if not c2 >= BAND2:
            misses.append(f"step {h + 1}: +-2 sigma holds {c2:.3f}, below {BAND2}")
    return misses


def table(cv: dict) -> str:
    af, co = cv["affine"], cv["constant"]
    columns = (af["sigma1"], af["sigma2"], co["sigma1"], co["sigma2"], af["width"], co["width"])

    def cells(step: object, s1: float, s2: float, c1: float, c2: float, wa: float, wc: float) -> list:
        return [step, *(f"{v:.3f}" for v in (s1, s2, c1, c2)), f"{wa:.6g}", f"{wc:.6g}",
                f"{wa / wc if wc > 0 else math.nan:.3f}"]
    rows = [cells(h + 1, *(c[h] for c in columns))
            + ["pass" if BAND1[0] <= af["sigma1"][h] <= BAND1[1] and af["sigma2"][h] >= BAND2 else "FAIL"]
            for h in range(af["sigma1"].size)]
    rows.append(cells("all", *(c.mean() for c in columns)) + [""])
    head = ["step", "+-1s", "+-2s", "const +-1s", "const +-2s", "mean s affine", "mean s const",
            "affine/const", "bands"]
    return "\n".join([f"cross-validated over {cv['folds']} folds of tracks; mean sigma over the tracks and "
                      "coordinates"] + md_table(head, rows, "r" * 8 + "l"))


def input_files(weights: str, csv_path: str) -> dict[str, str]:
    return {"weights file": weights, "validation CSV": csv_path}


def check_paths(inputs: dict[str, str], out: str, force: bool) -> None:
    """Refuses an OUT that is one of `inputs` ({what: path}), --force or not: replacing
    it would destroy the data the copy is made from. samefile compares device and
    inode, so a symlink or a hard link to an input is caught too."""
    for what, path in inputs.items():
        if same_file(path, out):
            raise InputError(f"-o {out} is the input {what}: write the copy to another path")
    if os.path.lexists(out) and not force:
        raise InputError(f"{out} exists: give --force to replace it")
    if os.path.isdir(out):
        raise InputError(f"{out} is a directory")


def write_copy(weights: str, out: str, value: str, force: bool, csv_path: str) -> None:
    """OUT = WEIGHTS with metadata `uncertainty` = value; atomic, the inputs untouched."""
    check_paths(input_files(weights, csv_path), out, force)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(out)), prefix=".calibrate-")
    os.close(fd)
    try:
        shutil.copy(weights, tmp)  # the bytes and the mode
        edit(tmp, lambda meta: {**meta, KEY: value})
        check_loads(tmp, out, csv_path)
        if force:
            os.replace(tmp, out)
        else:
            os.link(tmp, out)  # fails if OUT appeared meanwhile: never clobbered
    except FileExistsError:
        raise InputError(f"{out} exists: give --force to replace it") from None
    except EditError as e:  # WEIGHTS loaded, yet its header fails the reference reader's checks
        raise InputError(str(e).replace(tmp, weights)) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_loads(tmp: str, out: str, csv_path: str) -> None:
    """Loads the candidate OUT with bboxpred's own loader, which validates the
    uncertainty (finite, a > 0, b >= 0, at most 1e12, H steps of D) and the rest: the
    tool then never writes a file that `bboxpred predict` refuses, whatever the CSV."""
    import bboxpred

    try:
        bboxpred.PVLSTM.load(tmp)
    except bboxpred.Error as e:
        raise InputError(f"{csv_path}: the fit gives a file bboxpred's loader refuses, {out} not written: "
                         f"{str(e).replace(tmp, out)} (boxes far off their tracks in the CSV?)") from None


def predict_batch(model, obs: np.ndarray, labels: list[str]) -> np.ndarray:
    """The predicted boxes of float32 `obs`; a row the model refuses (say a velocity
    that overflows float32) is an InputError naming its label."""
    import bboxpred

    obs32 = obs.astype(np.float32)
    try:
        return np.asarray(model.predict(obs32)[0], dtype=np.float64)
    except bboxpred.Error as e:
        first = str(e)
    # Only on this error path: the rows one at a time, to name the line at fault.
    for k in range(obs32.shape[0]):
        try:
            model.predict(obs32[k:k + 1])
        except bboxpred.Error as e:
            raise InputError(f"{labels[k]}: the model refuses this row: {e}") from None
    raise InputError(f"{labels[0]}...: the model refuses these rows: {first}")


def residuals(model, obs: np.ndarray, future: np.ndarray, labels: list[str] | None = None,
              batch: int = 4096) -> np.ndarray:
    """true - predicted, [N, H, D] float64; predictions from float32 observed boxes.
    labels[i]: row i in error messages ("file:line"), else "row i"."""
    labels = labels or [f"row {i}" for i in range(obs.shape[0])]
    preds = [predict_batch(model, obs[i:i + batch], labels[i:i + batch]) for i in range(0, obs.shape[0], batch)]
    return future - np.concatenate(preds)


def load_model(weights: str):
    """WEIGHTS' PVLSTM; bboxpred is imported here, so that --help and the argument
    checks run without a build, and a missing module is one clear line."""
    try:
        import bboxpred
    except ImportError as e:
        raise InputError(f"cannot import the bboxpred module ({e}): set PYTHONPATH=<build>/python") from None
    try:
        return bboxpred.PVLSTM.load(weights)
    except bboxpred.Error as e:
        raise InputError(f"{weights}: {e}") from None


def fit(absr: np.ndarray, speed: np.ndarray, fold: np.ndarray, level: float, csv_path: str
        ) -> tuple[dict, str]:
    """The cross-validated coverage and the metadata value of the fit on every row. A
    fit that fails (HiGHS, a non-finite value from residuals near float64's range) is
    the CSV's fault: an InputError naming it."""
    with np.errstate(over="ignore"):  # the overflow is the finding, reported below
        total = absr.sum(axis=0)
    if not np.isfinite(total).all():
        raise InputError(f"{csv_path}: the |true - predicted| residuals add up beyond float64's range "
                         "(boxes far off their tracks?)")
    try:
        cv = cross_validate(absr, speed, fold, level)
        a, b = fit_sigma(absr, speed, level, affine=True)
        return cv, uncertainty_value(a, b, absr.shape[0], csv_path, cv)
    except RuntimeError as e:
        raise InputError(f"{csv_path}: {e}") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", help="bboxpred weights file (read only)")
    p.add_argument("csv", help="validation tracks CSV (bounding_box, future_bounding_box)")
    p.add_argument("-o", "--out", required=True, help="the copy with the uncertainty metadata")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds (default %(default)s)")
    p.add_argument("--level", type=float, default=DEFAULT_LEVEL,
                   help="quantile level tau of |residual| that 2 sigma is fitted to (default %(default)s)")
    p.add_argument("--force", action="store_true", help="replace an existing OUT")
    p.add_argument("--check", action="store_true", help="exit 1 when a coverage band is missed")
    args = p.parse_args(argv)
    try:
        if not 0.5 < args.level < 1.0:
            raise InputError(f"--level {args.level}: between 0.5 and 1")
        check_paths(input_files(args.weights, args.csv), args.out, args.force)
        model = load_model(args.weights)
        cfg = model.config
        obs, future, groups, labels = read_tracks(args.csv, cfg["observe"], cfg["horizon"], cfg["box_dim"])
        fold = assign_folds(groups, args.folds)
        absr = np.abs(residuals(model, obs, future, labels))
        speed = observed_speed(obs)
        print(f"{args.weights}: {obs.shape[0]} rows of {args.csv} ({len(set(groups))} tracks), "
              f"H = {cfg['horizon']}, D = {cfg['box_dim']}, level {args.level}; "
              f"observed speed mean {speed.mean():.4g}, max {speed.max():.4g} per frame")
        cv, value = fit(absr, speed, fold, args.level, args.csv)
        print(table(cv))
        misses = band_misses(cv)
        wa, wc = cv["affine"]["width"].mean(), cv["constant"]["width"].mean()
        print(f"affine sigma {'sharper' if wa < wc else 'NOT sharper'} than the constant one on average "
              f"({wa:.6g} vs {wc:.6g})")
        bands = f"+-1 sigma in [{BAND1[0]}, {BAND1[1]}], +-2 sigma >= {BAND2}"
        print(f"bands MISSED ({len(misses)}): {bands}" if misses else f"bands met at every step: {bands}")
        for m in misses:
            print(f"  {m}")
        write_copy(args.weights, args.out, value, args.force, args.csv)
        print(f"wrote {args.out} (metadata '{KEY}', {len(value)} characters)")
    except (InputError, OSError) as e:
        print(f"calibrate_uncertainty.py: error: {e}", file=sys.stderr)
        return 2
    return 1 if args.check and misses else 0


if __name__ == "__main__":
    sys.exit(main())
