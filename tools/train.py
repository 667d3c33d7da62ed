#!/usr/bin/python3
"""Train PV-LSTM (or P-LSTM) on PV-LSTM CSV samples and export a bboxpred weights file.

The paper's recipe (docs/reference-semantics.md; tools/README.md): Adam, ReduceLROnPlateau on
--monitor, loss = MSE of the future velocities plus the BCE of the attribute (--attribute) or
crossing (2D task) head. Training batches drop the last partial one, as the public loader
does; validation metrics are means over all samples. One JSON line per epoch goes to
<run-dir>/log.jsonl, and the best state is exported with a self-test. --resume continues
<run-dir>/checkpoint.pt and gives the uninterrupted run's weights bit for bit.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import os
import shlex
import sys
import time
from dataclasses import dataclass, field
from typing import Iterator, NamedTuple

# A pthread BLAS (OpenBLAS) would otherwise start one thread per core on a machine
# shared with others; it reads this when loaded, i.e. before numpy/torch import.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import read_columns, table_cell  # noqa: E402
from export_weights import (ExportError, export, format_number, parse_hardtanh_limit,  # noqa: E402
                            parse_image_size)
from input_norm import fold, input_stats, standardize  # noqa: E402
from metrics_ref import precision_score, recall_score  # noqa: E402
from pvlstm_torch import (DECODERS, HARDTANH_LIMIT, IMAGE_SIZE, INPUT_FRAMES, PVLSTM,  # noqa: E402
                          TASK_2D, TASKS, boxes_to_inputs, frame_origin, speed2pos)
from report_md import root_dir, sha256  # noqa: E402

EVAL_BATCH = 512


@dataclass
class Split:
    boxes: torch.Tensor            # [N, T_obs + T_pred, D]
    labels: torch.Tensor | None    # [N, T_pred, 3] attribute targets; 2D: [N, T_pred, 2] one-hot crossing
    intent: torch.Tensor | None = None  # 2D: [N] the per-sample label (1 = crosses in the future)

    def __len__(self) -> int:
        return self.boxes.shape[0]


def _read(path: str, cols: list[str]) -> dict[str, list[object]]:
    data = read_columns(path, cols, with_lines=True)
    if not data["line"]:
        raise ValueError(f"{path}: no samples")
    return data


def float32_boxes(path: str, lines: list[int], boxes: np.ndarray, observe: int) -> torch.Tensor:
    """Observed and future boxes [N, T, D] as the float32 tensor training uses; a finite
    float64 value past float32's range would be inf there, so a ValueError names its cell."""
    out = torch.from_numpy(boxes).float()
    bad = (~torch.isfinite(out)).any(dim=2).nonzero()
    if len(bad):
        n, t = (int(i) for i in bad[0])
        col = "bounding_box" if t < observe else "future_bounding_box"
        raise ValueError(f"{path}:{lines[n]}: column {col} holds a value beyond float32's range (about 3.4e38)")
    return out


def load_split(path: str, observe: int, predict: int, attr_target: str | None) -> Split:
    label_col = {"future": "future_label", "observed": "label", None: None}[attr_target]
    data = _read(path, ["bounding_box", "future_bounding_box"] + ([label_col] if label_col else []))
    # Label steps beyond T_pred are not used (the observed labels can be longer).
    wanted = [("bounding_box", observe, False), ("future_bounding_box", predict, False)]
    wanted += [(label_col, predict, True)] if label_col else []
    arrays = {col: np.stack([table_cell(path, line, col, cell, (steps, 3 if label else 6),
                                   "; --attr-target observed needs T_pred <= T_obs" if label else
                                   "; check --observe / --predict", label)
                             for line, cell in zip(data["line"], data[col])])
              for col, steps, label in wanted}
    labels = torch.from_numpy(arrays[label_col]).float() if label_col else None
    boxes = np.concatenate([arrays["bounding_box"], arrays["future_bounding_box"]], axis=1)
    return Split(float32_boxes(path, data["line"], boxes, observe), labels)


def load_split_2d(path: str, observe: int, predict: int) -> Split:
    """A JAAD CSV of the public dataset class: boxes (x, y, w, h), crossing_true, label."""
    data = _read(path, ["bounding_box", "future_bounding_box", "crossing_true", "label"])
    hint = "; check --observe / --predict (and that this is a 2D CSV)"
    boxes, crossing, intent = [], [], []
    for i, line in enumerate(data["line"]):
        obs_fut = (("bounding_box", observe), ("future_bounding_box", predict))
        boxes.append(np.concatenate([table_cell(path, line, col, data[col][i], (steps, 4), hint)
                                     for col, steps in obs_fut]))
        c = table_cell(path, line, "crossing_true", [data["crossing_true"][i]], (1, predict), hint)[0]
        if not np.isin(c, (0.0, 1.0)).all():
            raise ValueError(f"{path}:{line}: column crossing_true holds values other than 0 and 1")
        crossing.append(np.stack([1.0 - c, c], axis=1))
        try:
            intent.append(float(data["label"][i]))
        except (ValueError, TypeError):
            intent.append(math.nan)
        if intent[-1] not in (0.0, 1.0):
            raise ValueError(f"{path}:{line}: column label is {data['label'][i]!r}, expected 0 or 1")
    return Split(float32_boxes(path, data["line"], np.stack(boxes), observe),
                 torch.from_numpy(np.stack(crossing)).float(), torch.tensor(intent, dtype=torch.float32))


def split_batch(boxes: torch.Tensor, observe: int) -> tuple[torch.Tensor, ...]:
    """Window boxes -> (observed velocities, observed boxes, target velocities)."""
    obs, fut = boxes[:, :observe], boxes[:, observe:]
    speed, pos = boxes_to_inputs(obs)
    return speed, pos, torch.cat([fut[:, :1] - obs[:, -1:], fut[:, 1:] - fut[:, :-1]], dim=1)


def to_input_frame(boxes: torch.Tensor, observe: int, input_frame: str) -> torch.Tensor:
    """Whole windows translated into the frame the model sees (absolute: minus zero)."""
    return boxes - frame_origin(boxes[:, :observe], input_frame)


def augment(boxes: torch.Tensor, observe: int, max_angle: float, max_shift: float,
            gen: torch.Generator, reflect: bool = False, scale: float = 0.0) -> torch.Tensor:
    """Rotate each whole track about the vertical axis through its last observed centre
    (which keeps absolute positions, clamped at +-100 m, where the data is) and shift it
    on the ground; with reflect, mirror half of them (x -> -x about that pivot) first;
    with scale S > 0, multiply the ground displacements from the pivot and the box sizes
    by one factor uniform in [1 - S, 1 + S]. Heights stay."""
    n = boxes.shape[0]
    angle = (torch.rand(n, generator=gen) * 2.0 - 1.0) * max_angle
    shift = (torch.rand(n, 2, generator=gen) * 2.0 - 1.0) * max_shift
    c, s = torch.cos(angle)[:, None], torch.sin(angle)[:, None]
    pivot = boxes[:, observe - 1, [0, 2]]
    dx = boxes[:, :, 0] - pivot[:, :1]
    dz = boxes[:, :, 2] - pivot[:, 1:]
    if reflect:  # drawn only when asked, so runs without it keep their random stream
        dx = dx * torch.where(torch.rand(n, generator=gen) < 0.5, -1.0, 1.0)[:, None]
    out = boxes.clone()
    if scale > 0:  # drawn after the others, and only when asked, for the same reason
        factor = 1.0 + (torch.rand(n, generator=gen) * 2.0 - 1.0) * scale
        dx, dz = dx * factor[:, None], dz * factor[:, None]
        out[:, :, 3:] = boxes[:, :, 3:] * factor[:, None, None]
    out[:, :, 0] = pivot[:, :1] + c * dx - s * dz + shift[:, :1]
    out[:, :, 2] = pivot[:, 1:] + s * dx + c * dz + shift[:, 1:]
    return out


def hflip_2d(boxes: torch.Tensor, width: float, gen: torch.Generator) -> torch.Tensor:
    """2D: mirror half of the windows left-right, x -> width - x (a crossing stays one)."""
    flip = torch.rand(boxes.shape[0], generator=gen) < 0.5
    out = boxes.clone()
    out[flip, :, 0] = width - boxes[flip, :, 0]
    return out


def iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Axis-aligned IoU of (centre, size) boxes [..., 2c], unguarded like the reference."""
    c = a.shape[-1] // 2
    lo = torch.maximum(a[..., :c] - a[..., c:] / 2, b[..., :c] - b[..., c:] / 2)
    hi = torch.minimum(a[..., :c] + a[..., c:] / 2, b[..., :c] + b[..., c:] / 2)
    inter = torch.clamp(hi - lo, min=0.0).prod(dim=-1)
    return inter / (a[..., c:].prod(dim=-1) + b[..., c:].prod(dim=-1) - inter)


def add_box_sums(sums: dict[str, float], pred: torch.Tensor, fut: torch.Tensor) -> None:
    """Adds a batch's per-sample ADE, FDE, AIOU and FIOU (centre: the first half of a box)."""
    dist = torch.linalg.norm(pred[..., :fut.shape[-1] // 2] - fut[..., :fut.shape[-1] // 2], dim=-1)
    ious = iou(pred, fut)
    for key, v in zip(("ade", "fde", "aiou", "fiou"),
                      (dist.mean(dim=1), dist[:, -1], ious.mean(dim=1), ious[:, -1])):
        sums[key] += float(v.sum())


def recall_precision(state: torch.Tensor, truth: torch.Tensor) -> tuple[float, float]:
    """Of 0/1 crossing states, crossing positive; sklearn's zero_division=1."""
    s, t = state.numpy().ravel(), truth.numpy().ravel()
    return recall_score(t, s), precision_score(t, s)


def best_threshold(p: np.ndarray, y: np.ndarray) -> float:
    """The threshold t (crossing when P(crossing) > t) maximising the balanced accuracy of
    the 0/1 labels y, ties going to the higher F1, then to the one nearest 0.5. Candidates
    are midpoints between consecutive distinct probabilities, so that a rounding difference
    between PyTorch and bboxpred moves no sample across it; 0.5 when one class is absent."""
    y = np.asarray(y) > 0.5
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    u = np.unique(np.asarray(p, dtype=np.float64))
    if n_pos == 0 or n_neg == 0 or len(u) < 2:
        return 0.5
    cuts = (u[:-1] + u[1:]) / 2.0
    # Positives / negatives strictly above each cut.
    tp = n_pos - np.searchsorted(np.sort(np.asarray(p)[y]), cuts, side="right")
    fp = n_neg - np.searchsorted(np.sort(np.asarray(p)[~y]), cuts, side="right")
    bacc = 0.5 * (tp / n_pos + 1.0 - fp / n_neg)
    f1 = np.where(tp > 0, 2 * tp / np.maximum(2 * tp + fp + (n_pos - tp), 1), 0.0)
    best = np.lexsort((-np.abs(cuts - 0.5), f1, np.round(bacc, 12)))[-1]
    return float(cuts[best])


def intent_metrics(p: np.ndarray, y: np.ndarray, threshold: float | None = None) -> dict[str, float]:
    """The intention (last step's P(crossing) against the label) as a binary classifier: AUC
    and average precision, and at `threshold` (default: best_threshold's) balanced accuracy,
    F1, recall and precision; intent_bacc_05 at 0.5, the public argmax. NaN for one class."""
    from sklearn import metrics as skm  # only the 2D task needs sklearn
    y = (np.asarray(y) > 0.5).astype(int)
    both = 0 < y.sum() < len(y)
    t = best_threshold(p, y) if threshold is None else float(threshold)
    out = {"intent_auc": float(skm.roc_auc_score(y, p)) if both else math.nan,
           "intent_ap": float(skm.average_precision_score(y, p)) if both else math.nan,
           "intent_threshold": t}
    pred = (p > t).astype(int)
    out["intent_bacc"] = float(skm.balanced_accuracy_score(y, pred)) if both else math.nan
    out["intent_f1"] = float(skm.f1_score(y, pred, zero_division=0))
    out["intent_recall"] = float(skm.recall_score(y, pred, zero_division=1))
    out["intent_precision"] = float(skm.precision_score(y, pred, zero_division=1))
    out["intent_bacc_05"] = float(skm.balanced_accuracy_score(y, (p > 0.5).astype(int))) if both else math.nan
    return out


def constant_velocity(boxes: torch.Tensor, observe: int, two_d: bool) -> dict[str, float]:
    """ADE / FDE of the constant-velocity baseline (the centre moves on with the last
    observed velocity, the size is kept, no clamp) on whole windows."""
    obs, fut = boxes[:, :observe].double(), boxes[:, observe:].double()
    dim = 2 if two_d else 3
    v = obs[:, -1, :dim] - obs[:, -2, :dim]
    steps = torch.arange(1, fut.shape[1] + 1, dtype=torch.float64)[None, :, None]
    pred = obs[:, -1:, :dim] + steps * v[:, None]
    dist = torch.linalg.norm(pred - fut[..., :dim], dim=-1)
    return {"cv_ade": float(dist.mean()), "cv_fde": float(dist[:, -1].mean())}


class Trainer:
    def __init__(self, args: argparse.Namespace, pos_weight: float = 1.0) -> None:
        self.args = args
        self.attribute = args.attribute
        self.two_d = args.task == TASK_2D
        self.head = "crossing" if self.two_d else "attr"
        self.model = PVLSTM(args.hidden_size, box_dim=4 if self.two_d else 6, plstm=args.plstm)
        self.pos_weight = pos_weight  # 2D: --crossing-pos-weight's, of the training BCE
        self.ema: dict[str, torch.Tensor] | None = None  # --ema-decay: the averaged state

    def start_ema(self) -> None:
        self.ema = copy.deepcopy(self.model.state_dict()) if self.args.ema_decay > 0 else None

    def update_ema(self) -> None:
        d = self.args.ema_decay
        with torch.no_grad():
            for k, v in self.model.named_parameters():  # buffers (input_norm's) are constants
                self.ema[k].mul_(d).add_(v, alpha=1.0 - d)

    def evaluated_state(self) -> dict[str, torch.Tensor]:
        """The state validation sees: the average with --ema-decay, else the model's own."""
        return self.ema if self.ema is not None else self.model.state_dict()

    @contextlib.contextmanager
    def averaged(self) -> Iterator[None]:
        """The model holds the averaged weights (if any) inside, its own ones after."""
        if self.ema is None:
            yield
            return
        own = copy.deepcopy(self.model.state_dict())
        self.model.load_state_dict(self.ema)
        try:
            yield
        finally:
            self.model.load_state_dict(own)

    def losses(self, boxes: torch.Tensor, labels: torch.Tensor | None, pos_weight: float = 1.0,
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(velocity loss, head loss, velocities, head probabilities) of whole windows: the
        velocity MSE (2D: / 100, the public train_2d) and the head's per-step BCE averaged
        over the steps, i.e. one mean over all of them. pos_weight multiplies the BCE terms
        of the crossing steps, as BCEWithLogitsLoss's pos_weight does for the crossing
        column (with a softmax over two, both columns of a step are the same term)."""
        a = self.args
        speed, pos, target = split_batch(to_input_frame(boxes, a.observe, a.input_frame), a.observe)
        vel, probs = self.model(speed, pos, a.predict, decoder=a.decoder, attribute=self.attribute,
                                crossing=self.two_d, hardtanh_limit=a.hardtanh_limit)
        speed_loss = nn.functional.mse_loss(vel, target)
        if self.two_d:
            speed_loss = speed_loss / 100.0
        if probs is None:
            return speed_loss, torch.zeros(()), vel, None
        weight = None if pos_weight == 1.0 else 1.0 + (pos_weight - 1.0) * labels[..., 1:2].expand_as(labels)
        gamma = a.crossing_focal_gamma
        if not gamma:
            return speed_loss, nn.functional.binary_cross_entropy(probs, labels, weight=weight), vel, probs
        # Focal BCE (Lin et al. 2017): each step's term times (1 - p_true)^gamma, which
        # down-weights the many easy not-crossing steps.
        terms = nn.functional.binary_cross_entropy(probs, labels, reduction="none")
        # The floor keeps the gradient finite where P(true) rounds to 1 and gamma < 1.
        terms = terms * (1.0 - (probs * labels).sum(-1, keepdim=True)).clamp_min(1e-12).pow(gamma)
        return speed_loss, (terms if weight is None else terms * weight).mean(), vel, probs

    def evaluate(self, split: Split, threshold: float | None = None) -> dict[str, float]:
        """Means over the samples; 2D: the intention's metrics at `threshold` (intent_metrics)."""
        a, head = self.args, self.head
        keys = ["speed_loss", f"{head}_loss", "ade", "fde", "aiou", "fiou"]
        sums = dict.fromkeys(keys + (["state_acc", "intent_acc"] if self.two_d else ["attr_acc"]), 0.0)
        states, last_p = [], []
        self.model.eval()
        with torch.no_grad():
            for i in range(0, len(split), EVAL_BATCH):
                # In the model's frame: distances and IoUs are those of the absolute frame.
                boxes = to_input_frame(split.boxes[i:i + EVAL_BATCH], a.observe, a.input_frame)
                labels = None if split.labels is None else split.labels[i:i + EVAL_BATCH]
                intent = None if split.intent is None else split.intent[i:i + EVAL_BATCH]
                sl, hl, vel, probs = self.losses(boxes, labels)
                pred = speed2pos(vel, boxes[:, a.observe - 1], a.clamp == "reference", a.image_wh)
                add_box_sums(sums, pred, boxes[:, a.observe:])
                sums["speed_loss"] += float(sl) * boxes.shape[0]
                sums[f"{head}_loss"] += float(hl) * boxes.shape[0]
                if self.two_d:
                    state = (probs[..., 1] > probs[..., 0]).float()  # argmax, a tie giving 0
                    sums["state_acc"] += float((state == labels[..., 1]).float().mean(dim=1).sum())
                    sums["intent_acc"] += float((state[:, -1] == intent).float().sum())
                    states.append(state)
                    last_p.append(probs[:, -1, 1].double())
                elif probs is not None:
                    hit = (probs.argmax(-1) == labels.argmax(-1)).float()
                    sums["attr_acc"] += float(hit.mean(dim=1).sum())
        out = {k: v / len(split) for k, v in sums.items()}
        if self.two_d:
            recall_prec = recall_precision(torch.cat(states), split.labels[..., 1])
            out["state_recall"], out["state_precision"] = recall_prec
        out["loss"] = out["speed_loss"] + out[f"{head}_loss"]
        if self.two_d:
            out.update(intent_metrics(torch.cat(last_p).numpy(), split.intent.double().numpy(), threshold))
        elif not self.attribute:
            del out["attr_loss"], out["attr_acc"]
        return out

    def train_epoch(self, train: Split, opt: torch.optim.Optimizer, gen: torch.Generator) -> dict[str, float]:
        a = self.args
        self.model.train()
        batches = len(train) // a.batch_size
        if a.balanced_sampling:
            # As many samples as an epoch without it, drawn with replacement so that
            # crossing and not-crossing samples (label) are equally likely.
            y = train.intent > 0.5
            w = torch.where(y, 0.5 / y.sum(), 0.5 / (~y).sum()).double()
            order = torch.multinomial(w, batches * a.batch_size, replacement=True, generator=gen)
        else:
            order = torch.randperm(len(train), generator=gen)
        total = dict.fromkeys(("loss", "speed_loss", f"{self.head}_loss"), 0.0)
        for b in range(batches):
            idx = order[b * a.batch_size:(b + 1) * a.batch_size]
            boxes = train.boxes[idx]
            if a.augment:
                boxes = augment(boxes, a.observe, math.radians(a.augment_angle_deg), a.augment_shift, gen,
                                a.augment_reflect, a.augment_scale)
            if a.augment_hflip:
                boxes = hflip_2d(boxes, a.image_wh[0], gen)
            labels = None if train.labels is None else train.labels[idx]
            opt.zero_grad(set_to_none=True)
            sl, hl, _, _ = self.losses(boxes, labels, self.pos_weight)
            loss = sl + hl
            loss.backward()
            if a.grad_clip > 0:
                nn.utils.clip_grad_norm_(self.model.parameters(), a.grad_clip)
            opt.step()
            if self.ema is not None:
                self.update_ema()
            for key, v in zip(total, (loss, sl, hl)):
                total[key] += float(v)
        out = {k: v / max(batches, 1) for k, v in total.items()}
        if not (self.two_d or self.attribute):
            del out["attr_loss"]
        return out


def blas_gflops() -> float:
    """Speed of one decoder-sized matmul: torch on Debian links the reference BLAS unless an
    optimised libblas.so.3 is found first, ~15x slower; the log shows which a run had."""
    a, w = torch.randn(64, 512), torch.randn(2048, 512)
    a @ w.t()
    t = time.perf_counter()
    for _ in range(5):
        a @ w.t()
    return 5 * 2 * 64 * 512 * 2048 / (time.perf_counter() - t) / 1e9


def log_line(path: str, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")
    print(json.dumps(record), flush=True)


# Arguments that define the training trajectory: a resumed run must repeat them all.
RECIPE = ("observe", "predict", "fps", "attribute", "attr_target", "plstm", "hidden_size",
          "decoder", "clamp", "monitor", "batch_size", "lr", "lr_factor", "lr_patience", "lr_threshold",
          "grad_clip", "augment", "augment_angle_deg", "augment_shift", "augment_reflect", "input_frame",
          "seed", "threads", "task", "hardtanh_limit", "image_size", "lr_scheduler", "augment_scale",
          "crossing_pos_weight", "balanced_sampling", "augment_hflip", "standardize_inputs",
          "ema_decay", "crossing_focal_gamma", "weight_decay")
# Options added after checkpoints were written: a checkpoint without one had the default.
RECIPE_DEFAULTS = {"augment_reflect": False, "input_frame": "absolute", "hardtanh_limit": None,
                   "image_size": None, "lr_scheduler": "plateau", "augment_scale": 0.0,
                   "crossing_pos_weight": None, "balanced_sampling": False, "augment_hflip": False,
                   "standardize_inputs": False, "ema_decay": 0.0, "crossing_focal_gamma": 0.0,
                   "weight_decay": 0.0}
# Monitors that are maximised (2D intention): see monitor_score.
MAXIMISED = ("intent_auc", "intent_bacc")


def monitor_score(ev: dict[str, float], monitor: str, cv: dict[str, float]) -> float:
    """What the scheduler, early stop and best state minimise. intent_auc / intent_bacc:
    -value for an epoch whose validation ADE and FDE both beat constant velocity's (cv);
    any other scores max(ADE / CV ADE, FDE / CV FDE) >= 1, so it is never preferred to an
    eligible one, and while none is eligible the box error drives the early stop."""
    if monitor not in MAXIMISED:
        return ev[monitor]
    ratio = max(ev["ade"] / cv["cv_ade"], ev["fde"] / cv["cv_fde"])
    if ratio < 1.0 and math.isfinite(ev[monitor]):
        return -ev[monitor]
    return ratio


def save_atomic(obj: object, path: str) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    torch.save(obj, tmp)
    os.replace(tmp, path)


def fingerprint(args: argparse.Namespace) -> dict[str, object]:
    """What else decides the trajectory: the data's bytes and the numeric stack."""
    return {"data": {k: sha256(getattr(args, k)) for k in ("train", "val")},
            "environment": {"torch": torch.__version__,
                            **{k: os.environ.get(k) for k in ("LD_LIBRARY_PATH", "OPENBLAS_NUM_THREADS")}}}


def load_checkpoint(path: str) -> dict:
    try:
        # weights_only=False: the checkpoint holds Python records beside the tensors
        # (torch 1.13 defaults to it; later versions do not).
        ckpt = torch.load(path, weights_only=False)
        missing = [k for k in ("recipe", "data", "environment", "epoch", "model", "optimizer", "scheduler",
                               "generator", "torch_rng", "stop_reason", "best_state", "commands")
                   if k not in ckpt]
        if missing:
            raise KeyError(f"no {', '.join(missing)}")
    except FileNotFoundError:
        raise SystemExit(f"train.py: error: --resume: no checkpoint {path} (is it --run-dir's?)") from None
    except Exception as e:  # truncated, foreign or older files: torch raises many types
        raise SystemExit(f"train.py: error: {path}: not a train.py checkpoint ({type(e).__name__}: {e})") \
            from None
    return ckpt


def check_resumable(ckpt: dict, path: str, args: argparse.Namespace, recipe: dict, prints: dict) -> None:
    old = {**RECIPE_DEFAULTS, **ckpt["recipe"]}
    # Checkpoints from before --task (the ones RECIPE_DEFAULTS serves) are of a 3D task, told by --attribute.
    old.setdefault("task", "3D_bounding_box-attribute" if old.get("attribute") else "3D_bounding_box")
    changed = [f"--{k.replace('_', '-')} {old.get(k)!r} -> {v!r}"
               for k, v in recipe.items() if old.get(k) != v]
    changed += [f"--{k} {getattr(args, k)}: its contents changed (sha256)"
                for k, h in ckpt["data"].items() if prints["data"][k] != h]
    if changed:
        raise SystemExit(f"train.py: error: --resume: {path} was trained with other options or data: "
                         + "; ".join(changed))
    ema = ckpt.get("ema")  # --ema-decay's average: a checkpoint without it cannot go on averaging
    if args.ema_decay > 0 and not (isinstance(ema, dict) and ema.keys() == ckpt["model"].keys()):
        raise SystemExit(f"train.py: error: --resume: {path} holds no average of its model's weights (or one "
                         f"missing tensors) for --ema-decay {args.ema_decay} to continue; start afresh in "
                         "another --run-dir")
    if ckpt["environment"] != prints["environment"]:
        print(f"train.py: warning: {path} was written under {ckpt['environment']}, this is "
              f"{prints['environment']}: the result will not equal an uninterrupted run bit for bit",
              file=sys.stderr)
    reason, epoch, error = ckpt["stop_reason"], ckpt["epoch"], f"train.py: error: --resume: {path}"
    if reason == "non_finite_loss":
        raise SystemExit(f"{error} stopped on a non-finite loss at epoch {epoch + 1}")
    if reason == "early_stop" and epoch - ckpt["best_epoch"] >= args.early_stop:
        raise SystemExit(f"{error} stopped early after epoch {epoch} (best {ckpt['best_epoch']}); a larger "
                         "--early-stop would let it go on")
    if epoch >= args.max_epochs:
        raise SystemExit(f"{error} has run {epoch} epochs; raise --max-epochs to go on")


def state_at_threshold(trainer: Trainer, split: Split, threshold: float) -> dict[str, float]:
    """The per-step crossing state (P(crossing) > threshold) against crossing_true and the
    intention against label, at the exported threshold (the argmax's are state_acc / intent_acc)."""
    trainer.model.eval()
    with torch.no_grad():
        probs = torch.cat([trainer.losses(split.boxes[i:i + EVAL_BATCH], split.labels[i:i + EVAL_BATCH])[3]
                           for i in range(0, len(split), EVAL_BATCH)])
    state = (probs[..., 1].double() > threshold).double()
    truth = split.labels[..., 1].double()
    recall, precision = recall_precision(state, truth)
    return {"state_acc_thr": float((state == truth).double().mean()),
            "state_recall_thr": recall, "state_precision_thr": precision,
            "intent_acc_thr": float((state[:, -1] == split.intent.double()).double().mean())}


class RunPaths(NamedTuple):
    """The files of --run-dir."""
    log: str
    checkpoint: str
    best: str


@dataclass
class Progress:
    """The epochs' bookkeeping that a checkpoint carries across a resume."""
    commands: list[str]  # the first invocation's, then each resume's
    epochs_run: int = 0
    best_val: float = math.inf
    best_epoch: int = -1
    best_state: dict[str, torch.Tensor] | None = None
    best_record: dict = field(default_factory=dict)
    last_record: dict = field(default_factory=dict)
    epoch_times: list[float] = field(default_factory=list)
    prior_seconds: float = 0.0  # the training time of the invocations before this one
    stop_reason: str = "max_epochs"


class Session:
    """One invocation's training: the optimisation state beside the trainer's model (Adam,
    the scheduler, the shuffling generator), the Progress, and the checkpoint of each epoch."""

    def __init__(self, args: argparse.Namespace, trainer: Trainer, paths: RunPaths, recipe: dict,
                 prints: dict, command: str) -> None:
        self.args = args
        self.trainer = trainer
        self.paths = paths
        self.recipe = recipe
        self.prints = prints
        wd = args.weight_decay
        self.opt = (torch.optim.AdamW(trainer.model.parameters(), lr=args.lr, weight_decay=wd) if wd
                    else torch.optim.Adam(trainer.model.parameters(), lr=args.lr))
        # --lr-scheduler none (the public code's default): a plateau scheduler that never fires,
        # so that checkpoints keep one layout.
        self.sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
            self.opt, mode="min", factor=args.lr_factor, threshold=args.lr_threshold,
            patience=args.lr_patience if args.lr_scheduler == "plateau" else 10**9)
        self.gen = torch.Generator().manual_seed(args.seed)
        self.progress = Progress([command])
        self.t0 = math.nan  # run_epochs() starts the clock: --max-minutes budgets its epochs

    def resume(self, ckpt: dict, command: str) -> None:
        """Every piece of state the next epoch reads, so that a resumed run is the
        uninterrupted one, bit for bit (tests/test_tools.py checks it)."""
        self.trainer.model.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["optimizer"])
        self.sched.load_state_dict(ckpt["scheduler"])
        self.gen.set_state(ckpt["generator"])
        self.trainer.ema = ckpt["ema"] if self.args.ema_decay > 0 else None  # check_resumable checked it
        torch.set_rng_state(ckpt["torch_rng"])
        self.progress = Progress(
            commands=ckpt["commands"] + [command], epochs_run=ckpt["epoch"],
            best_val=ckpt["best_val"], best_epoch=ckpt["best_epoch"], best_state=ckpt["best_state"],
            best_record=ckpt["best_record"], last_record=ckpt["last_record"],
            epoch_times=ckpt["epoch_times"], prior_seconds=ckpt["train_seconds"])
        # So that the next resume lists this one even if it runs no epoch.
        ckpt["commands"] = self.progress.commands
        save_atomic(ckpt, self.paths.checkpoint)

    def seconds(self) -> float:
        """The training time of the run so far, over all its invocations."""
        return self.progress.prior_seconds + time.time() - self.t0

    def run_epochs(self, train: Split, val: Split, cv: dict[str, float]) -> None:
        """The epochs up to --max-epochs, an early stop, the time budget or a non-finite loss."""
        a, p = self.args, self.progress
        self.t0 = time.time()
        prior_epochs = len(p.epoch_times)
        for epoch in range(p.epochs_run + 1, a.max_epochs + 1):
            if a.max_minutes > 0 and p.epoch_times:
                # Stop before an epoch that would overrun the budget (the slowest one of this
                # invocation, or before its first one of the resumed run, is the estimate:
                # the machine is shared and epoch times wander).
                slowest = max(p.epoch_times[prior_epochs:] or p.epoch_times)
                if time.time() - self.t0 + slowest > a.max_minutes * 60.0:
                    p.stop_reason = "time_budget"
                    return
            record, score = self.run_epoch(epoch, train, val, cv)
            if not math.isfinite(record["train_loss"]) or not math.isfinite(record["val_loss"]):
                log_line(self.paths.log, record)
                self.stop_on_non_finite_loss()
                return
            if score < p.best_val:
                p.best_val, p.best_epoch, p.best_record = score, epoch, record
                p.best_state = copy.deepcopy(self.trainer.evaluated_state())  # copied only when it is kept
                save_atomic(fold(p.best_state), self.paths.best)  # the public module's keys
            record["best_epoch"] = p.best_epoch
            log_line(self.paths.log, record)
            finished = ("early_stop" if epoch - p.best_epoch >= a.early_stop
                        else "max_epochs" if epoch == a.max_epochs else None)
            self.save_checkpoint(epoch, finished)
            if finished == "early_stop":
                p.stop_reason = finished
                return

    def run_epoch(self, epoch: int, train: Split, val: Split, cv: dict[str, float]) -> tuple[dict, float]:
        """Trains an epoch, validates and steps the scheduler: (the epoch's record, its monitor score)."""
        p = self.progress
        te = time.time()
        tr = self.trainer.train_epoch(train, self.opt, self.gen)
        with self.trainer.averaged():
            ev = self.trainer.evaluate(val)
        score = monitor_score(ev, self.args.monitor, cv)
        self.sched.step(score)
        p.epoch_times.append(time.time() - te)
        p.epochs_run = epoch
        p.last_record = {"epoch": epoch, **{f"train_{k}": v for k, v in tr.items()},
                         **{f"val_{k}": v for k, v in ev.items()},
                         "lr": self.opt.param_groups[0]["lr"], "seconds": round(p.epoch_times[-1], 2)}
        return p.last_record, score

    def stop_on_non_finite_loss(self) -> None:
        self.progress.stop_reason = "non_finite_loss"
        # Only the reason: the checkpoint keeps the last finite state.
        if os.path.exists(self.paths.checkpoint):
            c = load_checkpoint(self.paths.checkpoint)
            c["stop_reason"] = self.progress.stop_reason
            save_atomic(c, self.paths.checkpoint)

    def save_checkpoint(self, epoch: int, finished: str | None) -> None:
        p = self.progress
        save_atomic({"recipe": self.recipe, **self.prints, "epoch": epoch, "stop_reason": finished,
                     "model": self.trainer.model.state_dict(), "optimizer": self.opt.state_dict(),
                     "scheduler": self.sched.state_dict(), "generator": self.gen.get_state(),
                     "torch_rng": torch.get_rng_state(), "ema": self.trainer.ema, "best_val": p.best_val,
                     "best_epoch": p.best_epoch,
                     "best_state": p.best_state, "best_record": p.best_record, "last_record": p.last_record,
                     "epoch_times": p.epoch_times, "commands": p.commands,
                     "train_seconds": self.seconds()}, self.paths.checkpoint)

    def summary(self, train: Split, val: Split, cv: dict[str, float], stats: dict | None) -> dict[str, object]:
        """The run's description and results: log.jsonl's done record, the exported file's `training`."""
        args, p = self.args, self.progress
        return {
            "command": p.commands[0], "resumed_by": p.commands[1:], "seed": args.seed, "epochs": p.epochs_run,
            "best_epoch": p.best_epoch, "stop_reason": p.stop_reason, "monitor": f"val_{args.monitor}",
            "max_epochs": args.max_epochs, "early_stop": args.early_stop, "max_minutes": args.max_minutes,
            "mean_epoch_seconds": round(sum(p.epoch_times) / len(p.epoch_times), 2),
            "train_minutes": round(self.seconds() / 60.0, 2),
            "train": args.train, "val": args.val, "train_samples": len(train), "val_samples": len(val),
            "batch_size": args.batch_size, "lr": args.lr, "augment": args.augment, "fps": args.fps,
            **({"ema_decay": args.ema_decay} if args.ema_decay else {}),
            **({"weight_decay": args.weight_decay} if args.weight_decay else {}),
            "input_frame": args.input_frame,
            **({"augment_angle_deg": args.augment_angle_deg, "augment_shift": args.augment_shift,
                "augment_reflect": args.augment_reflect} if args.augment else {}),
            **({"augment_scale": args.augment_scale} if args.augment and args.augment_scale > 0 else {}),
            **{f"val_{k}": v for k, v in cv.items()},
            "attr_target": attr_target(args), "model": "P-LSTM" if args.plstm else "PV-LSTM",
            **({"task": args.task, "hardtanh_limit": args.hardtanh_limit, "image_size": args.image_size,
                "lr_scheduler": args.lr_scheduler, "crossing_pos_weight": self.trainer.pos_weight,
                "crossing_pos_weight_option": args.crossing_pos_weight,
                "balanced_sampling": args.balanced_sampling, "augment_hflip": args.augment_hflip,
                **({"crossing_focal_gamma": args.crossing_focal_gamma} if args.crossing_focal_gamma else {})}
               if self.trainer.two_d else {}),
            **({"standardize_inputs": {k: {"mean": m.tolist(), "std": sd.tolist()}
                                       for k, (m, sd) in stats.items()}} if stats else {}),
            "environment": {k: v for k, v in self.prints["environment"].items()
                            if k != "torch" and v is not None},
            "final": {k: v for k, v in p.last_record.items() if k.startswith(("train_", "val_"))},
            "best": {k: v for k, v in p.best_record.items() if k.startswith(("train_", "val_"))},
        }

    def best_results(self, val: Split, test: Split | None) -> tuple[dict[str, object], float | None]:
        """The best state's figures that the summary adds, and the exported crossing threshold (2D)."""
        out, threshold = {}, None
        if self.trainer.two_d:
            # The decision threshold of the exported file, chosen on the validation samples
            # with the best state (best_threshold); the per-step crossing state at it too.
            threshold = out["crossing_threshold"] = self.progress.best_record["val_intent_threshold"]
            out["crossing_threshold_rule"] = ("maximises the validation balanced accuracy of the intention "
                                              "(last step's P(crossing) > threshold against label)")
            at = state_at_threshold(self.trainer, val, threshold)
            out["best_at_threshold"] = {f"val_{k}": v for k, v in at.items()}
        if test is not None:
            out["test"] = self.args.test
            # 2D: the intention at the exported threshold.
            out["test_metrics"] = {f"test_{k}": v for k, v in self.trainer.evaluate(test, threshold).items()}
            test_cv = constant_velocity(test.boxes, self.args.observe, self.trainer.two_d)
            out["test_constant_velocity"] = {f"test_{k}": v for k, v in test_cv.items()}
        return out, threshold


def attr_target(args: argparse.Namespace) -> str | None:
    """The attribute labels trained on: --attr-target's, none without the attribute head."""
    return args.attr_target if args.attribute else None


def load_task_split(path: str, args: argparse.Namespace) -> Split:
    if args.task == TASK_2D:
        return load_split_2d(path, args.observe, args.predict)
    return load_split(path, args.observe, args.predict, attr_target(args))


def load_data(args: argparse.Namespace) -> tuple[dict[str, object], Split, Split, Split | None]:
    """(fingerprint, --train, --val and --test samples); a SystemExit names what cannot be
    read or is too small to train on."""
    try:
        prints = fingerprint(args)
        train, val, test = (load_task_split(p, args) if p else None for p in (args.train, args.val, args.test))
    except (OSError, ValueError) as e:
        raise SystemExit(f"train.py: error: {e}") from None
    if len(train) < args.batch_size:
        raise SystemExit(f"{args.train}: {len(train)} samples, fewer than one batch of {args.batch_size}")
    return prints, train, val, test


def checkpoint_to_resume(args: argparse.Namespace, path: str) -> dict | None:
    """--resume's checkpoint, or None for a fresh run, which a run already in --run-dir refuses."""
    if args.resume:
        return load_checkpoint(path)
    if os.path.exists(path):
        # Never overwrite a run (perhaps hours of it) because --resume was forgotten.
        raise SystemExit(f"train.py: error: {args.run_dir} holds a run ({path}); add --resume to "
                         "continue it, or give another --run-dir (or delete that one) to start afresh")
    return None


def crossing_pos_weight(args: argparse.Namespace, train: Split) -> float:
    """--crossing-pos-weight as a number (1 without it, the public loss)."""
    if args.crossing_pos_weight is None:
        return 1.0
    if args.crossing_pos_weight != "auto":
        return float(args.crossing_pos_weight)
    # Of the elements the BCE weighs: the future steps of the training samples.
    pos = float(train.labels[..., 1].sum())
    if pos == 0:
        raise SystemExit(f"train.py: error: --crossing-pos-weight auto: {args.train} has no crossing")
    return (train.labels[..., 1].numel() - pos) / pos


def prepare_run_dir(args: argparse.Namespace, paths: RunPaths, ckpt: dict | None, recipe: dict,
                    prints: dict) -> None:
    """Checks that a resumed run may go on; a fresh one removes what an earlier run left."""
    os.makedirs(args.run_dir, exist_ok=True)  # only for data that loaded: a refusal leaves nothing
    if ckpt is not None:
        check_resumable(ckpt, paths.checkpoint, args, recipe, prints)
        return
    for stale in (paths.log, paths.best):  # a run directory describes one run
        if os.path.exists(stale):
            os.remove(stale)


def new_trainer(args: argparse.Namespace, train: Split, pos_weight: float) -> tuple[Trainer, dict | None]:
    """The untrained model, and with --standardize-inputs the statistics its inputs are
    standardised by (of the unaugmented training windows, in the model's frame)."""
    trainer = Trainer(args, pos_weight)
    stats = None
    if args.standardize_inputs:
        speed, pos, _ = split_batch(to_input_frame(train.boxes, args.observe, args.input_frame), args.observe)
        stats = input_stats(speed, pos)
        standardize(trainer.model, stats)
    trainer.start_ema()
    return trainer, stats


def export_best(args: argparse.Namespace, best_state: dict[str, torch.Tensor], summary: dict,
                threshold: float | None) -> None:
    """--out from the best state; save_file writes atomically, so it is never half written."""
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    extra = {"training": json.dumps(summary, sort_keys=True), "producer": "bboxpred tools/train.py",
             "source": f"trained on {os.path.basename(args.train)}",
             **({"crossing_threshold": format_number(threshold)} if args.task == TASK_2D else {})}
    export({k: v.detach().cpu() for k, v in fold(best_state).items()}, args.out, task=args.task,
           observe=args.observe, predict=args.predict, decoder=args.decoder, clamp=args.clamp,
           dtype=args.export_dtype, selftest_count=args.selftest_count, seed=args.seed, fps=args.fps,
           input_frame=args.input_frame, hardtanh_limit=args.hardtanh_limit, image_size=args.image_wh,
           extra_metadata=extra)


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    paths = RunPaths(*(os.path.join(args.run_dir, f) for f in ("log.jsonl", "checkpoint.pt", "best.pt")))
    command = shlex.join([sys.executable, *sys.argv])
    two_d = args.task == TASK_2D
    recipe = {k: getattr(args, k) for k in RECIPE}
    ckpt = checkpoint_to_resume(args, paths.checkpoint)
    t_load = time.time()
    prints, train, val, test = load_data(args)
    cv = constant_velocity(val.boxes, args.observe, two_d)
    pos_weight = crossing_pos_weight(args, train)
    prepare_run_dir(args, paths, ckpt, recipe, prints)
    log_line(paths.log, {"event": "resume" if ckpt else "start", "command": command, "task": args.task,
                         "input_frame": args.input_frame, "train_samples": len(train),
                         "val_samples": len(val), "test_samples": len(test) if test else 0,
                         "load_seconds": round(time.time() - t_load, 2),
                         "blas_gflops": round(blas_gflops(), 1),
                         **{f"val_{k}": v for k, v in cv.items()},
                         **({"crossing_pos_weight": pos_weight} if two_d else {})})
    # After blas_gflops: both draw from torch's generator, the model's initialisation second.
    trainer, stats = new_trainer(args, train, pos_weight)
    session = Session(args, trainer, paths, recipe, prints, command)
    if ckpt:
        session.resume(ckpt, command)
    session.run_epochs(train, val, cv)
    p = session.progress
    if p.best_state is None:
        raise SystemExit("no epoch finished with a finite validation loss; nothing exported")

    trainer.model.load_state_dict(p.best_state)
    summary = session.summary(train, val, cv, stats)
    results, threshold = session.best_results(val, test)
    summary.update(results)
    log_line(paths.log, {"event": "done", **summary})
    export_best(args, p.best_state, summary, threshold)
    print(f"wrote {args.out} (best epoch {p.best_epoch} of {p.epochs_run}, {p.stop_reason})", flush=True)
    return 0


class _Help(argparse.RawDescriptionHelpFormatter):
    def _get_help_string(self, action: argparse.Action) -> str:
        """The help, and the default of an option that has one."""
        if action.default in (None, argparse.SUPPRESS) or action.default is False:
            return action.help
        return f"{action.help} (default %(default)s)"


def add_data_options(p: argparse.ArgumentParser) -> None:
    """The files, the windows and the task."""
    p.add_argument("--train", required=True, help="training CSV")
    p.add_argument("--val", required=True, help="validation CSV (scheduler, early stop, best state)")
    p.add_argument("--test", help="test CSV, evaluated once with the best state")
    p.add_argument("--out", required=True, help="weights file to write (.safetensors)")
    p.add_argument("--run-dir", help="for log.jsonl, checkpoint.pt, best.pt ($BBOXPRED_RUNS/<out name>)")
    p.add_argument("--observe", type=int, required=True, help="observed steps T_obs of the CSV")
    p.add_argument("--predict", type=int, required=True, help="predicted steps T_pred of the CSV")
    p.add_argument("--fps", type=float, help="frame rate of the CSV (required for 3D; 2D default 30)")
    p.add_argument("--task", choices=TASKS, help="default 3D_bounding_box (-attribute with --attribute)")
    p.add_argument("--attribute", action="store_true", help="train the attribute head too")
    p.add_argument("--hardtanh-limit", type=float,
                   help="2D: bound of the predicted velocities, px (default 100)")
    p.add_argument("--image-size", help="2D: WxH frame of the position clamp, px (default 1920x1080)")


def add_training_options(p: argparse.ArgumentParser) -> None:
    """The model, its evaluation and its optimisation."""
    p.add_argument("--lr-scheduler", choices=("plateau", "none"), default="plateau",
                   help="ReduceLROnPlateau, or the public code's constant rate")
    p.add_argument("--attr-target", choices=("future", "observed"), default="future",
                   help="attribute labels: the future frames', or the public loader's observed ones")
    p.add_argument("--plstm", action="store_true", help="P-LSTM: velocity encoder only")
    p.add_argument("--hidden-size", type=int, default=512, help="LSTM hidden size H")
    p.add_argument("--decoder", choices=DECODERS, help="default last_velocity for 3D, feedback for 2D")
    p.add_argument("--clamp", choices=("reference", "none"), default="reference",
                   help="clamp of predicted positions in metrics and the self-test")
    p.add_argument("--monitor", choices=("loss", "speed_loss", "ade") + MAXIMISED, default="loss",
                   help="validation quantity of the scheduler, early stop and best state (2D intent_*: "
                        "maximised over the epochs whose ADE and FDE beat constant velocity's)")
    p.add_argument("--max-epochs", type=int, default=100, help="epoch limit")
    p.add_argument("--early-stop", type=int, default=15, help="stop after N epochs without a better one")
    p.add_argument("--max-minutes", type=float, default=0.0, help="stop before an epoch exceeds it; 0: none")
    p.add_argument("--batch-size", type=int, default=64, help="training batch")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    p.add_argument("--weight-decay", type=float, default=0.0,
                   help="AdamW's decoupled weight decay; 0: Adam, as in the paper")
    p.add_argument("--lr-factor", type=float, default=0.1, help="ReduceLROnPlateau factor")
    p.add_argument("--lr-patience", type=int, default=10, help="ReduceLROnPlateau patience")
    p.add_argument("--lr-threshold", type=float, default=1e-8, help="ReduceLROnPlateau threshold")
    p.add_argument("--grad-clip", type=float, default=0.0, help="gradient norm clip, 0: off as in the paper")


def add_variant_options(p: argparse.ArgumentParser) -> None:
    """Departures from the paper's recipe, each off by default."""
    p.add_argument("--augment", action="store_true", help="3D: rotate whole tracks about the vertical, shift")
    p.add_argument("--augment-angle-deg", type=float, default=180.0, help="largest rotation")
    p.add_argument("--augment-shift", type=float, default=2.0, help="largest shift per ground axis, m")
    p.add_argument("--augment-reflect", action="store_true", help="with --augment, mirror half the tracks")
    p.add_argument("--augment-scale", type=float, default=0.0,
                   help="with --augment, also scale ground displacements and sizes by U[1 - S, 1 + S]")
    p.add_argument("--crossing-pos-weight", metavar="W",
                   help="2D: weight (> 0, or auto: not-crossing / crossing steps of --train) of the crossing "
                        "steps in the training BCE; default 1, the public loss")
    p.add_argument("--balanced-sampling", action="store_true",
                   help="2D: draw batches with replacement, crossing and not-crossing equally likely")
    p.add_argument("--augment-hflip", action="store_true", help="2D: mirror half the windows left-right")
    p.add_argument("--crossing-focal-gamma", type=float, default=0.0, metavar="G",
                   help="2D: focal BCE, each step's term times (1 - P(true state))^G (0: the plain BCE)")
    p.add_argument("--ema-decay", type=float, default=0.0,
                   help="validate and export an exponential moving average of the weights, updated "
                        "every step with this decay (0: off, the last step's weights)")
    p.add_argument("--standardize-inputs", action="store_true",
                   help="train on inputs standardised by the training windows' mean and std, folded "
                        "into the exported input weights (tools/input_norm.py)")
    p.add_argument("--input-frame", choices=INPUT_FRAMES, default="absolute",
                   help="3D: the frame of the boxes the model sees (written to the metadata)")


def add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --run-dir (same options; --max-minutes budgets this invocation)")
    p.add_argument("--seed", type=int, default=0, help="torch, numpy and shuffling seed")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--export-dtype", default="F32", help="tensor dtype of the weights file")
    p.add_argument("--selftest-count", type=int, default=4, help="self-test samples in the weights file")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Help)
    # --help lists the options in this order.
    add_data_options(p)
    add_training_options(p)
    add_variant_options(p)
    add_run_options(p)
    return p


def check_2d_options(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """Refuses the 3D options and fills in the 2D defaults; --crossing-pos-weight and
    --image-size become the text of their numbers, as the recipe records them."""
    if a.plstm or a.augment or a.input_frame != "absolute":
        p.error("--plstm, --augment and --input-frame are for the 3D tasks")
    if a.crossing_pos_weight not in (None, "auto"):
        try:
            w = float(a.crossing_pos_weight)
        except ValueError:
            w = math.nan
        if not (math.isfinite(w) and w > 0):
            p.error(f"--crossing-pos-weight must be a finite number > 0 or auto, got {a.crossing_pos_weight!r}")
        a.crossing_pos_weight = format_number(w)
    if not (math.isfinite(a.crossing_focal_gamma) and a.crossing_focal_gamma >= 0):
        p.error(f"--crossing-focal-gamma must be a finite number >= 0, got {a.crossing_focal_gamma}")
    try:
        limit = a.hardtanh_limit
        a.hardtanh_limit = parse_hardtanh_limit(HARDTANH_LIMIT if limit is None else limit)
        a.image_wh = parse_image_size(a.image_size or IMAGE_SIZE)
    except ExportError as e:
        p.error(str(e))
    a.image_size = f"{format_number(a.image_wh[0])}x{format_number(a.image_wh[1])}"
    a.fps = 30.0 if a.fps is None else a.fps
    a.decoder = a.decoder or "feedback"


def check_3d_options(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """Refuses the 2D options and fills in the 3D defaults."""
    if a.hardtanh_limit is not None or a.image_size is not None:
        p.error("--hardtanh-limit and --image-size are for the 2D task")
    if a.fps is None:
        p.error("the following arguments are required: --fps")
    if a.crossing_pos_weight is not None or a.balanced_sampling or a.augment_hflip or a.crossing_focal_gamma:
        p.error("--crossing-pos-weight, --crossing-focal-gamma, --balanced-sampling and --augment-hflip "
                "are for the 2D task")
    if a.monitor in MAXIMISED:
        p.error(f"--monitor {a.monitor} is for the 2D task")
    a.decoder = a.decoder or "last_velocity"
    a.image_wh = None


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = build_parser()
    a = p.parse_args(argv)
    if a.task is None:
        a.task = "3D_bounding_box-attribute" if a.attribute else "3D_bounding_box"
    elif a.task == "3D_bounding_box-attribute":
        a.attribute = True
    elif a.attribute:
        p.error(f"--attribute contradicts --task {a.task}")
    if a.task == TASK_2D:
        check_2d_options(p, a)
    else:
        check_3d_options(p, a)
    if a.observe < 2 or a.predict < 1:
        p.error("need --observe >= 2 and --predict >= 1")
    if a.max_epochs < 1 or a.early_stop < 1 or a.batch_size < 1:
        p.error("--max-epochs, --early-stop and --batch-size must be positive")
    if (a.augment_reflect or a.augment_scale != 0.0) and not a.augment:
        p.error("--augment-reflect and --augment-scale need --augment")
    if not (math.isfinite(a.weight_decay) and a.weight_decay >= 0):
        p.error(f"--weight-decay must be a finite number >= 0, got {a.weight_decay}")
    if a.lr * a.weight_decay >= 1.0:  # each step multiplies the weights by 1 - lr * W
        p.error(f"--lr times --weight-decay must be below 1, got {a.lr:g} * {a.weight_decay:g}")
    if not (0.0 <= a.ema_decay < 1.0):
        p.error(f"--ema-decay must be in [0, 1), got {a.ema_decay}")
    if not (0.0 <= a.augment_scale < 1.0):
        p.error(f"--augment-scale must be in [0, 1), got {a.augment_scale}")
    if a.run_dir is None:  # no machine path; out/ is ignored by git
        a.run_dir = os.path.join(root_dir("BBOXPRED_RUNS"), os.path.splitext(os.path.basename(a.out))[0])
    return a


if __name__ == "__main__":
    sys.exit(run(parse_args()))
