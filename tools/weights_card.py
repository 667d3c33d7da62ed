#!/usr/bin/python3
"""Write weights/README.md: one card per weights file, generated from its metadata (the
`training` summary tools/train.py stores, the `uncertainty` of tools/calibrate_uncertainty.py),
its run's log.jsonl when it is still around (the training command's --run-dir, else
train.py's default; a log of another command is not used, but for paths the metadata shows
relocated under $BBOXPRED_SAMPLES / $BBOXPRED_RUNS) and `bboxpred evaluate` on the test set
the training names (a 2D JAAD file: its validation CSV, beside the majority class). Nothing
is typed in: rerun it whenever a file is (re)trained, with the root variables naming the
directories the training used. Paths are shown as report_md.shown_path does.

Example:
  BBOXPRED_SAMPLES=<sample CSVs> BBOXPRED_RUNS=<run directories> \\
      /usr/bin/python3 tools/weights_card.py            # weights/*.safetensors -> weights/README.md
  /usr/bin/python3 tools/weights_card.py weights/pvlstm_ethucy_8x12.safetensors \\
      --log weights/pvlstm_ethucy_8x12.safetensors="$BBOXPRED_RUNS/pvlstm_ethucy_8x12/log.jsonl"
  /usr/bin/python3 tools/weights_card.py --refresh-metadata weights/pvlstm_ethucy_8x12.safetensors
"""
from __future__ import annotations

import argparse
import functools
import glob
import json
import os
import shlex
import subprocess
import sys
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report_md  # noqa: E402
from report_md import (ROOT, ROOT_DEFAULTS, finish_figure, first_line, num, pct, read_lines, root_dir,  # noqa: E402
                       sha256, shown_command, shown_path, table, write_lines_atomic)
from results_report import (ALL_LOSO_RECIPES, LICENCE_LINE, LOSO_SCENES, OUT_OF_SAMPLE, PATHS_LINE,  # noqa: E402
                            UNC_BEGIN, UNC_END, bands_text, bands_verdict, coverage_text, cv_figures,
                            distribution_text, evaluated_on, fitted_text, jaad_majority, loso_recipe_of, metadata,
                            no_test_text, paper_section, predicted_crossings, sharpness_verdict, steps_note,
                            test_figures, training, uncertainty_meta, unc_step_table, unc_units)
from safetensors_io import read_header  # noqa: E402

# The files the project means to ship: listed as "not trained yet" until they exist.
EXPECTED = ("weights/pvlstm_ethucy_8x12.safetensors", "weights/pvlstm_synthetic_jta_15x15.safetensors",
            "weights/pvlstm_synthetic_jta_15x60.safetensors")
# Split of each data family, keyed by the CSV name prefix (what the tools' --help says).
SPLITS: dict[str, str] = {
    "ethucy_loso_all_": "every provided ETH/UCY scene (eth, hotel, univ = students001 + students003, zara1; "
                        "`tools/ethucy_to_csv.py --protocol loso`), split into train and val by whole pedestrians "
                        "(a hashed 10 % in val); no test set: the model has seen every provided scene, and its "
                        "recipe's unseen-scene figures are those of the leave-one-scene-out folds below",
    "ethucy_loso_": "a leave-one-scene-out fold (`tools/ethucy_to_csv.py --protocol loso`): the test scene unseen, "
                    "the other scenes' pedestrians split whole into train and val",
    "ethucy_": "temporal split of every ETH/UCY file (`tools/ethucy_to_csv.py --holdout`): the "
               "end of its frame range is held out, its first half for validation, its second half "
               "for test; the scenes are shared by all three splits",
    "synth_jta_": "seeded synthetic JTA-like scenes (`tools/synth_jta.py`), disjoint scenes per split",
    "jaad_": "JAAD, the public code's split by sorted video (`tools/jaad_to_csv.py`): videos 0001-0242 train, "
             "0243-0311 val; the public test videos 0312-0346 are withheld from the provided data, so there is no "
             "test set (the public `test.py` evaluates on val)",
}
LOSS_KEYS = ("loss", "speed_loss", "attr_loss", "crossing_loss")
METRIC_KEYS = ("ade", "fde", "aiou", "fiou", "attr_acc", "state_acc", "state_recall", "state_precision", "intent_acc")
PCT_KEYS = ("attr_acc", "state_acc", "state_recall", "state_precision", "intent_acc")


def resolve(path: str) -> str:
    """'$BBOXPRED_SAMPLES/rest' (as the metadata shows it) -> the file under that root now."""
    for var in ROOT_DEFAULTS:
        if path == f"${var}" or path.startswith(f"${var}/"):
            root = root_dir(var)
            return os.path.join(root, path[len(var) + 2:]) if root else path
    return path


def same_command(meta: Any, logged: Any) -> bool:
    """Equal commands, or equal but for paths the metadata shows relocated under a root variable."""
    if meta == logged:
        return True
    if not isinstance(meta, str) or not isinstance(logged, str):
        return False
    a, b = meta.split(" "), logged.split(" ")
    return len(a) == len(b) and all(
        x == y or (x.startswith(tuple(f"${v}/" for v in ROOT_DEFAULTS)) and os.path.isabs(y)
                   and os.path.basename(x) == os.path.basename(y)) for x, y in zip(a, b))


def read_log(path: str) -> list[dict[str, Any]]:
    """The records of a log.jsonl; a line cut short by a killed run is skipped."""
    out = []
    with open(path) as f:
        for line in f:
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
    return out


def default_log(command: str) -> str | None:
    """<--run-dir>/log.jsonl of a train.py command, else of its default run dir."""
    try:
        argv = shlex.split(command)
    except ValueError:
        return None
    argv = [w for word in argv for w in (word.split("=", 1) if word.startswith("--") else [word])]
    opts = dict(zip(argv, argv[1:]))  # each word -> the next; the last --run-dir / --out wins
    run_dir = opts.get("--run-dir")
    if run_dir is not None and run_dir.startswith("$BBOXPRED_RUNS/"):  # a shipped file's relocated path
        run_dir = os.path.join(root_dir("BBOXPRED_RUNS") or "", run_dir[len("$BBOXPRED_RUNS/"):])
    if run_dir is None and (out := opts.get("--out")) is not None:
        run_dir = os.path.join(root_dir("BBOXPRED_RUNS") or "", os.path.splitext(os.path.basename(out))[0])
    return os.path.join(run_dir, "log.jsonl") if run_dir else None


@functools.lru_cache(maxsize=None)
def evaluate(bboxpred: str, weights: str, test: str, attr_target: str | None) -> tuple[str, dict[str, Any] | None, str]:
    """(command, JSON result or None, why not) of bboxpred evaluate, run once per arguments."""
    cmd = [bboxpred, "evaluate", "--input", test, "--weights", weights, "--json", "--per-step"]
    if attr_target:
        cmd += ["--attribute-target", attr_target]
    line = shown_command(shlex.join(cmd))
    if not os.path.isfile(test):
        return line, None, f"test data `{shown_path(test)}` not found"
    if not os.access(bboxpred, os.X_OK):
        return line, None, f"no bboxpred binary at `{shown_path(bboxpred)}`"
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return line, None, f"bboxpred failed: {r.stderr.strip()}"
    return line, json.loads(r.stdout), ""


def loso_folds(t: dict[str, Any], bboxpred: str | None) -> list[str]:
    """A model trained on all the scenes: its recipe's fold models (train.py's figures, from
    their metadata) beside constant velocity on the same scene."""
    recipe = loso_recipe_of(t)
    if recipe is None:
        return []
    runs = root_dir("BBOXPRED_RUNS") or ""
    lines = [*report_md.prose("weights_card", "loso_intro", recipe=ALL_LOSO_RECIPES[recipe][0], pattern=shown_path(
        os.path.join(runs, f"loso_{recipe}_<scene>_h<H>.safetensors"))), ""]
    rows: list[list[Any]] = []
    widths = sorted({int(os.path.basename(f).rsplit("_h", 1)[1].split(".")[0])
                     for f in glob.glob(os.path.join(runs, f"loso_{recipe}_*_h*.safetensors"))})
    for hidden in widths or [0]:
        found = []  # per fold: ADE, FDE, AIOU, FIOU, then constant velocity's ADE, FDE
        for scene in LOSO_SCENES:
            fold = os.path.join(runs, f"loso_{recipe}_{scene}_h{hidden}.safetensors")
            if not os.path.isfile(fold):
                rows.append([scene, hidden or "", "fold model not found"] + [""] * 7)
                continue
            meta, ft = metadata(fold), training(fold)
            m = {k.removeprefix("test_"): v for k, v in ft.get("test_metrics", {}).items()}
            cv: dict[str, Any] = {}
            if bboxpred and os.path.isfile(ft.get("test", "")) and os.access(bboxpred, os.X_OK):
                r = subprocess.run([bboxpred, "evaluate", "--input", ft["test"], "--baseline", "constant-velocity",
                                    "--json"], capture_output=True, text=True)
                cv = json.loads(r.stdout) if r.returncode == 0 else {}
            found.append([*(m.get(k) for k in ("ade", "fde", "aiou", "fiou")), cv.get("ade"), cv.get("fde")])
            rows.append([scene, meta.get('hidden_size'), f"{ft.get('epochs')} ({ft.get('best_epoch')})",
                         ft.get('stop_reason'), *(num(v) for v in found[-1])])
        if len(found) == len(LOSO_SCENES):
            columns = [[v for v in column if isinstance(v, float)] for column in zip(*found)]
            rows.append([f"**mean, H = {hidden}**", "", "", "", *(
                num(sum(c) / len(c)) if len(c) == len(found) else "—" for c in columns)])
    lines += table(["test scene", "H", "epochs (best)", "stopped by", "ADE (m)", "FDE (m)", "AIOU", "FIOU", "CV ADE",
                    "CV FDE"], rows, "lrrlrrrrrr")
    lines += ["", "`early_stop`: converged by the early-stop rule on its val split; `time_budget`: stopped by "
              "`--max-minutes` first. The whole comparison of the recipes is in docs/results.md.", ""]
    return lines


def lr_drops(epochs: list[dict[str, Any]]) -> list[int]:
    """Epochs after which ReduceLROnPlateau lowered the learning rate."""
    return [r["epoch"] for prev, r in zip(epochs, epochs[1:]) if r["lr"] < prev["lr"]]


def invocations(log: list[dict[str, Any]]) -> list[tuple[list[int], float | None, str | None]]:
    """Per start/resume record: (epochs it logged, BLAS speed, stop reason or None: interrupted);
    one stopped before its first epoch counts, as its command is in the metadata."""
    runs: list[tuple[list[int], float | None, str | None]] = []
    for r in log:
        if r.get("event") in ("start", "resume"):
            runs.append(([], r.get("blas_gflops"), None))
        elif r.get("event") == "done" and runs:
            runs[-1] = (runs[-1][0], runs[-1][1], str(r.get("stop_reason")))
        elif "epoch" in r and runs:
            runs[-1][0].append(r["epoch"])
    return runs


def plot_training(epochs: list[dict[str, Any]], monitor: str, best_epoch: int, title: str, path: str,
                  unit: str = "m") -> None:
    """Validation ADE, losses and plateau reductions per epoch: had the run converged?"""
    x = [r["epoch"] for r in epochs]
    fig, (ax_a, ax_l) = report_md.pyplot().subplots(1, 2, figsize=(10, 3.6))
    ax_a.plot(x, [r["val_ade"] for r in epochs], marker=".", label="val ADE")
    for split, style in ((s, style) for style, k in (("-", ""), ("--", "speed_"), (":", "crossing_"))
                         for s in (f"train_{k}loss", f"val_{k}loss")):
        if all(split in r for r in epochs):
            ax_l.semilogy(x, [r[split] for r in epochs], style, label=split)
    for ax in (ax_a, ax_l):
        ax.axvline(best_epoch, color="green", alpha=0.5, label=f"best by {monitor} ({best_epoch})")
        for i, d in enumerate(lr_drops(epochs)):
            ax.axvline(d + 0.5, color="red", ls=":", label="lr reduced" if i == 0 else None)
    finish_figure(fig, (ax_a, ax_l), "epoch", title, path, 90,
                  ((None, f"validation ADE ({unit})"), (None, "loss (log scale)")), fontsize=8)


def card_heading(path: str) -> str:
    """A card's first line: the file's name (under previous/ for a file once shipped)."""
    previous = os.path.basename(os.path.dirname(os.path.abspath(path))) == "previous"
    return f"## `{'previous/' if previous else ''}{os.path.basename(path)}`"


def card(path: str, log_override: str | None, bboxpred: str | None, plots_dir: str | None = None,
         out_dir: str = ".") -> list[str]:
    header, meta = read_header(path)
    t: dict[str, Any] = json.loads(meta.get("training", "{}"))
    name, two_d = os.path.basename(path), meta.get("task", "").startswith("2D_")
    lines = [card_heading(path), ""]
    if lines[0].startswith("## `previous/"):  # a file once shipped, kept so that its figures can be checked
        lines += [*report_md.prose("weights_card", "previous"), ""]
    log_path, log, log_note = card_log(t, log_override)
    # An epoch logged twice (a run killed between its log line and its checkpoint, then
    # resumed) counts once, with its last record.
    epochs = sorted({r["epoch"]: r for r in log if "epoch" in r}.values(), key=lambda r: r["epoch"])
    rows = [model_row(t, meta, header, two_d), *(training_rows(t, meta, two_d, log, log_path, epochs) if t else
                                                 [("training", "no `training` metadata: not made by tools/train.py")])]
    rows.append(("log", f"`{shown_path(log_path)}`" if log else (log_note or "none")))
    if plots_dir and epochs and all("val_ade" in r for r in epochs):
        png = os.path.join(plots_dir, f"training_{os.path.splitext(name)[0]}.png")
        plot_training(epochs, t.get("monitor", "val_loss"), t.get("best_epoch", 0), f"{name}: training", png,
                      "px" if two_d else "m")
        rows.append(("curves", f"[{os.path.basename(png)}]({os.path.relpath(png, out_dir)})"))
    lines += [*table(["", ""], rows + file_rows(path), "ll"), "", *command_lines(t, log), *epoch_table(t)]
    lines += validation_2d(path, t, bboxpred) if two_d else test_lines(path, t, bboxpred)
    return lines + uncertainty_block(path, t, bboxpred, out_dir)


def card_log(t: dict[str, Any], log_override: str | None) -> tuple[str | None, list[dict[str, Any]], str]:
    """(the log's path, its records up to the exported file's `done` record, why it is not used)."""
    log_path = log_override or default_log(t.get("command", ""))
    if not log_path:
        return log_path, [], ""
    if not os.path.isfile(log_path):
        return log_path, [], f"`{shown_path(log_path)}` not found (the run directory is not kept with the file)"
    log = read_log(log_path)
    # A resumed run appends to its log; the exported file is described by the "done"
    # record with its commands and by what precedes it.
    resumed = t.get("resumed_by", [])
    end = next((i for i in range(len(log) - 1, -1, -1) if log[i].get("event") == "done"
                and same_command(t.get("command"), log[i].get("command"))
                and len(log[i].get("resumed_by", [])) == len(resumed)
                and all(same_command(x, y) for x, y in zip(resumed, log[i].get("resumed_by", [])))), None)
    if end is None:
        return log_path, [], f"`{shown_path(log_path)}` is of another (or an unfinished) run, not used"
    return log_path, log[:end + 1], ""


def model_row(t: dict[str, Any], meta: dict[str, str], header: dict[str, Any], two_d: bool) -> tuple[str, str]:
    head = (" with the crossing head" if two_d else " with the attribute head"
            if meta.get("task", "").endswith("-attribute") else "")
    return ("model", f"{t.get('model', 'PV-LSTM')}{head}; task `{meta.get('task')}`, H = {meta.get('hidden_size')}, "
                     f"decoder `{meta.get('decoder')}`, clamp `{meta.get('clamp')}`, "
                     + ", ".join(sorted({e["dtype"] for e in header.values()}))
            + (f"; velocities bounded by hardtanh ±{meta.get('hardtanh_limit')} px per frame, positions clamped "
               f"to the image size {meta.get('image_size')} (metadata `hardtanh_limit`, `image_size`)"
               if two_d else ""))


def training_rows(t: dict[str, Any], meta: dict[str, str], two_d: bool, log: list[dict[str, Any]],
                  log_path: str | None, epochs: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """The card rows of the `training` summary and the run's log."""
    start = next((r for r in log if r.get("event") == "start"), {})
    last_start = next((r for r in reversed(log) if r.get("event") in ("start", "resume")), {})
    counts = {"train": t.get("train_samples"), "val": t.get("val_samples"), "test": last_start.get("test_samples")}
    crossing = {k: jaad_majority(resolve(t[k]))["crossing"] for k in ("train", "val")
                if two_d and t.get(k) and os.path.isfile(resolve(t[k]))}
    data = [f"{k} `{shown_path(t[k])}`" + (f" ({counts[k]} samples" + (f", {crossing[k]} crossing" if k in crossing
                                                                      else "") + ")" if counts.get(k) else "")
            for k in ("train", "val", "test") if t.get(k)]
    resumable = bool(log_path) and os.path.isfile(os.path.join(os.path.dirname(log_path), "checkpoint.pt"))
    rows = [("data", "; ".join(data)), ("protocol", protocol_text(t, meta, two_d)),
            ("epochs", f"{t.get('epochs')} run, best epoch {t.get('best_epoch')} by {t.get('monitor', 'val_loss')} "
                       f"(the exported state); {t.get('train_minutes')} min, "
                       f"{t.get('mean_epoch_seconds')} s per epoch"),
            ("stopped", report_md.paragraph("weights_card", "stopped", t=t, reason=t.get("stop_reason"),
                                            resumable=resumable))]
    best = t.get("best", {})
    if two_d and best.get("val_state_recall") == 0 and best.get("val_state_precision") == 1:
        rows.append(("crossing head", "**learned nothing**: it predicts \"not crossing\" for every step of every "
                                      "validation sample (recall 0), so its crossing accuracies are the majority "
                                      "class's; see the warning below"))
    if epochs:
        drops = [str(e) for e in lr_drops(epochs)]
        rows.append(("learning rate", f"{epochs[0]['lr']:g} at the start, reduced on plateau after epoch"
                                      f"{'s' if len(drops) > 1 else ''} {', '.join(drops)}" if drops
                     else f"{epochs[0]['lr']:g} throughout (no plateau reduction)"))
    if start.get("blas_gflops"):
        rows.append(("BLAS", f"{start['blas_gflops']} GFLOP/s measured at start"))
    return rows


def protocol_text(t: dict[str, Any], meta: dict[str, str], two_d: bool) -> str:
    observe, predict, fps = int(meta.get("observe", 0)), int(meta.get("predict", 0)), t.get("fps")
    split = next((v for k, v in SPLITS.items() if os.path.basename(t.get("train", "")).startswith(k)),
                 "unknown data family")
    timing = "" if not fps else (
        f" at {fps:g} fps ({observe / fps:.2f} s / {predict / fps:.2f} s; JAAD's clips run at 29.97)" if two_d
        else f" at {fps:g} fps ({observe / fps:g} s / {predict / fps:g} s)")
    frame = meta.get("input_frame", "absolute")
    head = f"observe {observe} / predict {predict} frames{timing}; {split}; " + (
        "input frame `last_observed` (the model sees each track relative to its last observed centre; metadata "
        "`input_frame`)" if frame == "last_observed" else f"input frame `{frame}`")
    if two_d:
        sched = t.get("lr_scheduler", "plateau")
        return (head + "; loss MSE(velocities) / 100 + the per-step BCE of the crossing probabilities (the public "
                f"`train_2d`); batch {t.get('batch_size')}, Adam lr {t.get('lr')} "
                + ("constant (`--lr-scheduler none`, the public recipe)" if sched == "none"
                   else f"with the `{sched}` schedule") + f", seed {t.get('seed')}")
    aug = "off"
    if t.get("augment"):
        aug = (f"on (whole tracks rotated by up to ±{t.get('augment_angle_deg', 180):g}°, shifted by up to "
               f"±{t.get('augment_shift', 2):g} m" + (", mirrored half the time" if t.get("augment_reflect") else "")
               + ")")
        if frame == "last_observed":
            aug += "; the shift is undone by the last observed frame, so only rotation and mirroring act"
    return (head + f"; attribute targets `{t.get('attr_target')}`; augmentation {aug}; batch {t.get('batch_size')}, "
            f"Adam lr {t.get('lr')}, seed {t.get('seed')}")


def command_lines(t: dict[str, Any], log: list[dict[str, Any]]) -> list[str]:
    """The training command and those that resumed it; per invocation, what the log says it ran."""
    if not t.get("command"):
        return []
    env = " ".join(f"{k}={v}" for k, v in sorted(t.get("environment", {}).items()))
    resumed = t.get("resumed_by", [])
    lines = ["Training command" + (f" and the {len(resumed)} that resumed it" if resumed else "")
             + " (from the file's `training` metadata):", "", "```sh",
             *(shown_command((env + " " if env else "") + c) for c in [t["command"], *resumed]), "```", ""]
    runs = invocations(log)
    if len(runs) == 1 + len(resumed) and len(runs) > 1:
        ran = lambda eps: (f"{eps[0]}–{eps[-1]}" if len(eps) > 1 else str(eps[0])) if eps else "none"  # noqa: E731
        lines += table(["invocation", "epochs it ran (from the log)", "how it ended", "BLAS GFLOP/s at start"],
                       [[i, ran(eps), f"`{reason}`" if reason else "interrupted (no `done` record: killed, or its "
                         "session ended; the next one resumed from its last checkpoint)",
                         gflops if gflops is not None else "—"] for i, (eps, gflops, reason) in enumerate(runs, 1)],
                       "rllr") + [""]
    return lines


def epoch_table(t: dict[str, Any]) -> list[str]:
    if not (t.get("final") or t.get("best")):
        return []
    final, best = t.get("final", {}), t.get("best", {})
    return [f"Losses and validation metrics, last epoch ({t.get('epochs')}) and best epoch ({t.get('best_epoch')}):",
            "", *table(["quantity", "last epoch", "best epoch"], [
                [f"{split}_{k}", *((pct if k in PCT_KEYS else num)(x.get(f"{split}_{k}")) for x in (final, best))]
                for split in ("train", "val") for k in LOSS_KEYS + (METRIC_KEYS if split == "val" else ())
                if f"{split}_{k}" in final or f"{split}_{k}" in best], "lrr"), ""]


def test_lines(path: str, t: dict[str, Any], bboxpred: str | None) -> list[str]:
    """A 3D file's test figures: train.py's at export and `bboxpred evaluate`'s on the same CSV."""
    rows: list[tuple[str, dict[str, Any]]] = []
    if t.get("test_metrics"):
        rows.append(("PyTorch, `train.py` at export",
                     {k.removeprefix("test_"): v for k, v in t["test_metrics"].items()}))
    note = cmd = ""
    if t.get("test") and bboxpred:
        cmd, res, why = evaluate(bboxpred, path, resolve(t["test"]), t.get("attr_target"))
        if res is not None:
            rows.append(("bboxpred evaluate (C++, float)", {
                **{k: res[k] for k in ("ade", "fde", "aiou", "fiou")}, "attr_acc": res.get("accuracy_all_steps"),
                "final_acc": res.get("accuracy")}))
        else:
            note = f"bboxpred evaluate not run: {why}"
    lines = []
    if rows:
        lines += [f"Test metrics on `{shown_path(t.get('test', ''))}` (pooled means over all samples; action accuracy "
                  f"against the {t.get('attr_target')} labels):", "",
                  *table(["computed by", "ADE (m)", "FDE (m)", "AIOU", "FIOU", "action, all steps", "action, last step"],
                         [[who, *(num(m.get(k)) for k in ("ade", "fde", "aiou", "fiou")), pct(m.get("attr_acc")),
                           pct(m.get("final_acc"))] for who, m in rows], "lrrrrrr"), ""]
        if cmd and not note:
            lines += ["```sh", cmd, "```", ""]
    if os.path.basename(t.get("train", "")).startswith("ethucy_loso_all_"):
        lines += loso_folds(t, bboxpred)
    if not t.get("test"):
        note = "The training named no test set (`--test`): see docs/results.md for test metrics"
    return lines + ([note + ".", ""] if note else [])


def uncertainty_block(path: str, t: dict[str, Any], bboxpred: str | None, out_dir: str = ".") -> list[str]:
    """The card's calibrated-uncertainty block (UNC_BEGIN / UNC_END), nothing without
    `uncertainty` metadata; a 2D file's coverage is on its val CSV (in-sample for σ)."""
    u = uncertainty_meta(path)
    if u is None:
        return []
    s1, s2, wa, wc = cv_figures(u)
    unit, horizon = unc_units(path), len(s1)
    doc = os.path.relpath(os.path.join(ROOT, "docs", "uncertainty.md"), out_dir)
    lines = [UNC_BEGIN, *report_md.prose(
        "weights_card", "unc_intro", doc=doc, u=u, unit=unit, dims=len(u["a"][0]) if u.get("a") else "D",
        dist=distribution_text(u.get("distribution", "?")), fitted=fitted_text(path, u), bands=bands_text()),
        "", *unc_step_table((s1, s2, wa, wc), unit), ""]
    lines += [*steps_note(horizon, "shown"),
              f"Cross-validated: **{bands_verdict(s1, s2)}**; **{sharpness_verdict(wa, wc)}**.", ""]
    two_d = unit == "px"
    data = t.get("val") if two_d else t.get("test")
    if not data:
        lines += [f"Test: {no_test_text(path)}.", ""]
    elif bboxpred:
        _, res, why = evaluate(bboxpred, path, resolve(data), None if two_d else t.get("attr_target"))
        fig = test_figures(res) if res is not None else None
        if res is None or fig is None or "uncertainty" not in res:
            lines += [f"Coverage on `{shown_path(data)}` not measured: "
                      + (why or "this bboxpred reports no per-step uncertainty figures") + ".", ""]
        else:
            what, held = evaluated_on(path, u, res)
            lines += [f"{'Test' if held else 'Not held out'}, `bboxpred evaluate` above on `{shown_path(data)}` "
                      f"({res['count']} samples), {what}: **{bands_verdict(fig[0], fig[1])}**; "
                      f"{coverage_text(res['uncertainty'], unit, ', ')}." + ("" if held else OUT_OF_SAMPLE),
                      ""]
    return lines + [UNC_END, ""]


def file_rows(path: str) -> list[tuple[str, str]]:
    """The card rows its file's bytes give."""
    size = os.path.getsize(path)
    return [("file", f"{size} bytes ({size / 2**20:.1f} MiB)"), ("sha256", f"`{sha256(path)}`")]


def refresh_card(lines: list[str], path: str, bboxpred: str | None, out_dir: str) -> list[str]:
    """An existing card with its `file` and `sha256` rows and uncertainty block regenerated,
    every other line as it was."""
    new = {f"| {k} | ": report_md.row([k, v]) for k, v in file_rows(path)}
    out = [next((v for k, v in new.items() if line.startswith(k)), line) for line in lines]
    if UNC_BEGIN in out and UNC_END in out:
        i, j = out.index(UNC_BEGIN), out.index(UNC_END)
        del out[i:j + 2 if j + 1 < len(out) and out[j + 1] == "" else j + 1]
    while out and out[-1] == "":
        out.pop()
    return out + [""] + uncertainty_block(path, training(path), bboxpred, out_dir)


def validation_2d(path: str, t: dict[str, Any], bboxpred: str | None) -> list[str]:
    """A 2D file's validation figures: train.py's, bboxpred's, the majority class's."""
    if not t.get("val"):
        return ["The training named no validation set: see docs/results.md.", ""]
    val = resolve(t["val"])
    rows: list[tuple[str, dict[str, Any]]] = []
    best = {k.removeprefix("val_"): v for k, v in t.get("best", {}).items() if k.startswith("val_")}
    if best:
        rows.append((f"PyTorch, `train.py` at the best epoch ({t.get('best_epoch')})", {
            **best, "state_accuracy": best.get("state_acc"), "intention_accuracy": best.get("intent_acc")}))
    res, cmd, note = None, "", ""
    if bboxpred:
        cmd, res, why = evaluate(bboxpred, path, val, None)
        if res is not None:
            rows.append(("bboxpred evaluate (C++, float)", res))
        else:
            note = f"bboxpred evaluate not run: {why}."
    maj = jaad_majority(val) if os.path.isfile(val) else None
    if maj is not None:
        m = maj["pooled"]
        rows.append(("majority class: \"not crossing\" everywhere (from the CSV's labels)", {
            "state_accuracy": m["state_accuracy"], "state_recall": 0.0, "intention_accuracy": m["intention_accuracy"]}))
    lines = [f"Validation metrics on `{shown_path(t['val'])}` (pooled means over all samples; the validation videos "
             "also selected the best epoch, and there is no test set: the public test videos are withheld):", ""]
    cells = []
    for who, m in rows:
        # Recall 0 with precision 1: no true positive and no false one, nothing predicted crossing.
        none_predicted = (who.startswith("majority") or (m is res and predicted_crossings(m) == 0)
                          or (m.get("state_recall") == 0 and m.get("state_precision") == 1))
        cells.append([who, *(f"{m[k]:.2f}" if isinstance(m.get(k), float) else "—" for k in ("ade", "fde")),
                      num(m.get("aiou")), num(m.get("fiou")), pct(m.get("state_accuracy")), pct(m.get("state_recall")),
                      "— (none predicted)" if none_predicted else pct(m.get("state_precision")),
                      pct(m.get("intention_accuracy"))])
    lines += table(["computed by", "ADE (px)", "FDE (px)", "AIOU", "FIOU", "state acc.", "recall", "precision",
                    "intention acc."], cells, "lrrrrrrrr") + [""]
    if cmd and res is not None:
        lines += ["```sh", cmd, "```", ""]
    if res is not None and predicted_crossings(res) == 0:
        lines += report_md.prose("weights_card", "no_crossing", res=res, maj=maj) + [""]
    elif res is None and best.get("state_recall") == 0:
        lines += ["**Warning: train.py's validation found no crossing predicted (recall 0)**: the state and "
                  "intention accuracies are those of always predicting \"not crossing\".", ""]
    if note:
        lines += [note, ""]
    return lines


def edit_cards(p: argparse.ArgumentParser, out: str, files: list[str], make: Any, bboxpred: str | None,
               out_dir: str) -> int:
    """--splice (make: the card maker) or --refresh-metadata (make None) of the given files' cards in out."""
    lines = read_lines(out)
    for f in files:
        head = card_heading(f)
        if head not in lines and make is None:
            p.error(f"--refresh-metadata: {out} has no card {head!r}; make it with --splice")
        # A card runs from its heading to the next card's; a new one goes before the paper's section.
        i = lines.index(head) if head in lines else first_line(lines, "## The paper")
        j = first_line(lines[i + 1:], "## ") + i + 1 if head in lines else i
        lines[i:j] = refresh_card(lines[i:j], f, bboxpred, out_dir) if make is None else make(f)
    write_lines_atomic(out, lines)
    print(f"wrote {out} ({len(files)} cards {'refreshed' if make is None else 'replaced'})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", nargs="*",
                   help="weights files (default: weights/*.safetensors, weights/previous/)")
    p.add_argument("--log", action="append", default=[], metavar="WEIGHTS=LOG",
                   help="log.jsonl of the run that made WEIGHTS (default: from its training command)")
    p.add_argument("--bboxpred", default=os.path.relpath(os.path.join(ROOT, "build", "cli", "bboxpred")),
                   help="binary for the test-set evaluation (default %(default)s)")
    p.add_argument("--no-evaluate", action="store_true", help="do not run bboxpred evaluate")
    p.add_argument("--plots-dir", default=os.path.join(ROOT, "docs"),
                   help="where the training-curve plots go, '' for none (default %(default)s)")
    p.add_argument("-o", "--out", default=os.path.join(ROOT, "weights", "README.md"),
                   help="card file to write (default %(default)s)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--refresh-metadata", action="store_true",
                      help="in the existing --out, regenerate only the given files' `file` and `sha256` "
                           "rows and uncertainty block (their metadata was edited; their other inputs are "
                           "not at hand)")
    mode.add_argument("--splice", action="store_true",
                      help="replace only the given files' cards in the existing --out (a new card goes "
                           "before the paper's section)")
    return p


def parse_logs(p: argparse.ArgumentParser, items: list[str]) -> dict[str, str]:
    """--log's WEIGHTS=LOG items, the logs keyed by their weights' real path."""
    logs: dict[str, str] = {}
    for item in items:
        w, sep, log = item.partition("=")
        if not sep:
            p.error(f"--log takes WEIGHTS=LOG, got {item!r}")
        logs[os.path.realpath(w)] = log
    return logs


def check_paths(p: argparse.ArgumentParser, a: argparse.Namespace, edit: bool, inputs: list[str],
                out_dir: str) -> None:
    """Refuses an --out or --plots-dir the cards cannot go to: the cards are written whole
    or not at all, and never over what they read (`inputs`)."""
    for wrong, why in (
            (any(report_md.same_file(a.out, f) for f in inputs),
             f"--out {a.out} is one of the files the cards are made from"),
            (not os.path.isdir(out_dir), f"--out {a.out}: no directory {out_dir}"),
            (edit and not os.path.isfile(a.out),
             f"--splice replaces cards in an existing --out; {a.out} is not a file"),
            (a.plots_dir and os.path.exists(a.plots_dir) and not os.path.isdir(a.plots_dir),
             f"--plots-dir {a.plots_dir} is not a directory")):
        if wrong:
            p.error(why)


def write_cards(out: str, files: list[str], make: Any, out_dir: str) -> int:
    """The whole card file: the header, the expected files not trained yet, a card per file
    (make: the card maker) and the paper's section."""
    shipped = {os.path.realpath(f) for f in files}
    missing = [e for e in EXPECTED if os.path.realpath(os.path.join(ROOT, e)) not in shipped
               and not os.path.exists(os.path.join(ROOT, e))]
    lines = report_md.prose("weights_card", "header", licence=LICENCE_LINE, paths=PATHS_LINE,
                            results=os.path.relpath(os.path.join(ROOT, "docs", "results.md"), out_dir),
                            formats=os.path.relpath(os.path.join(ROOT, "docs", "weights-format.md"), out_dir)) + [""]
    lines += ["Not trained yet: " + ", ".join(f"`{m}`" for m in missing) + ".", ""] if missing else []
    lines += [] if files else ["No weights file is shipped yet.", ""]
    write_lines_atomic(out, lines + [x for f in files for x in make(f)] + paper_section())
    print(f"wrote {out} ({len(files)} cards{', missing: ' + ', '.join(missing) if missing else ''})")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    edit = a.splice or a.refresh_metadata
    if edit and not a.weights:
        p.error("--splice and --refresh-metadata need the weights files whose cards to replace")
    # Relative paths: the cards quote them in commands that should run from the checkout.
    files = a.weights or [os.path.relpath(f) for d in ("weights", os.path.join("weights", "previous"))
                          for f in sorted(glob.glob(os.path.join(ROOT, d, "*.safetensors")))]
    logs = parse_logs(p, a.log)
    out_dir = os.path.dirname(os.path.abspath(a.out))
    check_paths(p, a, edit, [*files, *logs.values()], out_dir)
    bboxpred = None if a.no_evaluate else a.bboxpred
    make = lambda f: card(f, logs.get(os.path.realpath(f)), bboxpred, a.plots_dir or None, out_dir)  # noqa: E731
    if edit:
        return edit_cards(p, a.out, files, make if a.splice else None, bboxpred, out_dir)
    return write_cards(a.out, files, make, out_dir)


if __name__ == "__main__":
    sys.exit(main())
