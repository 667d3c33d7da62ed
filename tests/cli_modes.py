#!/usr/bin/python3
"""Tests of `bboxpred evaluate` on K-mode predictions: cli_modes.py /path/to/bboxpred

tools/make_modes_fixture.py writes, into a temporary directory, tracks and K-mode
predictions CSVs (3D and 2D, with and without mode_probabilities, with and without
predicted_bounding_box, ties, probabilities that do not sum to 1, modes exactly at the
miss threshold, 1500 rows that span blocks) and the metrics tools/multimodal_ref.py
and tools/metrics_ref.py give them. Each case runs evaluate --json and compares every
expected number to 1e-9 relative, every count and name exactly, and checks that the
keys said absent are absent. The table's multimodal line and per-step columns are
checked against the same JSON; the single-mode figures must not change when
predicted_modes is beside predicted_bounding_box. Exit 77 (skipped) without numpy.
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

try:
    import numpy  # noqa: F401  (the fixture's generator needs it)
except ImportError:
    print("numpy not available: skipped")
    sys.exit(77)

BIN = Path(sys.argv[1]).resolve()
ROOT = Path(__file__).resolve().parent.parent
failures = 0
checks = 0


def check(ok: bool, what: str) -> None:
    global failures, checks
    checks += 1
    if not ok:
        failures += 1
        print(f"FAIL {what}")


def evaluate(cwd: Path, args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN), "evaluate", *args], capture_output=True, text=True, cwd=cwd)


def close(a, b) -> bool:
    return isinstance(a, (int, float)) and not isinstance(a, bool) and \
        abs(a - b) <= 1e-9 * max(abs(b), 1e-300) or (a == 0 and b == 0)


def compare(name: str, got, want, path: str = "") -> None:
    """Numbers to 1e-9 relative (lists entry by entry), the rest exactly."""
    if isinstance(want, dict):
        for k, v in want.items():
            if not isinstance(got, dict) or k not in got:
                check(False, f"{name}: no key {path}{k}")
                continue
            compare(name, got[k], v, f"{path}{k}.")
    elif isinstance(want, list):
        ok = isinstance(got, list) and len(got) == len(want)
        check(ok, f"{name}: {path[:-1]} has {len(got) if isinstance(got, list) else got!r} entries, expected {len(want)}")
        if ok:
            for i, (g, w) in enumerate(zip(got, want)):
                compare(name, g, w, f"{path}{i}.")
    elif isinstance(want, float):
        check(close(got, want), f"{name}: {path[:-1]} = {got!r}, expected {want!r}")
    else:
        check(got == want and type(got) is type(want), f"{name}: {path[:-1]} = {got!r}, expected {want!r}")


def absent(got: dict, key: str) -> bool:
    v = got
    for part in key.split("."):
        if not isinstance(v, dict) or part not in v:
            return True
        v = v[part]
    return False


def main() -> int:
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        gen = subprocess.run([sys.executable, str(ROOT / "tools/make_modes_fixture.py"), "--out", str(tmp)],
                             capture_output=True, text=True)
        if gen.returncode != 0:
            print(f"FAIL make_modes_fixture.py: {gen.stderr}")
            return 1
        cases = json.loads((tmp / "cases.json").read_text())
        check(len(cases) >= 10, f"{len(cases)} cases")
        outputs = {}
        for c in cases:
            r = evaluate(tmp, c["args"])
            check(r.returncode == 0, f"{c['name']}: exit {r.returncode}: {r.stderr[:300]}")
            if r.returncode != 0:
                continue
            got = json.loads(r.stdout)
            outputs[c["name"]] = got
            compare(c["name"], got, c["expected"])
            for key in c["absent"]:
                check(absent(got, key), f"{c['name']}: key {key} present, expected absent")

        # The single-mode figures are those of predicted_bounding_box alone: the same
        # run on a copy of the file without the K-mode columns gives the same numbers.
        with open(tmp / "modes_3d.csv", newline="") as f, open(tmp / "single_3d.csv", "w", newline="") as g:
            w = csv.writer(g)
            for row in csv.reader(f):
                w.writerow(row[:2])  # ID, predicted_bounding_box
        r = evaluate(tmp, ["--input", "tracks_3d.csv", "--predictions", "single_3d.csv", "--json", "--per-step"])
        check(r.returncode == 0, f"single_3d: exit {r.returncode}: {r.stderr[:300]}")
        if r.returncode == 0 and "3d_both" in outputs:
            single, both = json.loads(r.stdout), outputs["3d_both"]
            for key in ("ade", "fde", "aiou", "fiou", "size_error", "degenerate", "count"):
                check(single[key] == both[key], f"3d_both: {key} {both[key]!r}, alone {single[key]!r}")
            for key in ("displacement", "iou", "size_error"):
                check(single["per_step"][key] == both["per_step"][key], f"3d_both: per_step.{key} differs")
            check(absent(single, "min_ade") and absent(single, "multimodal_count") and absent(single, "per_step.min_ade"),
                  "single_3d: multimodal keys without predicted_modes")

        # The table: one multimodal line with the JSON's figures (4 decimals in 3D, 2 in
        # 2D), and the per-step columns.
        def table(name: str, args: list[str], digits: int, unit: str) -> None:
            r = evaluate(tmp, [a for a in args if a != "--json"])
            check(r.returncode == 0, f"{name} table: exit {r.returncode}: {r.stderr[:300]}")
            j = outputs.get(name)
            if r.returncode != 0 or j is None:
                return
            line = [x for x in r.stdout.splitlines() if x.startswith("multimodal: ")]
            check(len(line) == 1, f"{name} table: {len(line)} multimodal lines")
            if not line:
                return
            f = lambda v: f"{v:.{digits}f}"  # noqa: E731
            want = (f"multimodal: {j['modes']} modes, {j['k']} scored" +
                    (" (the most probable)" if "--k" in args else "") +
                    f", miss threshold {j['miss_threshold']!r} {unit}: minADE {f(j['min_ade'])}, minFDE {f(j['min_fde'])}, "
                    f"ADE of min-FDE {f(j['ade_of_min_fde'])}, miss rate {100 * j['miss_rate']:.1f} %, "
                    f"FDE miss rate {100 * j['miss_rate_fde']:.1f} %" +
                    (f", brier-minFDE {f(j['brier_min_fde'])}" if "brier_min_fde" in j else ""))
            check(line[0] == want, f"{name} table: {line[0]!r}, expected {want!r}")
            if "--per-step" in args:
                out = r.stdout.splitlines()
                head = [i for i, x in enumerate(out) if x.split()[:1] == ["step"]]
                check(len(head) == 1 and out[head[0]].split()[-2:] == ["minADE", "minFDE"], f"{name} table: per-step header")
                if head:
                    for t in range(j["horizon"]):
                        cells = out[head[0] + 1 + t].split()
                        check(cells[0] == str(t) and cells[-2:] == [f(j["per_step"]["min_ade"][t]), f(j["per_step"]["min_fde"][t])],
                              f"{name} table: step {t}: {cells}")
            if "ade" not in j:
                check("no single-mode figures" in r.stdout and
                      not any(x.split()[:2] in (["model", "ADE"], ["size", "error"]) for x in r.stdout.splitlines()),
                      f"{name} table: single-mode figures of K-mode predictions alone")

        by = {c["name"]: c for c in cases}
        table("3d_both", by["3d_both"]["args"], 4, "m")
        table("3d_only_k2", by["3d_only_k2"]["args"], 4, "m")
        table("3d_noprob", by["3d_noprob"]["args"], 4, "m")
        table("2d_both", by["2d_both"]["args"], 2, "px")

        # Things a wrong rule would change: k changes the figures, the threshold is
        # strict (the k = 1 case has tracks exactly at 2.0), the probabilities are not
        # renormalized (brier-minFDE differs from a renormalized one: checked by the
        # port's numbers above), and the batch mean drops the partial batch.
        if {"3d_only_k2", "3d_only_k4"} <= outputs.keys():
            check(outputs["3d_only_k2"]["min_ade"] > outputs["3d_only_k4"]["min_ade"], "k 2 scores worse than k 4")
        if "3d_both_h3_b10" in outputs:
            check(outputs["3d_both_h3_b10"]["multimodal_count"] == 30 and outputs["3d_both_h3_b10"]["dropped"] == 7,
                  "--batch-mean 10 of 37 tracks: 30 counted, 7 dropped")
        check(all(math.isfinite(v) for o in outputs.values() for k, v in o.items()
                  if isinstance(v, float)), "every figure finite")
    print(f"{checks} checks, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
