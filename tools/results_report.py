#!/usr/bin/python3
"""Write docs/results.md and its plots from the `bboxpred evaluate --json --per-step`
outputs that scripts/results.sh lists in its manifest: one tab-separated line per set and
model, with its status (ok | missing | skipped), JSON file (ok) or weights path, and
command. Every number comes from those JSON files, the weights files' metadata or the
test CSVs' label columns; only the paper's numbers (PAPER_*) are quoted.

Sets: SETS; loso_<scene>, the leave-one-scene-out fold testing on <scene>, models
loso-<recipe>[-h<H>] beside the baselines (their figures must agree with train.py's test
evaluation, in their metadata); JAAD_SETS, the JAAD validation CSV pooled and as the public test.py's
per-batch means. The later recipes (LOSO_LATER), JAAD and the shipped models' calibrated
uncertainty (metadata `uncertainty`, judged against targets.toml's bands) have sections
between markers that --splice-loso, --splice-jaad and --splice-uncertainty replace alone.
Paths are shown as report_md.shown_path does, never as this machine's absolute paths.

Example:
  /usr/bin/python3 tools/results_report.py --manifest build/results/manifest.tsv \\
      --md docs/results.md --command "scripts/results.sh"
"""
from __future__ import annotations

import argparse
import csv
import datetime as dt
import functools
import glob
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import read_columns  # noqa: E402
from report_md import (ROOT, finish_figure, first_line, num as fmt, pct as pct1, read_lines,  # noqa: E402
                       replace_block, save_figure, sha256, shown_command, shown_path, sig, span, step_ranges, table,
                       under, write_lines_atomic)
import report_md  # noqa: E402
from safetensors_io import read_header  # noqa: E402

PATHS_LINE = ("Paths: relative to the repository's root, or `$BBOXPRED_SAMPLES/…` (the sample CSVs of "
              "`tools/ethucy_to_csv.py` and `tools/synth_jta.py`) and `$BBOXPRED_RUNS/…` (the run "
              "directories of `tools/train.py`) for files under the directories those variables "
              "named (tools/README.md).")


@dataclass(frozen=True)
class SetInfo:
    title: str
    fps: float
    about: str


SETS: dict[str, SetInfo] = {
    "ethucy_8x12": SetInfo(
        "ETH/UCY, observe 8 / predict 12", 2.5,
        "ETH/UCY ground-plane tracks lifted to 3D boxes of a fixed size (`tools/ethucy_to_csv.py`); "
        "temporal split inside every scene (test = the end of each file's frame range, "
        "`tools/ethucy_to_csv.py --holdout`), so the "
        "test pedestrians walk the scenes seen in training: not the leave-one-scene-out protocol "
        "of the trajectory-forecasting literature, and not comparable with it. Action labels are "
        "speed thresholds (moving / standing). This is the history of the model shipped before the "
        "leave-one-scene-out protocol, kept as `weights/previous/pvlstm_ethucy_8x12_temporal.safetensors`: "
        "the file shipped now trained on every window of every provided scene, these test windows included, "
        "so it is not scored here (the section above judges its recipe)."),
    "synth_15x15": SetInfo(
        "Synthetic JTA-like, observe 15 / predict 15", 30.0,
        "Seeded synthetic stick-figure pedestrians seen by a static 30 fps camera, JTA-padded "
        "joint boxes (`tools/synth_jta.py`), separate scenes per split; the shape of the paper's "
        "JTA 0.5 s setting, not its data. Action labels: standing / moving / sitting."),
    "synth_15x60": SetInfo(
        "Synthetic JTA-like, observe 15 / predict 60", 30.0,
        "As the 15 x 15 set, windows of 15 + 60 frames (stride 10): the shape of the paper's "
        "JTA 2 s setting."),
}
MODELS: dict[str, str] = {
    "zero-velocity": "Zero-Vel",
    "constant-velocity": "Constant velocity",
    "plstm": "P-LSTM",
    "pvlstm": "PV-LSTM",
    # Ablations: the paper's single-task setting (beside P-LSTM), train.py --augment runs
    # (label() adds the ranges), the file shipped before a longer (re)training.
    "pvlstm-single": "PV-LSTM, no attribute head",
    "pvlstm-augmented": "PV-LSTM, augmented",
    "pvlstm-augmented-light": "PV-LSTM, lightly augmented",
    "pvlstm-earlier": "PV-LSTM, earlier run",
}
AUGMENTED = ("pvlstm-augmented", "pvlstm-augmented-light")

# Leave one scene out: the test scenes of tools/ethucy_to_csv.py --protocol loso, and the
# recipes scripts/loso_train.sh trains on each fold (with the train.py options that make them).
LOSO_SCENES: tuple[str, ...] = ("eth", "hotel", "univ", "zara1")
LO, AUG = {"input_frame": "last_observed"}, {"input_frame": "last_observed", "augment": True, "early_stop": 15}
LOSO_RECIPES: dict[str, tuple[str, dict[str, Any]]] = {
    "absolute": ("A: absolute input frame (the earlier recipe)", {"input_frame": "absolute", "augment": False}),
    "last_observed": ("B: last observed frame (`--input-frame last_observed`)", {**LO, "augment": False}),
    "last_observed_aug": ("C: last observed frame + rotation / reflection (`--augment --augment-reflect`)",
                          {**LO, "augment": True, "early_stop": 4}),
    "absolute_aug": ("D: absolute frame + rotation / reflection / shift (`--augment --augment-reflect`)",
                     {"input_frame": "absolute", "augment": True}),
    "last_observed_aug_patient": ("E: C with `--early-stop 15` (train.py's default patience)",
                                  {**AUG, "augment_scale": False}),
}
# Recipes trained after the comparison (scripts/loso_train.sh F and G): their own block, so
# that a run with their fold models alone adds them without dropping the earlier rows.
LOSO_LATER: dict[str, tuple[str, dict[str, Any]]] = {
    "last_observed_aug_scale": ("F: E + scale augmentation (`--augment-scale 0.2`: each track's ground "
                                "displacements and box sizes scaled by a factor in [0.8, 1.2])",
                                {**AUG, "augment_scale": 0.2}),
    "last_observed_aug_scale_wide": ("G: F with `--augment-scale 0.5` (factors in [0.5, 1.5])",
                                     {**AUG, "augment_scale": 0.5}),
}
ALL_LOSO_RECIPES = {**LOSO_RECIPES, **LOSO_LATER}
LOSO_BASELINES = ("zero-velocity", "constant-velocity")
# bboxpred and train.py evaluate the same float32 model: they agree to rounding.
LOSO_AGREEMENT = 1e-3
# (name, True when lower is better)
METRICS: tuple[tuple[str, bool], ...] = (("ade", True), ("fde", True), ("aiou", False), ("fiou", False))

# The paper's tables "JTA" and "NuScenes" (docs/reference-semantics.md), quoted as printed:
# NOT our numbers, and not reproducible here (JTA and nuScenes are licence-gated).
# One string per row: model, ADE, FDE, AIOU, FIOU.
PAPER_TABLES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("JTA, observe 0.5 s, predict 0.5 s", ("Zero-Vel 0.6168 1.1327 0.3306 0.1792", "P-LSTM 0.2436 0.4440 0.5762 0.4063",
                                           "PV-LSTM 0.2187 0.4015 0.6410 0.4809")),
    ("JTA, observe 0.5 s, predict 2 s", ("Zero-Vel 1.8364 3.5263 0.2268 0.1778", "P-LSTM 0.6409 1.2468 0.3281 0.1431",
                                         "PV-LSTM 0.5942 1.1705 0.3804 0.1843")),
    ("nuScenes, observe 2 s, predict 2 s", ("Zero-Vel 4.3645 6.9420 0.0843 0.0652",
                                            "P-LSTM 1.0944 1.9851 0.2515 0.1100", "PV-LSTM 0.9945 1.8116 0.3059 0.1588")),
)
PAPER_ACTION: tuple[tuple[str, str], ...] = (("single-task PV-LSTM", "80.8 %"), ("multi-task PV-LSTM", "82.9 %"))
LICENCE_LINE = ("The paper's own data, JTA and nuScenes, is licence-gated and not available here, "
                "so its numbers cannot be reproduced; they are quoted below for reference only.")


# JAAD, the 2D task. The sets are the aggregations of one validation CSV.
JAAD_SETS: dict[str, str] = {"jaad_16x16": "pooled", "jaad_16x16_batch_mean": "batch-mean"}
# Other JAAD recipes and seeds tried: their intention figures only, pooled.
JAAD_TRIED = "jaad_16x16_tried"
# sigma on an unseen scene: a fold model calibrated on its fold's val CSV, evaluated on its test scene.
SIGMA_SETS: dict[str, str] = {f"sigma_{s}": s for s in LOSO_SCENES}
JAAD_BATCH = 100  # scripts/results.sh's --batch-mean: the public test.py's batch size
# pvlstm-lr1e-3: the second recipe, lr 1e-3 with the plateau schedule
JAAD_MODELS: dict[str, str] = {"zero-velocity": "Zero-Vel", "constant-velocity": "Constant velocity",
                               "pvlstm": "PV-LSTM", "pvlstm-lr1e-3": "PV-LSTM"}
JAAD_FPS = 30.0  # JAAD's 29.97 frames a second, as the public code and train.py take it
JAAD_BEGIN, JAAD_END = "<!-- jaad:begin -->", "<!-- jaad:end -->"
# bboxpred (float) and train.py (float32) evaluate the same network on the same CSV.
JAAD_AGREEMENT = 1e-3  # relative
JAAD_CHECKED = (("ade", "val_ade"), ("fde", "val_fde"), ("aiou", "val_aiou"), ("fiou", "val_fiou"),
                ("state_accuracy", "val_state_acc"), ("intention_accuracy", "val_intent_acc"))
PAPER_2D = ("S. Ait Bouhsain, S. Saadatnejad and A. Alahi, \"Pedestrian Intention Prediction: A Multi-task "
            "Perspective\" (hEART 2020, arXiv 2010.10270)")


@dataclass
class Row:
    model: str
    status: str
    path: str                      # JSON (ok) or weights path (missing / skipped)
    command: str
    result: dict[str, Any] = field(default_factory=dict)


def read_manifest(path: str) -> dict[str, dict[str, Row]]:
    sets: dict[str, dict[str, Row]] = {}
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            parts = line.rstrip("\n").split("\t")
            if len(parts) != 5:
                raise SystemExit(f"{path}:{lineno}: expected 5 tab-separated fields, got {len(parts)}")
            key, model, status, p, command = parts
            loso = key.startswith("loso_") and key[5:] in LOSO_SCENES or key in SIGMA_SETS
            known = (model.startswith("pvlstm-") if key == JAAD_TRIED else model in LOSO_BASELINES
                     or loso_model(model) is not None if loso else model in JAAD_MODELS if key in JAAD_SETS
                     else key in SETS and model in MODELS)
            if not known or status not in ("ok", "missing", "skipped"):
                raise SystemExit(f"{path}:{lineno}: unknown set, model or status: {parts[:3]}")
            sets.setdefault(key, {})[model] = row = Row(model, status, p, command)
            if status == "ok":
                with open(p) as jf:
                    row.result = json.load(jf)
    return sets


def weights_of(row: Row) -> str | None:
    r = row.result.get("model")
    return r if isinstance(r, str) and r.endswith(".safetensors") else None


@functools.lru_cache(maxsize=None)
def metadata(path: str) -> dict[str, str]:
    # The shipped files are named relative to the repository, whatever the working directory.
    return read_header(path if os.path.exists(path) else os.path.join(ROOT, path))[1]


def training(path: str) -> dict[str, Any]:
    return json.loads(metadata(path).get("training", "{}"))


def augmentation(row: Row) -> tuple[float, float] | None:
    """(largest rotation in degrees, largest shift in m) from the training command (defaults 180, 2)."""
    path = weights_of(row)
    if row.model not in AUGMENTED or path is None:
        return None
    command = training(path).get("command", "")
    return tuple(float(m.group(1)) if (m := re.search(rf"--augment-{flag}[ =](\S+)", command)) else default
                 for flag, default in (("angle-deg", 180.0), ("shift", 2.0)))  # type: ignore[return-value]


def label(row: Row) -> str:
    aug = augmentation(row)
    if aug is not None:
        return f"PV-LSTM, augmented (±{aug[0]:g}°, ±{aug[1]:g} m)"
    path = weights_of(row)
    if row.model == "pvlstm-earlier" and path:
        t = training(path)
        return f"{MODELS[row.model]} ({t.get('epochs')} epochs, selected on {t.get('monitor', 'val_loss')})"
    return MODELS[row.model]


def trained_on(path: str) -> str:
    t = training(path)
    return f"trained on `{os.path.basename(t['train'])}`, " if "train" in t else ""


def check_lengths(path: str, res: dict[str, Any], key: str) -> None:
    """Refuses wrong observe / predict lengths: bboxpred runs any without complaint."""
    meta = metadata(path)
    for name, got in (("observe", res["observe"]), ("predict", res["horizon"])):
        if name in meta and int(meta[name]) != int(got):
            raise SystemExit(f"{path}: trained with {name} {meta[name]}, evaluated with {got} on "
                             f"{res['input']}: wrong weights for the {key} set")


def check_weights(row: Row, key: str) -> list[str]:
    """Notes on a weights file evaluated on a set (check_lengths refuses wrong lengths)."""
    path, res = weights_of(row), row.result
    if path is None:
        return []
    check_lengths(path, res, key)
    t, name = training(path), MODELS[row.model]
    test = t.get("test")
    return ([f"{name}: trained with test set `{shown_path(test)}`, evaluated here on `{shown_path(res['input'])}`"]
            if test and os.path.basename(test) != os.path.basename(res["input"]) else []) + (
        [] if t else [f"{name}: `{shown_path(path)}` has no `training` metadata"])


def persistence_accuracy(csv_path: str) -> tuple[float, float] | None:
    """(last step, all steps) accuracy of the last observed action persisting: the floor to beat."""
    try:
        cols = read_columns(csv_path, ["label", "future_label"])
    except ValueError:
        return None
    hits_final = hits_all = steps = 0
    for obs, fut in zip(cols["label"], cols["future_label"]):
        last = max(range(3), key=lambda c: obs[-1][c])  # type: ignore[index]
        classes = [max(range(3), key=lambda c: f[c]) for f in fut]  # type: ignore[union-attr]
        hits_final += classes[-1] == last
        hits_all += sum(c == last for c in classes)
        steps += len(classes)
    n = len(cols["label"])
    return (hits_final / n, hits_all / steps) if n else None


def compare(a: dict[str, Any], b: dict[str, Any], box_digits: int = 4, unit: str = ""
            ) -> tuple[list[str], list[str], str]:
    """(metrics a is better on, those it is not, 'ADE a vs b (+x %); ...') over METRICS."""
    wins, losses, parts = [], [], []
    for m, lower in METRICS:
        x, y = a[m], b[m]
        (wins if (x < y if lower else x > y) else losses).append(m.upper())
        rel = (x - y) / y * 100 if y else float("nan")
        d, u = (box_digits, unit) if m in ("ade", "fde") else (4, "")
        parts.append(f"{m.upper()} {x:.{d}f}{u} vs {y:.{d}f}{u} ({rel:+.1f} %)")
    return wins, losses, "; ".join(parts)


def beats(subject: str, name: str, wins: list[str], losses: list[str], metric: str = "metric") -> str:
    if not losses:
        return f"{subject} beats {name} on all four {metric}s"
    if not wins:
        return f"{subject} does not beat {name} on any {metric}"
    return f"{subject} beats {name} on {', '.join(wins)} but not on {', '.join(losses)}"


def verdict(rows: dict[str, Row], persistence: tuple[float, float] | None) -> str:
    """The paragraph that says whether PV-LSTM beats the baselines, from the numbers."""
    ok = {m: r.result for m, r in rows.items() if r.status == "ok"}
    if "pvlstm" not in ok:
        return "PV-LSTM is not trained yet for this set: no verdict."

    def vs(other: str, name: str, subject: str = "pvlstm") -> tuple[str, str, bool]:
        """('PV-LSTM beats <name> on ...', the figures, whether it wins on all four)."""
        w, l, detail = compare(ok[subject], ok[other])
        return beats("PV-LSTM", name, w, l), detail, not l

    said, detail, _ = vs("constant-velocity", "constant velocity")
    out = [f"**{said}** ({detail})."]
    said, detail, _ = vs("zero-velocity", "Zero-Vel")
    out.append(f"Against Zero-Vel: {said} ({detail}).")
    if "plstm" in ok:
        said, detail, all4 = vs("plstm", "P-LSTM")
        claim = "as in" if all4 else "unlike"
        out.append(f"Against P-LSTM: {said}, {claim} the paper's ablation"
                   f"{'' if all4 else ', where PV-LSTM wins on all four'} ({detail}).")
    else:
        out.append("P-LSTM is not trained yet for this set, so the paper's ablation is not checked here.")
    if "pvlstm-single" in ok and "plstm" in ok:
        said, detail, all4 = vs("plstm", "P-LSTM", "pvlstm-single")
        out.append("Without the attribute head (the paper's single-task box prediction, trained on the "
                   f"velocity loss alone like P-LSTM): {said}, {'as in' if all4 else 'unlike'} the paper's "
                   f"ablation ({detail}).")
    for key in (k for k in AUGMENTED if k in ok):
        said, detail, _ = vs(key, "that run")
        angle, shift = augmentation(rows[key]) or (float("nan"), float("nan"))
        out.append(f"Against the same network trained on whole tracks randomly rotated by up to ±{angle:g}° "
                   f"and shifted by up to ±{shift:g} m (`train.py --augment`): {said} ({detail}).")
    if "pvlstm-earlier" in ok:
        said, detail, _ = vs("pvlstm-earlier", "it")
        out.append(f"Against the file shipped before the longer training ({label(rows['pvlstm-earlier'])}): "
                   f"{said} ({detail}).")
    if persistence is not None and "accuracy" in ok["pvlstm"]:
        acc, floor = ok["pvlstm"]["accuracy"], persistence[0]
        out.append(f"PV-LSTM's action accuracy at the last step ({100 * acc:.1f} %) "
                   f"{'beats' if acc > floor else 'does not beat'} the last observed action persisting "
                   f"({100 * floor:.1f} %).")
    out.append("One training run (seed 0) per model and no confidence intervals: "
               "differences of a few per cent may not survive another seed.")
    return " ".join(out)


def plot(key: str, rows: dict[str, Row], path: str) -> None:
    info = SETS[key]
    fig, axes = report_md.pyplot().subplots(1, 2, figsize=(10, 4))
    for row in (rows[m] for m in MODELS if m in rows and rows[m].status == "ok"):
        ps = row.result["per_step"]
        t = [(i + 1) / info.fps for i in range(len(ps["displacement"]))]
        for ax, k in zip(axes, ("displacement", "iou")):
            ax.plot(t, ps[k], marker=".", label=label(row))
    n = next(r.result["count"] for r in rows.values() if r.status == "ok")
    finish_figure(fig, axes, f"time after the last observed frame (s, {info.fps:g} fps)",
                  f"{info.title} — {n} test samples", path, 100, (
                      ("centre error per future step (ADE curve)", "mean centre distance (m)"),
                      ("3D IoU per future step (AIOU curve)", "mean axis-aligned 3D IoU")))


def drawing(row: Row | None, doc_dir: str) -> list[str]:
    """The shipped model's `bboxpred plot` (scripts/plots.sh), when it has been drawn."""
    weights = weights_of(row) if row is not None and row.status == "ok" else None
    name = os.path.basename(weights or "")
    svg = os.path.join(doc_dir, "plots", name.removesuffix(".safetensors") + ".svg")
    if weights is None or not os.path.isfile(svg):
        return []
    return report_md.prose("results_report", "drawing", name=name, rel=os.path.relpath(svg, doc_dir)) + [""]


def set_section(key: str, rows: dict[str, Row], plot_dir: str) -> list[str]:
    """A test set's table, notes, verdict and per-step plot (results_<set>_per_step.png beside the report)."""
    plot_name = f"results_{key}_per_step.png"
    plot(key, rows, os.path.join(plot_dir, plot_name))
    info = SETS[key]
    ok = [r for r in rows.values() if r.status == "ok"]
    first = ok[0].result
    horizon, observe = first["horizon"], first["observe"]
    # From the CSV, not the results: with only baselines run there is no accuracy to
    # look at, yet the columns (and the not-trained rows) belong in the table.
    with open(first["input"], newline="") as f:
        has_labels = "future_label" in next(csv.reader(f), [])
    pers = persistence_accuracy(first["input"]) if has_labels else None
    lines = [f"## {info.title} ({observe / info.fps:g} s / {horizon / info.fps:g} s at {info.fps:g} fps)", "",
             f"Test data `{shown_path(first['input'])}`: **{first['count']} samples**. {info.about}", ""]
    head = ["model", "ADE (m)", "FDE (m)", "AIOU", "FIOU"]
    head += ["action, last step", "action, all steps"] if has_labels else []
    cells: list[list[str]] = []
    notes: list[str] = []
    for row in (rows[m] for m in MODELS if m in rows):
        if row.status != "ok":
            cells.append([f"{MODELS[row.model]} ({missing_weights(row)})", "not trained yet"] + [""] * (len(head) - 2))
            continue
        r = row.result
        if r["count"] != first["count"] or r["input"] != first["input"]:
            raise SystemExit(f"{row.path}: {r['count']} samples of {r['input']}, the set has "
                             f"{first['count']} of {first['input']}")
        notes += check_weights(row, key)
        acc = [pct1(r["accuracy"]), pct1(r["accuracy_all_steps"])] if "accuracy" in r else ["—", "—"]
        cells.append([label(row), *(fmt(r[k]) for k, _ in METRICS), *(acc if has_labels else [])])
    lines += table(head, cells, "l" + "r" * (len(head) - 1)) + [""]
    lines += report_md.prose("results_report", "set_notes", has_labels=has_labels, pers=pers) + [""]
    # The IoU depends on the size as well as the centre: this tells whether a model's
    # IoU gap comes from the sizes it predicts (the baselines keep the last one).
    lines += ["Mean absolute size error |Δw|, |Δh|, |Δd| (m): " + "; ".join(
        f"{label(r)} " + " / ".join(fmt(v, 3) for v in r.result["size_error"]) for r in ok) + ".", ""]
    lines += ["Constant velocity moves the centre on with the last observed velocity and keeps "
              "the last observed size (`bboxpred evaluate --baseline constant-velocity`, window 1).", ""]
    weights = [(label(r), p) for r in ok if (p := weights_of(r))]
    if weights:
        cards = os.path.relpath(os.path.join(ROOT, "weights", "README.md"), plot_dir)
        lines += ["Weights: " + "; ".join(
            f"{name} `{shown_path(p)}` ({trained_on(p)}sha256 `{sha256(p)[:16]}…`)" for name, p in weights)
            + f"; cards in [weights/README.md]({cards}).", ""]
    lines += [f"- Note: {n}" for n in notes] + ([""] if notes else [])
    lines += [verdict(rows, pers), "", f"![per-step errors, {info.title}]({plot_name})", ""]
    commands = commands_block([shown_command(r.command) for r in ok])
    return lines + drawing(rows.get("pvlstm"), plot_dir) + commands


def commands_block(commands: list[str]) -> list[str]:
    """The commands that made a section's figures, as the report quotes them."""
    return ["Commands:", "", "```sh", *commands, "```", ""] if commands else []


def missing_weights(row: Row) -> str:
    """Why a model row has no figures: its weights file, or none given."""
    return f"no weights file at `{shown_path(row.path)}`" if row.path else "no weights file given"


def paper_section() -> list[str]:
    lines = ["## The paper's numbers (not ours)", "", LICENCE_LINE, "",
             *table(["paper's setting", "model", "ADE (m)", "FDE (m)", "AIOU", "FIOU"],
                    [[setting, *values.split()] for setting, rows in PAPER_TABLES for values in rows], "llrrrr")]
    lines += ["", "Paper, action anticipation on nuScenes (last step): " +
              ", ".join(f"{m} {v}" for m, v in PAPER_ACTION) + ".", ""]
    return lines


def loso_model(model: str) -> tuple[str, int | None] | None:
    """'loso-<recipe>' (first --loso-hidden width) or 'loso-<recipe>-h<H>' -> (recipe, H or None)."""
    m = re.fullmatch(r"loso-(.+?)(?:-h(\d+))?", model)
    return (m[1], int(m[2]) if m[2] else None) if m and m[1] in ALL_LOSO_RECIPES else None


def loso_recipe_of(t: dict[str, Any]) -> str | None:
    """The ALL_LOSO_RECIPES name of a training summary (train.py metadata), if any."""
    for name, (_, opts) in ALL_LOSO_RECIPES.items():
        if all(t.get(k, "absolute" if k == "input_frame" else False) == v for k, v in opts.items()):
            return name
    return None


def has_loso_recipes(sets: dict[str, dict[str, Row]], recipes: dict[str, Any]) -> bool:
    """Whether the loso_<scene> sets hold a fold model of one of these recipes."""
    return any((lm := loso_model(m)) and lm[0] in recipes and r.status == "ok"
               for k, rows in sets.items() if k.startswith("loso_") for m, r in rows.items())


class Folds:
    """The loso_<scene> sets as a section of some recipes reads them, with names and fold means."""

    def __init__(self, sets: dict[str, dict[str, Row]], recipes: dict[str, Any]) -> None:
        self.folds = [s for s in LOSO_SCENES if f"loso_{s}" in sets]
        self.rows_of = {s: sets[f"loso_{s}"] for s in self.folds}
        extra = sorted({m for rows in self.rows_of.values() for m in rows
                        if (lm := loso_model(m)) and lm[1] and lm[0] in recipes},
                       key=lambda m: (list(recipes).index(loso_model(m)[0]), loso_model(m)[1]))
        self.names = {"zero-velocity": "Zero-Vel", "constant-velocity": "Constant velocity",
                      **{f"loso-{r}": f"PV-LSTM {text}" for r, (text, _) in ALL_LOSO_RECIPES.items()}}
        for m in extra:
            recipe, width = loso_model(m)
            head, _, tail = recipes[recipe][0].partition(":")
            self.names[m] = f"PV-LSTM {head} at H = {width}:{tail}"
        models = [*LOSO_BASELINES, *(f"loso-{r}" for r in recipes), *extra]
        self.complete = [m for m in models if self.folds and all(self.ok(m, s) for s in self.folds)]
        self.present = [m for m in models if any(self.ok(m, s) for s in self.folds)]
        self.means = {m: {k: sum(self.ok(m, s).result[k] for s in self.folds) / len(self.folds)
                          for k, _ in METRICS} for m in self.complete}
        self.cv = self.means.get("constant-velocity")

    def ok(self, model: str, scene: str) -> Row | None:
        r = self.rows_of[scene].get(model)
        return r if r is not None and r.status == "ok" else None

    def short(self, model: str) -> str:
        """'PV-LSTM E at H = 512' of 'PV-LSTM E at H = 512: C with ...'."""
        return self.names[model].split(":")[0]

    def training(self, model: str, scene: str) -> dict[str, Any]:
        r = self.ok(model, scene)
        return training(weights_of(r) or r.path)

    def beating_cv(self, model: str) -> list[str]:
        return [s for s in self.folds
                if self.ok(model, s).result["ade"] < self.ok("constant-velocity", s).result["ade"]]

    def vs_cv(self, model: str, *keys: str) -> str:
        return ", ".join(f"{k.upper()} {fmt(self.means[model][k])} vs {fmt(self.cv[k])}" for k in keys)

    def beats_cv(self, model: str, both: str = "") -> str:
        """Whether a recipe's fold means beat constant velocity's on ADE and FDE, in words."""
        wins = [k.upper() for k in ("ade", "fde") if self.cv and self.means[model][k] < self.cv[k]]
        if len(wins) == 2:
            return "beats constant velocity on the mean ADE and FDE" + both
        if wins:
            other = "FDE" if wins[0] == "ADE" else "ADE"
            return f"beats constant velocity on the mean {wins[0]} but not {other}"
        return "does not beat constant velocity on the mean ADE or FDE"

    def seeds(self) -> str:
        """'A 0; B 0, 1': the training seeds of each recipe's fold models."""
        return "; ".join(f"{self.short(m).removeprefix('PV-LSTM ')} " + ", ".join(str(x) for x in sorted(
            {self.training(m, s).get("seed") for s in self.folds if self.ok(m, s)}, key=str))
            for m in self.present if m not in LOSO_BASELINES)

    def commands(self) -> list[str]:
        return commands_block([shown_command(r.command) for s in self.folds for m in self.present
                               if (r := self.ok(m, s))])


def loso_agreement(f: Folds, counts: dict[str, tuple[int, str]]) -> list[float]:
    """Each fold model's largest difference from train.py's test figures, refused above LOSO_AGREEMENT."""
    # A bboxpred figure of a fold model must be the one train.py measured (the same
    # float32 network on the same CSV): otherwise the binary did not apply the model's
    # input frame (or evaluated another file).
    diffs = []
    for s, m in ((s, m) for s in f.folds for m in f.present if m not in LOSO_BASELINES and f.ok(m, s)):
        r = f.ok(m, s)
        if os.path.basename(r.result["input"]) != os.path.basename(counts[s][1]):
            raise SystemExit(f"{r.path}: evaluated on {r.result['input']}, "
                             f"the fold's test set is {counts[s][1]}")
        # train.py's evaluation of the fold's --test CSV, in the file's metadata
        if not (ref := training(weights := weights_of(r) or r.path).get("test_metrics")):
            raise SystemExit(f"{weights}: no test_metrics in its training metadata (was train.py run with --test?)")
        diffs.append(max(abs(r.result[k] - ref[f"test_{k}"]) for k, _ in METRICS))
        if diffs[-1] > LOSO_AGREEMENT:
            raise SystemExit(f"{r.path}: bboxpred's figures differ from train.py's test evaluation by "
                             f"{diffs[-1]:.3g} (does this bboxpred apply the file's input_frame?)")
    return diffs


def loso_metric_table(f: Folds, k: str, lower: bool) -> list[str]:
    """One metric per model and test scene, bold where a model beats constant velocity there."""
    def cell(m: str, s: str) -> str:
        r, c = f.ok(m, s), f.ok("constant-velocity", s)
        if r is None:
            return "—"
        beats = m not in LOSO_BASELINES and (r.result[k] < c.result[k] if lower else r.result[k] > c.result[k])
        return f"**{fmt(r.result[k])}**" if beats else fmt(r.result[k])
    cells = [[f.names[m], *(cell(m, s) for s in f.folds), fmt(f.means[m][k]) if m in f.means else "—"]
             for m in f.present]
    return [f"{k.upper()}{' (m)' if k in ('ade', 'fde') else ''} per test scene "
            f"({'lower' if lower else 'higher'} is better; bold: better than constant velocity on that "
            "scene):", "", *table(["model", *f.folds, "mean"], cells, "l" + "r" * (len(f.folds) + 1)), ""]


def loso_section(sets: dict[str, dict[str, Row]], shipped: str | None, later: bool = False) -> list[str]:
    """The leave-one-scene-out tables; later: the LOSO_LATER recipes' block alone."""
    if later and not has_loso_recipes(sets, LOSO_LATER):
        return []
    f = Folds(sets, LOSO_LATER if later else LOSO_RECIPES)
    if not f.folds:
        return []
    counts = {}
    for s in f.folds:
        base = f.ok("constant-velocity", s)
        if base is None:
            raise SystemExit(f"loso_{s}: no constant-velocity evaluation")
        counts[s] = (base.result["count"], base.result["input"])
    diffs = loso_agreement(f, counts)

    test_sets = ", ".join(f"{s} `{shown_path(counts[s][1])}` ({counts[s][0]} samples)" for s in f.folds)
    if later:
        lines = ["## ETH/UCY, leave one scene out: the later recipes " + " and ".join(
                     r[0].split(":")[0] for r in LOSO_LATER.values()), "",
                 *report_md.prose("results_report", "loso_later_intro", test_sets=test_sets), ""]
    else:
        lines = ["## ETH/UCY, leave one scene out, observe 8 / predict 12 (3.2 s / 4.8 s at 2.5 fps)", "",
                 *report_md.prose("results_report", "loso_intro", test_sets=test_sets), ""]
    cv, means = f.cv, f.means
    mean_rows = []
    for m in f.present:
        if m not in f.complete:
            mean_rows.append([f.names[m], "not trained on fold " + ", ".join(s for s in f.folds if not f.ok(m, s))]
                             + [""] * 5)
            continue
        rel = (f"{(means[m][k] - cv[k]) / cv[k] * 100:+.1f} %" if cv and m != "constant-velocity" else "—"
               for k in ("ade", "fde"))
        mean_rows.append([f.names[m], *(fmt(means[m][k]) for k, _ in METRICS), *rel])
    lines += ["Mean over the folds:", "", *table(["model", "ADE (m)", "FDE (m)", "AIOU", "FIOU", "ADE vs CV",
                                                   "FDE vs CV"], mean_rows, "lrrrrrr"), ""]
    lines += [x for k, lower in METRICS for x in loso_metric_table(f, k, lower)]

    # How each fold model was trained and evaluated (from its metadata).
    hidden_sizes = set()
    fold_rows = []
    for m, s in ((m, s) for m in f.present if m not in LOSO_BASELINES for s in f.folds if f.ok(m, s)):
        r = f.ok(m, s)
        t, meta = f.training(m, s), metadata(weights_of(r) or r.path)
        hidden_sizes.add(meta.get("hidden_size"))
        fold_rows.append([f.short(m), s, meta.get('hidden_size'),
                          f"{t.get('train_samples')} / {t.get('val_samples')}",
                          f"{t.get('epochs')} ({t.get('best_epoch')})", t.get('stop_reason'),
                          t.get('train_minutes'), "bboxpred evaluate"])
    lines += ["Fold models (each file's `training` metadata):", "",
              *table(["model", "fold", "H", "train / val samples", "epochs (best)", "stopped by", "minutes",
                      "figures from"], fold_rows, "llrrrlrl"), ""]
    agreement = [f"Fold models evaluated by `bboxpred evaluate` agree with train.py's own test evaluation to "
                 f"{max(diffs):.1e} or better ({len(diffs)} checked)."] if diffs else []
    if later:
        return lines + (agreement + [""] if agreement else []) + loso_later_verdict(f) + f.commands()
    widths = ", ".join(sorted((h for h in hidden_sizes if h), key=int))
    lines += [report_md.paragraph("results_report", "loso_stopped", widths=widths), *agreement, ""]
    return lines + [" ".join(loso_verdict(f, shipped)), ""] + f.commands()


def loso_verdict(f: Folds, shipped: str | None) -> list[str]:
    """The recipe the fold means choose (never one test scene), each against CV, the shipped one's."""
    recipes = [m for m in f.complete if m not in LOSO_BASELINES]
    out = []
    if recipes:
        # The choice is among the recipes at the comparison width; further widths inform.
        best = min([m for m in recipes if loso_model(m)[1] is None] or recipes,
                   key=lambda m: (f.means[m]["ade"], f.means[m]["fde"]))
        out.append(f"Chosen by the mean over the {len(f.folds)} folds (lowest mean ADE, then FDE, among the "
                   f"recipes at the comparison width; no single test scene decides): **{f.names[best]}**.")
        for m in recipes:
            per = f.beating_cv(m)
            out.append(f"{f.short(m)} {f.beats_cv(m)} ({f.vs_cv(m, 'ade', 'fde')}); "
                       f"{f.vs_cv(m, 'aiou', 'fiou')}.")
            out.append(f"It beats constant velocity's ADE on {len(per)} of {len(f.folds)} folds"
                       + (f" ({', '.join(per)})." if per else "."))
        if shipped and os.path.isfile(shipped):
            out.append(shipped_verdict(f, shipped, loso_model(best)[0]))
    out.append(f"One training run per fold and recipe (seed {f.seeds()}, as `scripts/loso_train.sh` says "
               "why), no confidence intervals.")
    return out


def shipped_verdict(f: Folds, shipped: str, best: str) -> str:
    """The shipped recipe's target, on its fold models at its width once all converged."""
    t = training(shipped)
    rec, train = loso_recipe_of(t), os.path.basename(t.get("train", ""))
    hidden = metadata(shipped).get("hidden_size")
    if rec is None or not train.startswith("ethucy_loso_all_"):
        return (f"The shipped `{shown_path(shipped)}` was trained with none of these recipes on the "
                f"all-scenes split (its training data: `{train or '?'}`).")
    m = f"loso-{rec}"
    wide = f"loso-{rec}-h{hidden}"
    if wide in f.means and {f.training(wide, s).get("stop_reason") for s in f.folds} == {"early_stop"}:
        m = wide
    cv, means = f.cv, f.means
    target = m in means and cv and means[m]["ade"] < cv["ade"] and means[m]["fde"] < cv["fde"]
    judged = f.ok(m, f.folds[0])
    judged_h = metadata(weights_of(judged) or judged.path).get("hidden_size")
    budget = (" (its time budget: not converged by the early-stop rule)"
              if t.get("stop_reason") == "time_budget" else "")
    return (f"The shipped `{shown_path(shipped)}` is recipe {f.short(f'loso-{rec}')[-1]} "
            f"({'the chosen one' if best == rec else 'NOT the chosen one'}), trained on all the provided "
            f"scenes (`{train}`), at H = {hidden}, {t.get('epochs')} epochs (best {t.get('best_epoch')}), "
            f"stopped by `{t.get('stop_reason')}`{budget}. Target (on the mean over the folds, the shipped "
            f"recipe beats constant velocity on ADE and FDE): **{'met' if target else 'not met'}**, judged "
            f"on the {f.short(m)} fold models (H = {judged_h}; mean ADE {fmt(means[m]['ade'])} vs "
            f"{fmt(cv['ade'])}, FDE {fmt(means[m]['fde'])} vs {fmt(cv['fde'])}); the shipped file itself has "
            "seen every scene, so it has no unseen-scene figure of its own.")


def loso_later_verdict(f: Folds) -> list[str]:
    """The later recipes against constant velocity (the issue's target)."""
    out = []
    for m in (m for m in f.complete if m not in LOSO_BASELINES):
        per = f.beating_cv(m)
        stops = sorted({str(f.training(m, s).get("stop_reason")) for s in f.folds})
        out.append(f"**{f.short(m)} {f.beats_cv(m, ': the target is met')}** ({f.vs_cv(m, 'ade', 'fde')}; "
                   f"{f.vs_cv(m, 'aiou', 'fiou')}); it beats constant velocity's ADE on {len(per)} of "
                   f"{len(f.folds)} folds" + (f" ({', '.join(per)})" if per else "")
                   + f"; its folds stopped by {', '.join(stops)}.")
    for m in (m for m in f.present if m not in f.complete and m not in LOSO_BASELINES):
        out.append(f"{f.short(m)} has no fold model for {', '.join(s for s in f.folds if not f.ok(m, s))}: "
                   "no mean, no verdict.")
    # This section's models are the later recipes', never E's (the shipped recipe).
    out.append("Recipe E's folds (the shipped recipe) were not evaluated by this run: compare with its row "
               "in the section above, which a run that had the earlier recipes' fold models generated.")
    out.append(f"One training run per fold and recipe (seed {f.seeds()}), no confidence intervals.")
    return [" ".join(out), ""]


def partition(sets: dict[str, dict[str, Row]]) -> tuple[dict[str, dict[str, Row]], ...]:
    """(the leave-one-scene-out folds, the JAAD sets, the unseen-scene σ sets, the test sets)."""
    groups: tuple[dict[str, dict[str, Row]], ...] = ({}, {}, {}, {})
    for k, v in sets.items():
        i = 0 if k.startswith("loso_") else 1 if k in JAAD_SETS or k == JAAD_TRIED else 2 if k in SIGMA_SETS else 3
        groups[i][k] = v
    return groups


def report(sets: dict[str, dict[str, Row]], md: str, command: str, started: str, revision: str,
           shipped_ethucy: str | None = None) -> list[str]:
    plot_dir = os.path.dirname(os.path.abspath(md))
    lines = report_md.prose("results_report", "header", command=shown_command(command), started=started,
                            revision=revision, paths=PATHS_LINE, licence=LICENCE_LINE) + [""]
    loso, jaad, sigma, sets = partition(sets)
    absent = [f"- {SETS[k].title}: {MODELS[r.model]}"
              + (f" (`{shown_path(r.path)}`)" if r.path else " (no weights given)")
              for k, rows in sets.items() for r in rows.values() if r.status == "missing"]
    absent += [f"- {SETS[k].title}: the whole set is left out, no PV-LSTM weights at `{shown_path(r.path)}`"
               for k, rows in sets.items() for r in rows.values() if r.status == "skipped"]
    if absent:
        lines += ["Not trained yet:", *absent, ""]
    if loso:
        lines += [LOSO_BEGIN, *loso_section(loso, shipped_ethucy), LOSO_END, ""]
        later = loso_section(loso, shipped_ethucy, later=True)
        if later:
            lines += [LOSO_LATER_BEGIN, *later, LOSO_LATER_END, ""]
    for key, rows in sets.items():
        if any(r.status == "ok" for r in rows.values()):
            lines += set_section(key, rows, plot_dir)
    if jaad:
        lines += [JAAD_BEGIN, *jaad_section(jaad, plot_dir), JAAD_END, ""]
    uncertainty = uncertainty_section({**sets, **jaad, **sigma}, plot_dir)
    if uncertainty:
        lines += [UNC_BEGIN, *uncertainty, UNC_END, ""]
    lines += paper_section()
    return lines


LOSO_BEGIN, LOSO_END = "<!-- loso:begin -->", "<!-- loso:end -->"
LOSO_LATER_BEGIN, LOSO_LATER_END = "<!-- loso-later:begin -->", "<!-- loso-later:end -->"


def splice_loso(md: str, sets: dict[str, dict[str, Row]], command: str, started: str, revision: str,
                shipped: str | None, previous: str | None) -> list[str]:
    """The report with only its leave-one-scene-out blocks replaced (a run of the folds alone);
    the comparison block is kept when the run has fold models of LOSO_LATER only."""
    text = read_lines(md)
    loso = {k: v for k, v in sets.items() if k.startswith("loso_")}
    note = generated_note(command, started, revision, "the leave-one-scene-out folds", "the sections below are")
    if has_loso_recipes(loso, LOSO_RECIPES) or not has_loso_recipes(loso, LOSO_LATER):
        section = loso_section(loso, shipped)
        if not section:
            raise SystemExit("--splice-loso: the manifest has no loso_<scene> set")
        block = [LOSO_BEGIN, *section[:1], "", note]
        if previous and os.path.isfile(previous):
            block[-1] += (f" The ETH/UCY temporal-split section below is the history of the model shipped before "
                          f"this protocol: the file it names, sha256 `{sha256(previous)[:16]}…`, is now "
                          f"`{shown_path(previous)}`.")
        text = replace_block(text, block + section[1:] + [LOSO_END], LOSO_BEGIN, LOSO_END, first_line(text, "## "))
    else:
        print("--splice-loso: no fold model of the recipes " + ", ".join(r[0].split(":")[0] for r in LOSO_RECIPES.values())
              + " in this run; their comparison block is kept as it was", file=sys.stderr)
    later = loso_section(loso, shipped, later=True)
    if later:
        block = [LOSO_LATER_BEGIN, *later[:1], "", note, *later[1:], LOSO_LATER_END]
        if LOSO_END in text and not (LOSO_LATER_BEGIN in text and LOSO_LATER_END in text):
            j = text.index(LOSO_END) + 1
            text = text[:j] + [""] + block + text[j:]
        else:
            text = replace_block(text, block, LOSO_LATER_BEGIN, LOSO_LATER_END, first_line(text, "## "))
    return text


# The options of a 2D recipe that recipe_of names when they are set: (training key, words).
RECIPE_OPTIONS: tuple[tuple[str, Any], ...] = (
    ("crossing_pos_weight", lambda v: f"crossing pos_weight {float(v):.1f}"),
    ("balanced_sampling", lambda v: "balanced sampling"), ("augment_hflip", lambda v: "mirrored windows"),
    ("crossing_focal_gamma", lambda v: f"focal BCE (gamma {v:g})"),
    ("standardize_inputs", lambda v: "standardised inputs"), ("ema_decay", lambda v: f"weights averaged (EMA {v})"),
    ("weight_decay", lambda v: f"weight decay {v:g}"))


def recipe_of(path: str) -> str:
    """'lr 1e-5, constant' / 'lr 1e-3, plateau': a 2D file's training recipe (metadata)."""
    t = training(path)
    if "lr" not in t:
        return "no training metadata"
    # A learning rate as 1e-5 or 1e-3, not 1e-05 or 0.001.
    mantissa, _, exponent = f"{float(t['lr']):e}".partition("e")
    lr = f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}" if abs(float(t["lr"])) < 0.01 else f"{float(t['lr']):g}"
    sched = t.get("lr_scheduler", "plateau")
    parts = [f"lr {lr}", "constant" if sched == "none" else sched,
             *(text(t[k]) for k, text in RECIPE_OPTIONS if t.get(k))]
    if t.get("monitor") not in (None, "loss", "val_loss"):
        parts.append(f"chosen by {t['monitor']}")
    # train.py's training metadata has no grad-clip key; the command it records has the flag.
    if (clip := re.search(r"--grad-clip (\S+)", t.get("command", ""))) and float(clip.group(1)) > 0:
        parts.append(f"gradient norm clipped at {clip.group(1)}")
    if t.get("seed"):
        parts.append(f"seed {t['seed']}")
    return ", ".join(parts)


def shape_of(path: str) -> str:
    """', H 256, batch 32, trained on `x.csv`': what a tried JAAD file changed of the shipped recipe."""
    t, parts = training(path), []
    if str(metadata(path).get("hidden_size", 512)) != "512":
        parts.append(f"H {metadata(path)['hidden_size']}")
    if t.get("batch_size", JAAD_BATCH) != JAAD_BATCH:
        parts.append(f"batch {t['batch_size']}")
    if os.path.basename(t.get("train", "")) not in ("", "jaad_train_16_16_16.csv"):
        parts.append(f"trained on `{os.path.basename(t['train'])}`")
    return "".join(", " + x for x in parts)


def jaad_label(row: Row) -> str:
    path = weights_of(row)
    if row.model in LOSO_BASELINES or path is None:
        return JAAD_MODELS[row.model]
    shipped = under(os.path.normpath(os.path.abspath(path)), os.path.join(ROOT, "weights"))
    return f"PV-LSTM{' (shipped)' if shipped else ''}, recipe: {recipe_of(path)}"


def jaad_majority(csv_path: str, batch: int = JAAD_BATCH) -> dict[str, Any]:
    """Predicting "not crossing" everywhere, from the CSV's labels: pooled and over complete
    batches of `batch` (equal batches: their mean of means is the pooled mean)."""
    cols = read_columns(csv_path, ["crossing_true", "label"])
    states = [[float(v) for v in row] for row in cols["crossing_true"]]  # type: ignore[union-attr]
    labels = [float(v) for v in cols["label"]]  # type: ignore[arg-type]
    n = len(labels)
    if n == 0:
        raise SystemExit(f"{csv_path}: no samples")

    def figures(k: int) -> dict[str, float]:
        steps = [v for row in states[:k] for v in row]
        return {"state_accuracy": sum(v == 0 for v in steps) / len(steps),
                "intention_accuracy": sum(v == 0 for v in labels[:k]) / k}

    horizon = len(states[0])
    per_step = [sum(row[t] == 0 for row in states) / n for t in range(horizon)]
    full = n // batch * batch
    return {"count": n, "crossing": sum(v == 1 for v in labels), "pooled": figures(n),
            "batch-mean": figures(full) if full else None, "batches": n // batch, "dropped": n - full,
            "per_step": per_step}


def predicted_crossings(result: dict[str, Any]) -> int | None:
    """Future steps predicted crossing (the state confusion's 2nd column), None without."""
    conf = result.get("crossing_confusion", {}).get("states")
    return None if conf is None else int(conf[0][1] + conf[1][1])


def jaad_check(rows: dict[str, Row], key: str, first: dict[str, Any]) -> None:
    """Refuses a row of another CSV, count, aggregation, task or length, or (pooled PV-LSTM)
    figures that disagree with train.py's validation of the same file."""
    agg = JAAD_SETS[key]
    for row in rows.values():
        if row.status != "ok":
            continue
        r = row.result
        if os.path.basename(r["input"]) != os.path.basename(first["input"]) or r["count"] != first["count"]:
            raise SystemExit(f"{row.path}: {r['count']} samples of {r['input']}, the {key} set has "
                             f"{first['count']} of {first['input']}")
        if r.get("aggregation", "pooled") != agg or (agg == "batch-mean" and r.get("batch_size") != JAAD_BATCH):
            raise SystemExit(f"{row.path}: aggregation {r.get('aggregation')} (batch {r.get('batch_size')}), "
                             f"the {key} set is {agg}" + (f" over batches of {JAAD_BATCH}" if agg != "pooled" else ""))
        path = weights_of(row)
        if row.model in LOSO_BASELINES or path is None:
            continue
        meta = metadata(path)
        if meta.get("task") != "2D_bounding_box-intention":
            raise SystemExit(f"{path}: task {meta.get('task')!r}, not 2D_bounding_box-intention")
        check_lengths(path, r, key)
        t = training(path)
        best = t.get("best", {})
        if agg == "pooled" and best and os.path.basename(t.get("val", "")) == os.path.basename(r["input"]):
            # train.py logs the states and intention at the argmax; a file with a chosen
            # crossing_threshold is checked on the ranking and the decision at that threshold.
            checked = JAAD_CHECKED if "crossing_threshold" not in meta else JAAD_CHECKED[:4] + (
                ("intention_auc", "val_intent_auc"), ("intention_balanced_accuracy", "val_intent_bacc"))
            for ours, theirs in checked:
                if theirs in best and ours in r:
                    a, b = float(r[ours]), float(best[theirs])
                    if abs(a - b) > JAAD_AGREEMENT * max(abs(b), 1e-9):
                        raise SystemExit(f"{row.path}: bboxpred's {ours} {a:.6g} disagrees with train.py's "
                                         f"validation of {path} ({theirs} {b:.6g}, best epoch {t.get('best_epoch')})")


def jaad_plot(rows: dict[str, Row], majority: dict[str, Any], title: str, path: str) -> None:
    fig, axes = report_md.pyplot().subplots(1, 3, figsize=(14, 4))
    for i, row in ((i, rows[m]) for i, m in enumerate(JAAD_MODELS) if m in rows and rows[m].status == "ok"):
        ps = row.result["per_step"]
        t = [(k + 1) / JAAD_FPS for k in range(len(ps["displacement"]))]
        for ax, k in zip(axes, ("displacement", "iou", "state_accuracy")):
            if k in ps:  # one colour per model in every panel
                ax.plot(t, ps[k], marker=".", label=jaad_label(row), color=f"C{i}")
    t = [(i + 1) / JAAD_FPS for i in range(len(majority["per_step"]))]
    axes[2].plot(t, majority["per_step"], "k--", label="majority class (not crossing)")
    finish_figure(fig, axes, f"time after the last observed frame (s, {JAAD_FPS:g} fps)", title, path, 100, (
        ("centre error per future step (ADE curve)", "mean centre distance (px)"),
        ("2D IoU per future step (AIOU curve)", "mean IoU"),
        ("crossing state accuracy per future step", "accuracy")), fontsize=8)


def jaad_intention_table(sets: dict[str, dict[str, Row]]) -> list[str]:
    """The intention as a decision from the last step's P(crossing), pooled (scikit-learn's)."""
    chosen: dict[tuple[str, float], Row] = {}
    for k in ("jaad_16x16", JAAD_TRIED):
        for r in (r for r in sets.get(k, {}).values() if r.status == "ok" and "intention_auc" in r.result):
            label = jaad_label(r) + (shape_of(weights_of(r)) if k == JAAD_TRIED else "")
            # A run repeated with the same recipe and seed gives the same network: one row.
            chosen.setdefault((label, r.result["intention_auc"]), r)
    if not chosen:
        return []
    keys = ("auc", "average_precision", "f1", "balanced_accuracy")
    cells = [[label, f"{float(metadata(weights_of(r)).get('crossing_threshold', 0.5)):.3g}",
              *(fmt(r.result[f"intention_{k}"]) for k in keys), pct1(r.result["intention_accuracy"])]
             for (label, _), r in chosen.items()]
    head = ["model", "crossing threshold", "AUC", "AP", "F1", "balanced accuracy", "intention acc."]
    return ["", *report_md.prose("results_report", "jaad_intention_intro"), "", *table(head, cells, "lrrrrrr"),
            *jaad_seed_lines(list(chosen.values()))]


def jaad_seed_lines(rows: list[Row]) -> list[str]:
    """One line per recipe trained at several seeds: its AUC at each, their mean and range."""
    groups: dict[str, list[Row]] = {}
    for r in rows:
        if (p := weights_of(r)) is not None:
            groups.setdefault(re.sub(r", seed \d+$", "", recipe_of(p)) + shape_of(p), []).append(r)
    out = []
    for recipe, rs in groups.items():
        if len(rs) < 2:
            continue
        rs.sort(key=lambda r: training(weights_of(r)).get("seed", 0))
        aucs = [r.result["intention_auc"] for r in rs]
        seeds = ", ".join(f"{training(weights_of(r)).get('seed', 0)}: {fmt(a)}" for r, a in zip(rs, aucs))
        out.append(f"- Recipe {recipe}, by seed: AUC {seeds}; mean {fmt(sum(aucs) / len(aucs))}, "
                   f"range {fmt(max(aucs) - min(aucs))}.")
    return ["", "The same recipe at other seeds (one training run each):", "", *out] if out else []


def jaad_table(sets: dict[str, dict[str, Row]], firsts: dict[str, Any], maj: dict[str, Any]) -> list[str]:
    """Every row's box and crossing figures per aggregation, each beside the majority class's."""
    cells: list[list[Any]] = []
    for k, agg in JAAD_SETS.items():
        rows, ref = sets.get(k, {}), firsts.get(k) or {}
        means = "pooled" if agg == "pooled" else f"batch {JAAD_BATCH}" + (
            f" ({ref.get('dropped')} dropped)" if "dropped" in ref else "")
        for model, row in ((m, rows[m]) for m in JAAD_MODELS if m in rows):
            if row.status != "ok":
                cells.append([f"{JAAD_MODELS[model]} ({missing_weights(row)})", means, "not trained yet"] + [""] * 7)
                continue
            r = row.result
            crossing = ["—"] * 4 if "state_accuracy" not in r else [
                pct1(r["state_accuracy"]), pct1(r["state_recall"]),
                "— (none predicted)" if predicted_crossings(r) == 0 else pct1(r["state_precision"]),
                pct1(r["intention_accuracy"])]
            cells.append([jaad_label(row), means, f"{r['ade']:.2f}", f"{r['fde']:.2f}", fmt(r["aiou"]), fmt(r["fiou"]),
                          *crossing])
        m = maj["pooled"] if agg == "pooled" else maj["batch-mean"]
        if m is not None and (agg == "pooled" or k in sets):
            cells.append(["Majority class: \"not crossing\" everywhere (from the CSV's labels)", means, "", "", "", "",
                          pct1(m['state_accuracy']), "0.0 %", "— (none predicted)", pct1(m['intention_accuracy'])])
    return table(["model", "means", "ADE (px)", "FDE (px)", "AIOU", "FIOU", "state acc.", "recall", "precision",
                  "intention acc."], cells, "llrrrrrrrr")


def jaad_section(sets: dict[str, dict[str, Row]], plot_dir: str) -> list[str]:
    """The JAAD validation section, pooled and as test.py's per-batch means, beside the majority class."""
    firsts = {k: first for k in JAAD_SETS if k in sets
              and (first := next((r.result for r in sets[k].values() if r.status == "ok"), None)) is not None}
    keys = list(firsts)
    if not keys:
        return []
    first = firsts[keys[0]]
    for k in keys:
        if os.path.basename(firsts[k]["input"]) != os.path.basename(first["input"]):
            raise SystemExit(f"{k}: evaluated on {firsts[k]['input']}, {keys[0]} on {first['input']}")
        jaad_check(sets[k], k, firsts[k])
    csv_path = first["input"]
    maj = jaad_majority(csv_path)
    # A batch-mean evaluation counts the samples of its complete batches, and the dropped ones.
    observe, horizon, n = first["observe"], first["horizon"], first["count"] + first.get("dropped", 0)
    if maj["count"] != n:
        raise SystemExit(f"{csv_path}: {maj['count']} samples in the CSV, the evaluations have {n}")
    lines = report_md.prose("results_report", "jaad_intro", observe=observe, horizon=horizon, fps=JAAD_FPS,
                            csv=shown_path(csv_path), n=n, crossing=maj["crossing"]) + [""]
    lines += [*jaad_table(sets, firsts, maj), *jaad_intention_table(sets), "", *report_md.prose(
        "results_report", "jaad_notes", batch=JAAD_BATCH, batches=maj["batches"], dropped=maj["dropped"]), ""]
    notes: list[str] = []
    lines += [jaad_verdict(sets, maj, csv_path, notes), ""]
    pooled = sets.get("jaad_16x16", {})
    lines += report_md.prose("results_report", "jaad_paper", paper=PAPER_2D, observe=observe, horizon=horizon,
                             fps=JAAD_FPS) + [""]
    described = [f"{jaad_label(r)} `{shown_path(p)}` (H = {metadata(p).get('hidden_size')}, "
                 f"{trained_on(p)}batch {(t := training(p)).get('batch_size')}, {t.get('epochs')} epochs, "
                 f"best {t.get('best_epoch')} by {t.get('monitor', 'val_loss')}, stopped by "
                 f"`{t.get('stop_reason')}`; sha256 `{sha256(p)[:16]}…`)"
                 for r in pooled.values() if r.status == "ok" and (p := weights_of(r))]
    if described:
        cards = os.path.relpath(os.path.join(ROOT, "weights", "README.md"), plot_dir)
        lines += report_md.prose("results_report", "jaad_weights", described="; ".join(described), cards=cards,
                                 agreement=JAAD_AGREEMENT) + [""]
    lines += [f"- Note: {n}" for n in notes] + ([""] if notes else [])
    if any(r.status == "ok" for r in pooled.values()):
        plot_name = "results_jaad_16x16_per_step.png"
        jaad_plot(pooled, maj, f"JAAD validation, observe {observe} / predict {horizon} — {n} samples (pooled)",
                  os.path.join(plot_dir, plot_name))
        lines += [f"![per-step errors and crossing state accuracy, JAAD validation]({plot_name})", ""]
    return lines + commands_block([shown_command(r.command) for k in JAAD_SETS
                                   for r in sets.get(k, {}).values() if r.status == "ok"])


def jaad_verdict(sets: dict[str, dict[str, Row]], maj: dict[str, Any], csv_path: str,
                 notes: list[str]) -> str:
    """Whether each PV-LSTM file beats the baselines and the majority class, from the numbers."""
    pooled, batched = ({m: r.result for m, r in sets.get(k, {}).items() if r.status == "ok"}
                       for k in ("jaad_16x16", "jaad_16x16_batch_mean"))
    pvs = [m for m in JAAD_MODELS if m.startswith("pvlstm") and m in pooled]
    labels = {m: jaad_label(r) for m, r in sets.get("jaad_16x16", {}).items() if m in pvs}
    out = [] if pvs else ["PV-LSTM is not trained yet for this set: no verdict."]
    for m in pvs:
        r, name = pooled[m], labels[m]
        path = weights_of(sets["jaad_16x16"][m])
        t = training(path) if path else {}
        if t.get("stop_reason") == "time_budget":
            out.append(f"{name} stopped on its time budget after {t.get('epochs')} of "
                       f"{t.get('max_epochs')} epochs (best {t.get('best_epoch')}), not converged by the "
                       "early-stop rule.")
        for b, bname in (("constant-velocity", "constant velocity"), ("zero-velocity", "Zero-Vel")):
            if b not in pooled:
                continue
            w, l, detail = compare(r, pooled[b], 2, " px")
            said = beats(f"**{name}**" if b == "constant-velocity" else "It", bname, w, l, "box metric")
            same = ""
            if m in batched and b in batched:
                bw, bl, _ = compare(batched[m], batched[b], 2, " px")
                same = (" (the same with the per-batch means)" if bw == w else " (with the per-batch means: "
                        f"{beats('it', bname, bw, bl, 'box metric').removeprefix('it ')})")
            out.append(f"{said}, pooled{same}: {detail}.")
            if b == "constant-velocity" and "per_step" in r and "per_step" in pooled[b]:
                steps, cv_steps = r["per_step"]["displacement"], pooled[b]["per_step"]["displacement"]
                worse = [k + 1 for k, (x, y) in enumerate(zip(steps, cv_steps)) if x > y]
                if worse:
                    out.append(f"Per future step, constant velocity's centre error is the lower one at "
                               f"step{'s' if len(worse) > 1 else ''} {step_ranges(worse)} of {len(steps)} "
                               "(the plot below).")
        if "intention_accuracy" in r:
            out.append(crossing_verdict(name, r, maj, csv_path, notes))
    if len(pvs) > 1:
        w, l, detail = compare(pooled[pvs[1]], pooled[pvs[0]], 2, " px")
        said = beats(labels[pvs[1]], labels[pvs[0]], w, l, "box metric")
        out.append(f"Between the recipes: {said} ({detail}).")
    if pvs:
        others = " (other recipes and seeds: the intention table)" if sets.get(JAAD_TRIED) else ""
        out.append(f"The rows above are one training run each (seed 0){others}; no confidence intervals.")
    return " ".join(out)


def crossing_verdict(name: str, r: dict[str, Any], maj: dict[str, Any], csv_path: str, notes: list[str]) -> str:
    """A PV-LSTM file's crossing figures against the majority class; a note when it predicts no crossing."""
    mi, ms = maj["pooled"]["intention_accuracy"], maj["pooled"]["state_accuracy"]
    if predicted_crossings(r) == 0:
        notes.append(f"{name}: no crossing predicted on `{shown_path(csv_path)}`; do not use its "
                     "crossing output (weights/README.md says so on its card).")
        return (f"**Its crossing head learned nothing: it predicts \"not crossing\" for every future "
                f"step of every sample (recall {pct1(r['state_recall'])}), so its state accuracy "
                f"({pct1(r['state_accuracy'])}) and intention accuracy "
                f"({pct1(r['intention_accuracy'])}) are the majority-class figures ({pct1(ms)}, "
                f"{pct1(mi)}: the shares of non-crossing steps and samples), not a skill.**")
    margin = round((r["intention_accuracy"] - mi) * r["crossing_count"]) if "crossing_count" in r else None
    by = f" by {abs(margin)} of {r['crossing_count']} samples" if margin else ""
    return (f"Its intention accuracy ({pct1(r['intention_accuracy'])}) "
            f"{'beats' if r['intention_accuracy'] > mi else 'does not beat'} the majority class "
            f"({pct1(mi)}){by}; state accuracy {pct1(r['state_accuracy'])} vs {pct1(ms)}, recall "
            f"{pct1(r['state_recall'])}, precision {pct1(r['state_precision'])}.")


def generated_note(command: str, started: str, revision: str, what: str, others: str = "the other sections are") -> str:
    return (f"This section was generated by `{shown_command(command)}` on {started} (revision {revision}), which "
            f"evaluated {what} only; {others} of the run the header names.")


# --- Calibrated uncertainty (metadata `uncertainty`, tools/calibrate_uncertainty.py) ---
UNC_BEGIN, UNC_END = "<!-- uncertainty:begin -->", "<!-- uncertainty:end -->"
# The Results block results_report writes at the end of docs/uncertainty.md (--uncertainty-doc).
UNC_DOC_BEGIN, UNC_DOC_END = "<!-- results:begin -->", "<!-- results:end -->"
# Under a Laplace of standard deviation sigma (scale sigma / sqrt 2): P(|r| <= k sigma) = 1 - exp(-k sqrt 2).
LAPLACE_WITHIN = {1: 1 - math.exp(-math.sqrt(2)), 2: 1 - math.exp(-2 * math.sqrt(2))}
UNC_EVERY_STEP = 16  # horizons up to this long are tabulated step by step, longer ones at unc_steps()
# After a coverage measured in-sample for σ.
OUT_OF_SAMPLE = " The cross-validated figures above are its out-of-sample measure."


def bands() -> tuple[list[float], float]:
    """targets.toml's bands: ±1σ coverage (low, high) a step must hold, and ±2σ's least."""
    u = report_md.targets("uncertainty")
    return u["band1"], u["band2"]


def uncertainty_meta(path: str) -> dict[str, Any] | None:
    raw = metadata(path).get("uncertainty")
    return json.loads(raw) if raw else None


def in_bands(s1: float, s2: float) -> bool:
    (low, high), least = bands()
    return low <= s1 <= high and s2 >= least


def band_misses(s1: list[float], s2: list[float]) -> list[int]:
    """The (1-based) steps whose coverage misses a band."""
    return [h + 1 for h, (a, b) in enumerate(zip(s1, s2)) if not in_bands(a, b)]


def unc_steps(horizon: int) -> list[int]:
    """The steps a table shows: every one up to UNC_EVERY_STEP, else a few and every 10th."""
    if horizon <= UNC_EVERY_STEP:
        return list(range(1, horizon + 1))
    steps = [1, 2, 3, 5, *range(10, horizon + 1, 10)]
    return steps if steps[-1] == horizon else [*steps, horizon]


def unc_units(path: str) -> str:
    return "px" if metadata(path).get("task", "").startswith("2D_") else "m"


def distribution_text(name: str) -> str:
    if name == "laplace":
        return (f"the standard deviation of a **Laplace** distribution of the residual (true − predicted coordinate), "
                f"of scale σ/√2: under it ±1σ holds {100 * LAPLACE_WITHIN[1]:.1f} % and ±2σ {100 * LAPLACE_WITHIN[2]:.1f} %")
    return f"the standard deviation of a `{name}` distribution of the residual"


def dists_text(entries: list[Entry],
               other: str = "the standard deviation of the distribution each file names") -> str:
    """distribution_text of the files' one distribution, or `other` when they differ."""
    dists = sorted({e.u.get("distribution", "?") for e in entries})
    return distribution_text(dists[0]) if len(dists) == 1 else other


def bands_text() -> str:
    (low, high), least = bands()
    return f"±1σ in {low:.2f}–{high:.2f}, ±2σ ≥ {least:.2f}"


def bands_verdict(s1: list[float], s2: list[float]) -> str:
    misses = band_misses(s1, s2)
    n = len(s1)
    if not misses:
        return f"both bands met at every step ({n} of {n}; ±1σ {span(s1)}, ±2σ {span(s2)})"
    shown = "; ".join(f"step {k}: ±1σ {s1[k - 1]:.3f}, ±2σ {s2[k - 1]:.3f}" for k in misses[:6])
    return (f"bands missed at {len(misses)} of {n} steps ({step_ranges(misses)}; {shown}"
            + ("; …" if len(misses) > 6 else "") + f"; over the steps ±1σ {span(s1)}, ±2σ {span(s2)})")


def sharpness_verdict(affine: list[float], constant: list[float]) -> str:
    """Whether the affine sigma is narrower than the constant per-step one (same rule, b = 0)."""
    ratio = [a / c for a, c in zip(affine, constant)]
    overall = sum(affine) / sum(constant)
    worse = [h + 1 for h, r in enumerate(ratio) if r >= 1]
    n = len(ratio)
    head = (f"sharper than the constant per-step σ: mean σ {100 * (1 - overall):.1f} % smaller over all steps"
            if overall < 1 else
            f"not sharper than the constant per-step σ: mean σ {100 * (overall - 1):.1f} % larger over all steps")
    if not worse:
        return head + f", smaller at every step (affine / constant {span(ratio)})"
    return (head + f", smaller at {n - len(worse)} of {n} steps (not at step{'s' if len(worse) > 1 else ''} "
            f"{step_ranges(worse)}, by at most {100 * (max(ratio) - 1):.1f} %)")


def cv_figures(u: dict[str, Any]) -> tuple[list[float], list[float], list[float], list[float]]:
    c = u["coverage"]
    return c["sigma1"], c["sigma2"], c["width_affine"], c["width_constant"]


def test_figures(res: dict[str, Any]) -> tuple[list[float], ...] | None:
    """(within 1 sigma, within 2 sigma, mean sigma) per step of an evaluation, or None without them."""
    ps = res.get("per_step", {})
    keys = ("within_1sigma", "within_2sigma", "mean_std")
    return tuple(ps[k] for k in keys) if all(k in ps for k in keys) else None


def evaluated_on(path: str, u: dict[str, Any], res: dict[str, Any]) -> tuple[str, bool]:
    """(what the CSV is to this file, whether held out from the network's training and σ's fit)."""
    t = training(path)
    name = os.path.basename(res["input"])
    fitted = u.get("fitted_on", {})
    if name == fitted.get("csv") and res["count"] + res.get("dropped", 0) == fitted.get("rows"):
        also = ", which also chose the network's best epoch" if name == os.path.basename(t.get("val", "")) else ""
        return f"the CSV σ was fitted on (in-sample for σ){also}", False
    if t.get("test") and name == os.path.basename(t["test"]):
        return "the training's test set, fitted on by neither the network nor σ", True
    for k, what in (("train", "training"), ("val", "validation")):
        if t.get(k) and name == os.path.basename(t[k]):
            return f"the network's {what} set", False
    return "a set the file's training does not name", True


def fitted_text(path: str, u: dict[str, Any]) -> str:
    """Which CSV sigma was fitted on, said against the network's own validation CSV."""
    t = training(path)
    f = u.get("fitted_on", {})
    csv_name, rows = f.get("csv", "?"), f.get("rows")
    out = f"`{csv_name}` ({rows} rows)"
    if csv_name != os.path.basename(t.get("val", "")):
        return out
    if rows == t.get("val_samples"):
        return out + ", the network's validation CSV (it also chose the best epoch)"
    return (out + f": not the network's validation CSV of that name ({t.get('val_samples')} samples) but "
            "other tracks of that split's shape (tools/README.md's calibration commands say which)")


def no_test_text(path: str) -> str:
    t = training(path)
    if os.path.basename(t.get("train", "")).startswith("ethucy_loso_all_"):
        return ("no held-out set: the file trained on every provided ETH/UCY scene (`"
                + os.path.basename(t["train"]) + "`), and its validation pedestrians chose its best epoch and "
                "calibrated σ, so every provided window is in its training or calibration data; the cross-validated "
                "figures (over pedestrians, within the same scenes) are this file's only out-of-sample measure (σ on an "
                "unseen scene, of the same calibration on fold models, is in its own table)")
    return "no held-out set evaluated: " + ("the training names no test set" if not t.get("test") else
                                            f"its test set `{shown_path(t['test'])}` was not evaluated by this run")


def same_file(a: str, b: str) -> bool:
    def where(p: str) -> str:
        return p if os.path.isabs(p) or os.path.exists(p) else os.path.join(ROOT, p)
    return report_md.same_file(where(a), where(b))


def shipped_weights() -> list[str]:
    """The shipped files (weights/*.safetensors), relative to the repository."""
    return [os.path.relpath(f, ROOT) for f in sorted(glob.glob(os.path.join(ROOT, "weights", "*.safetensors")))]


@dataclass
class Entry:
    """A shipped file with `uncertainty` metadata and the evaluation scoring its σ (held out preferred)."""
    w: str
    u: dict[str, Any]
    row: Row | None
    t: tuple[list[float], ...] | None = None
    what: str = ""
    held: bool = False


def uncertainty_entries(sets: dict[str, dict[str, Row]], files: list[str]) -> tuple[list[Entry], list[str]]:
    """(the Entry of each file with `uncertainty` metadata, the files without it)."""
    entries, without = [], []
    for w in files:
        u = uncertainty_meta(w)
        if u is None:
            without.append(w)
            continue
        rows = [r for key, rows in sets.items() if not key.startswith("loso_")
                and JAAD_SETS.get(key, "pooled") == "pooled" for r in rows.values() if r.status == "ok"
                and "uncertainty" in r.result and (p := weights_of(r)) and same_file(p, w)]
        rows.sort(key=lambda r: not evaluated_on(w, u, r.result)[1])
        row = rows[0] if rows else None
        t = test_figures(row.result) if row is not None else None
        entries.append(Entry(w, u, row, t, *(evaluated_on(w, u, row.result) if t is not None else ("", False))))
    return entries, without


def uncertainty_plot(entries: list[Entry], path: str) -> None:
    plt = report_md.pyplot()
    (low, high), least = bands()
    fig, axes = plt.subplots(2, len(entries), figsize=(4.2 * len(entries), 7), squeeze=False)
    for i, e in enumerate(entries):
        s1, s2, wa, wc = cv_figures(e.u)
        x = list(range(1, len(s1) + 1))
        ax_c, ax_w = axes[0][i], axes[1][i]
        ax_c.axhspan(low, high, color="C0", alpha=0.10, label=f"±1σ band {low}–{high}")
        ax_c.axhline(least, color="C1", ls=":", label=f"±2σ target ≥ {least}")
        for k in (1, 2) if e.u.get("distribution") == "laplace" else ():
            ax_c.axhline(LAPLACE_WITHIN[k], color="grey", ls="-.", lw=0.8,
                         label="Laplace ±1σ, ±2σ" if k == 1 else None)
        for k, cv in ((1, s1), (2, s2)):
            ax_c.plot(x, cv, f"C{k - 1}-", marker=".", label=f"±{k}σ, validation (CV)")
        ax_w.axhline(1.0, color="grey", ls="--", label="constant per-step σ")
        ax_w.plot(x, [a / c for a, c in zip(wa, wc)], "C2-", marker=".", label="affine σ, validation (CV)")
        for k in (1, 2) if e.t is not None else ():
            what = "test" if e.held else "val, in-sample"
            ax_c.plot(x, e.t[k - 1], f"C{k - 1}--", marker="x", ms=4, label=f"±{k}σ, {what}")
        ax_c.set_ylim(0.4, 1.0)
        ax_c.set_title(os.path.basename(e.w).removesuffix(".safetensors"), fontsize=10)
        ax_c.set_ylabel("share of true coordinates within")
        ax_w.set_ylabel("mean σ, affine / constant")
        ax_c.legend(fontsize=7, loc="lower right", ncol=2)
        ax_w.legend(fontsize=7)
        for ax in (ax_c, ax_w):
            ax.set_xlabel("future step")
            ax.grid(alpha=0.3)
            ax.xaxis.get_major_locator().set_params(integer=True)
    fig.suptitle("Calibrated uncertainty of the shipped models: coverage per future step (top) and the mean σ "
                 "against a constant per-step σ's (bottom; below 1: sharper)")
    save_figure(fig, path, dpi=90)


def uncertainty_doc_block(sets: dict[str, dict[str, Row]], doc: str, md: str, command: str, started: str,
                          revision: str) -> list[str]:
    """docs/uncertainty.md's Results block: one verdict line per shipped file."""
    entries, without = uncertainty_entries(sets, shipped_weights())
    if not entries:
        return []
    doc_dir = os.path.dirname(os.path.abspath(doc))
    lines = [UNC_DOC_BEGIN, "## Results", "", *report_md.prose(
        "results_report", "unc_doc_intro", command=shown_command(command), started=started, revision=revision,
        results=os.path.relpath(os.path.abspath(md), doc_dir), dist=dists_text(entries), bands=bands_text(),
        cards=os.path.relpath(os.path.join(ROOT, "weights", "README.md"), doc_dir)), ""]
    for e in entries:
        s1, s2, wa, wc = cv_figures(e.u)
        if e.t is None:
            held = f"test: {no_test_text(e.w).split(':')[0]}"
        else:
            held = (("test" if e.held else "not held out")
                    + f" on `{os.path.basename(e.row.result['input'])}`"
                    + ("" if e.held else f", {e.what}") + ": " + bands_verdict(e.t[0], e.t[1]))
        lines.append(f"- `{os.path.basename(e.w).removesuffix('.safetensors')}` ({e.u.get('distribution')}): "
                     f"cross-validated, {bands_verdict(s1, s2)}; {sharpness_verdict(wa, wc)}; {held}.")
    lines += [f"- `{os.path.basename(w)}`: no `uncertainty` metadata." for w in without]
    if unseen := unseen_rows(sets):
        lines.append(f"- σ on an unseen scene (the ETH/UCY fold models, each calibrated on its fold's validation "
                     f"CSV and evaluated on the scene it left out): {Unseen(unseen).verdict()}.")
    return lines + ["", UNC_DOC_END]


def uncertainty_section(sets: dict[str, dict[str, Row]], plot_dir: str) -> list[str]:
    """Per shipped file: its σ's cross-validated coverage, and the one bboxpred measured."""
    files = shipped_weights()
    if not files:
        return []
    entries, without = uncertainty_entries(sets, files)
    doc = os.path.relpath(os.path.join(ROOT, "docs", "uncertainty.md"), plot_dir)
    lines = ["## Calibrated uncertainty of the shipped models", "", *report_md.prose(
        "results_report", "unc_intro", doc=doc, bands=bands_text(),
        dist=dists_text(entries, "of the distribution each file names")), ""]
    met = lambda a, b: "met" if not band_misses(a, b) else "**missed**"  # noqa: E731
    rows = []
    for e in entries:
        s1, s2, wa, wc = cv_figures(e.u)
        unit = unc_units(e.w)
        f = e.u.get("fitted_on", {})
        ratio = sum(wa) / sum(wc)
        worse = sum(a >= c for a, c in zip(wa, wc))
        rows.append([f"`{os.path.basename(e.w).removesuffix('.safetensors')}`",
                     f"`{f.get('csv')}` ({f.get('rows')} rows), {e.u.get('distribution')}",
                     f"validation, {e.u['coverage'].get('folds')}-fold CV", span(s1), span(s2),
                     f"{sig(sum(wa) / len(wa))} {unit}", f"{ratio:.3f}", "—", "—", met(s1, s2),
                     "yes, every step" if worse == 0 else f"on average; not at {worse} of {len(wa)} steps"
                     if ratio < 1 else "**no**"])
        if e.t is None:
            rows.append(["", "", f"test: {no_test_text(e.w).split(':')[0]}"] + [""] * 8)
            continue
        r = e.row.result
        un = r["uncertainty"]
        rows.append(["", "", f"{'test' if e.held else '**not held out**'}: `{os.path.basename(r['input'])}` "
                     f"({r['count']} samples)", span(e.t[0]), span(e.t[1]), f"{sig(un['mean_std'])} {unit}",
                     "—", f"{un['gaussian_nll']:.3f}", f"{un['laplace_nll']:.3f}", met(e.t[0], e.t[1]), "—"])
    lines += table(["weights", "σ fitted on", "measured on", "±1σ per step", "±2σ per step", "mean σ",
                    "affine / constant σ", "Gaussian NLL", "Laplace NLL", "bands at every step",
                    "sharper than constant"], rows, "lllrrrrrrll") + [""]
    for w in without:
        lines += [f"- `{w}` carries no `uncertainty` metadata: it predicts no std.", ""]
    for e in entries:
        lines += uncertainty_model(e)
    lines += unseen_scene_lines(unseen_rows(sets))
    if entries:
        uncertainty_plot(entries, os.path.join(plot_dir, "results_uncertainty_per_step.png"))
        lines += report_md.prose("results_report", "unc_plot", name="results_uncertainty_per_step.png") + [""]
    return lines + commands_block([shown_command(e.row.command) for e in entries
                                   if e.row is not None and e.row.command])


class Unseen:
    """The unseen-scene rows of a run, (scene, row), judged against the bands."""

    def __init__(self, rows: list[tuple[str, Row]]) -> None:
        (low, high), least = bands()
        figures = [(scene, test_figures(r.result)) for scene, r in rows]
        self.rows = rows
        self.missed = [s for s, t in figures if band_misses(t[0], t[1])]
        self.narrow = [s for s, t in figures if any(a < low for a in t[0]) or any(b < least for b in t[1])]
        self.wide = [s for s, t in figures if any(a > high for a in t[0])]
        self.means = tuple(sum(r.result["uncertainty"][k] for _, r in rows) / len(rows)
                           for k in ("within_1sigma", "within_2sigma"))

    def verdict(self) -> str:
        n = len(self.rows)
        out = f"the bands ({bands_text()}) are met at every step on {n - len(self.missed)} of {n} scenes"
        if self.narrow:
            out += f"; σ is too narrow at some steps on {', '.join(self.narrow)}"
        if self.wide:
            out += f"; too wide (±1σ above {bands()[0][1]:.2f}) at some steps on {', '.join(self.wide)}"
        return out + f"; over the scenes' means ±1σ {self.means[0]:.3f}, ±2σ {self.means[1]:.3f}"


def unseen_rows(sets: dict[str, dict[str, Row]]) -> list[tuple[str, Row]]:
    """(scene, row) of each unseen-scene evaluation, the scene from its set's key."""
    return [(scene, r) for k, scene in SIGMA_SETS.items() for r in sets.get(k, {}).values() if r.status == "ok"]


def unseen_scene_lines(rows: list[tuple[str, Row]]) -> list[str]:
    """σ on scenes neither network nor fit saw: the fold models, calibrated on their val CSVs."""
    if not rows:
        return []
    judged = Unseen(rows)
    cells = []
    for scene, r in rows:
        t, un = test_figures(r.result), r.result["uncertainty"]
        u = uncertainty_meta(r.result["model"]) or {}
        f = u.get("fitted_on", {})
        cells.append([scene, f"`{f.get('csv')}` ({f.get('rows')} rows)",
                      "met" if u and not band_misses(*cv_figures(u)[:2]) else "**missed**", f"{r.result['count']}",
                      span(t[0]), span(t[1]), f"{un['within_1sigma']:.3f}", f"{un['within_2sigma']:.3f}",
                      f"{sig(un['mean_std'])} m", f"{un['gaussian_nll']:.3f}", f"{un['laplace_nll']:.3f}",
                      "**missed**" if scene in judged.missed else "met"])
    n = len(rows)
    cells.append([f"mean of {n}", "", "", "", "", "", f"{judged.means[0]:.3f}", f"{judged.means[1]:.3f}", "", "", "",
                  f"met on {n - len(judged.missed)} of {n}"])
    first = rows[0][1]
    recipe = (loso_model(first.model) or (first.model,))[0]
    lines = ["### σ on an unseen scene (ETH/UCY folds)", "", *report_md.prose(
        "results_report", "unc_unseen", recipe=ALL_LOSO_RECIPES.get(recipe, (recipe,))[0].split(":")[0],
        hidden=metadata(first.result["model"]).get("hidden_size", "?")), ""]
    lines += table(["test scene", "σ fitted on", "cross-validated bands", "samples", "±1σ per step",
                    "±2σ per step", "±1σ, all steps", "±2σ, all steps", "mean σ", "Gaussian NLL", "Laplace NLL",
                    "bands at every step"], cells, "lllrrrrrrrrl") + [""]
    lines += [f"Out of scene, {judged.verdict()}. " + report_md.paragraph("results_report", "unc_unseen_after"), ""]
    return lines + commands_block([shown_command(r.command) for _, r in rows if r.command])


def unc_step_table(cv: tuple[list[float], ...], unit: str, prefix: str = "",
                   t: tuple[list[float], ...] | None = None, held: bool = False) -> list[str]:
    """The per-step table of a file's σ (cross-validated, at unc_steps(), a min–max row last);
    with `t` (test_figures), the coverage bboxpred measured, `held` out or in-sample."""
    s1, s2, wa, wc = cv
    range_ = lambda v: f"{sig(min(v))}–{sig(max(v))}"  # noqa: E731
    judged = lambda a, b: "pass" if in_bands(a, b) else "**FAIL**"  # noqa: E731
    every = lambda m: "pass at every step" if not m else f"**FAIL** at {step_ranges(m)}"  # noqa: E731
    measured = "test" if held else "in-sample"
    head = [f"{prefix}±1σ", f"{prefix}±2σ", f"{prefix}mean σ ({unit})", f"constant σ ({unit})", "affine / constant"]
    rows = []
    for k in unc_steps(len(s1)):
        h = k - 1
        cells = [k, f"{s1[h]:.3f}", f"{s2[h]:.3f}", sig(wa[h]), sig(wc[h]), f"{wa[h] / wc[h]:.3f}"]
        if t is None:
            rows.append(cells + [judged(s1[h], s2[h])])
        else:
            rows.append(cells + [f"{t[0][h]:.3f}", f"{t[1][h]:.3f}", sig(t[2][h]),
                                 f"val {judged(s1[h], s2[h])}, {measured} {judged(t[0][h], t[1][h])}"])
    last = [f"all {len(s1)}, min–max", span(s1), span(s2), range_(wa), range_(wc), span([a / c for a, c in zip(wa, wc)])]
    if t is None:
        rows.append(last + [prefix + every(band_misses(s1, s2))])
    else:
        head += ["test ±1σ", "test ±2σ", f"test mean σ ({unit})"]
        rows.append(last + [span(t[0]), span(t[1]), range_(t[2]),
                            f"{prefix}{every(band_misses(s1, s2))}, {measured} {every(band_misses(t[0], t[1]))}"])
    return table(["step", *head, "bands"], rows, "r" * (len(head) + 1) + "l")


def uncertainty_model(e: Entry) -> list[str]:
    """One shipped file's subsection: its verdicts and per-step table."""
    s1, s2, wa, wc = cv_figures(e.u)
    meta, unit, horizon = metadata(e.w), unc_units(e.w), len(s1)
    lines = [f"### `{os.path.basename(e.w)}`", "",
             f"Observe {meta.get('observe')} / predict {meta.get('predict')}, task `{meta.get('task')}`, sha256 "
             f"`{sha256(e.w)[:16]}…` (the file as shipped now, its metadata with `uncertainty`); σ "
             f"({e.u.get('distribution')}, model `{e.u.get('model')}`) fitted on {fitted_text(e.w, e.u)}.",
             "",
             f"- Validation, cross-validated over {e.u['coverage'].get('folds')} folds of its pedestrians: "
             f"**{bands_verdict(s1, s2)}**; **{sharpness_verdict(wa, wc)}**."]
    if e.t is None:
        lines.append(f"- Test: {no_test_text(e.w)}.")
    else:
        r = e.row.result
        un = r["uncertainty"]
        better = "Laplace" if un["laplace_nll"] < un["gaussian_nll"] else "Gaussian"
        lines.append(f"- {'Test' if e.held else 'Not held out'}, on `{shown_path(r['input'])}` "
                     f"({r['count']} samples), {e.what}: **{bands_verdict(e.t[0], e.t[1])}**; "
                     f"{coverage_text(un, unit, '; ')} (the {better} describes the residuals better)."
                     + ("" if e.held else OUT_OF_SAMPLE))
    return lines + ["", *unc_step_table(cv_figures(e.u), unit, "val ", e.t, e.held), "", *steps_note(horizon)]


def coverage_text(un: dict[str, Any], unit: str, sep: str) -> str:
    """An evaluation's σ over all steps: its coverage, mean and the two likelihoods."""
    return (f"over all steps ±1σ {un['within_1sigma']:.3f}, ±2σ {un['within_2sigma']:.3f}, mean σ "
            f"{sig(un['mean_std'])} {unit}{sep}Gaussian NLL {un['gaussian_nll']:.3f}, Laplace NLL "
            f"{un['laplace_nll']:.3f}")


def steps_note(horizon: int, shown: str = "are shown") -> list[str]:
    """Under a per-step table that leaves steps out (unc_steps): which it shows."""
    if horizon <= UNC_EVERY_STEP:
        return []
    return [f"Steps {', '.join(map(str, unc_steps(horizon)))} of {horizon} {shown}; the last row is over all of them.",
            ""]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--manifest", required=True, help="manifest.tsv written by scripts/results.sh")
    p.add_argument("--md", default="docs/results.md", help="report to write; plots go beside it (default %(default)s)")
    p.add_argument("--command", default="scripts/results.sh", help="the command to quote as the generator")
    p.add_argument("--started", default=dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                   help="UTC time of the run (default now)")
    p.add_argument("--revision", default="unknown", help="git revision of the code that ran")
    p.add_argument("--shipped-ethucy", default=os.path.join(ROOT, "weights", "pvlstm_ethucy_8x12.safetensors"),
                   help="the shipped ETH/UCY file whose recipe the folds judge (default %(default)s)")
    splice = p.add_mutually_exclusive_group()
    for name in ("loso", "jaad", "uncertainty"):
        splice.add_argument(f"--splice-{name}", action="store_true",
                            help=f"replace only the {name} section of the existing --md")
    p.add_argument("--uncertainty-doc", default="", metavar="MD",
                   help="also write the shipped models' uncertainty verdicts as the Results block of MD")
    p.add_argument("--previous-ethucy", default=os.path.join(ROOT, "weights", "previous",
                                                             "pvlstm_ethucy_8x12_temporal.safetensors"),
                   help="with --splice-loso: the earlier shipped ETH/UCY file the kept sections name")
    a = p.parse_args(argv)
    sets = read_manifest(a.manifest)
    plot_dir = os.path.dirname(os.path.abspath(a.md))
    if a.splice_uncertainty or a.splice_jaad:
        what, begin, end, section, empty = (
            ("the shipped models' uncertainty", UNC_BEGIN, UNC_END, uncertainty_section(sets, plot_dir),
             "--splice-uncertainty: no shipped weights file") if a.splice_uncertainty else
            ("the JAAD validation set", JAAD_BEGIN, JAAD_END, jaad_section(partition(sets)[1], plot_dir),
             "--splice-jaad: the manifest has no evaluated jaad_16x16 set"))
        if not section:
            raise SystemExit(empty)
        # Only this block is replaced (its heading, then the note), or put before the paper's section.
        text, note = read_lines(a.md), generated_note(a.command, a.started, a.revision, what)
        lines = replace_block(text, [begin, *section[:1], "", note, *section[1:], end], begin, end,
                              first_line(text, "## The paper's numbers"))
    elif a.splice_loso:
        lines = splice_loso(a.md, sets, a.command, a.started, a.revision, a.shipped_ethucy, a.previous_ethucy)
    else:
        lines = report(sets, a.md, a.command, a.started, a.revision, a.shipped_ethucy)
    write_lines_atomic(a.md, lines)
    print(f"wrote {a.md}")
    if a.uncertainty_doc and not (a.splice_loso or a.splice_jaad):
        block = uncertainty_doc_block({k: v for k, v in sets.items() if not k.startswith("loso_")},
                                      a.uncertainty_doc, a.md, a.command, a.started, a.revision)
        if block:
            doc = replace_block(read_lines(a.uncertainty_doc), block, UNC_DOC_BEGIN, UNC_DOC_END)
            write_lines_atomic(a.uncertainty_doc, doc)
            print(f"wrote its Results block into {a.uncertainty_doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
