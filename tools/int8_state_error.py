#!/usr/bin/python3
"""Where the int8 path's box error comes from (docs/bf16-accuracy.md): a 3D weights
file's box path in float64 PyTorch on the input's observed tracks, exact and with
WeightsForm::Int8's rounding emulated (to nearest, ties to even, as the C++ quantizer):
int8 weight_hh alone, and the hidden state to int8 per pedestrian and step (bboxpred's),
per 32 units, or in two int8 passes. Prints a Markdown table of the largest and the
99.9th-percentile box difference from the exact run, in metres.
"""
from __future__ import annotations

import argparse
import ast
import csv
import sys
from typing import Callable

import numpy as np
import torch

import pvlstm_torch
import safetensors_io

Quantizer = Callable[[torch.Tensor], torch.Tensor]


def int8_rows(w: torch.Tensor) -> torch.Tensor:
    """Symmetric int8 with one scale per row, back in float."""
    s = w.abs().amax(1, keepdim=True) / 127
    s = torch.where(s > 0, s, torch.ones_like(s))
    return torch.round(w / s).clamp(-127, 127) * s


def grouped(group: int | None) -> Quantizer:
    """The state to int8 with one scale per `group` units (None: per pedestrian)."""
    def q(h: torch.Tensor) -> torch.Tensor:
        g = group or h.shape[1]
        hs = h.reshape(h.shape[0], -1, g)
        s = hs.abs().amax(2, keepdim=True) / 127
        s = torch.where(s > 0, s, torch.ones_like(s))
        return (torch.round(hs / s) * s).reshape(h.shape)
    return q


def two_passes(h: torch.Tensor) -> torch.Tensor:
    q = grouped(None)(h)
    return q + grouped(None)(h - q)


VARIANTS: tuple[tuple[str, Quantizer | None], ...] = (  # each with weight_hh in int8
    ("weights only (hidden state exact)", None),
    ("per pedestrian (bboxpred's scheme)", grouped(None)),
    ("per 32 units", grouped(32)),
    ("two int8 passes (state and residual)", two_passes),
)


def predict(t: dict[str, torch.Tensor], obs: torch.Tensor, horizon: int, frame: str,
            state: Quantizer | None, int8_weights: bool) -> torch.Tensor:
    origin = pvlstm_torch.frame_origin(obs, frame)
    o = obs - origin
    speed, pos = pvlstm_torch.boxes_to_inputs(o)
    n, hidden = obs.shape[0], t["fc_speed.weight"].shape[1]

    def step(name: str, suffix: str, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        w_hh = t[f"{name}.weight_hh{suffix}"]
        if int8_weights:
            w_hh = int8_rows(w_hh)
        gates = (x @ t[f"{name}.weight_ih{suffix}"].T + (state(h) if state else h) @ w_hh.T
                 + t[f"{name}.bias_ih{suffix}"] + t[f"{name}.bias_hh{suffix}"])
        i, f, g, out = gates.chunk(4, 1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(out) * torch.tanh(c), c

    def encode(name: str, seq: torch.Tensor):
        h = c = torch.zeros(n, hidden, dtype=torch.float64)
        for k in range(seq.shape[1]):
            h, c = step(name, "_l0", seq[:, k], h, c)
        return h, c

    h, c = encode("speed_encoder", speed)
    if "pos_encoder.weight_hh_l0" in t:
        hp, cp = encode("pos_encoder", pos)
        h, c = h + hp, c + cp
    x, velocities = speed[:, -1], []
    for _ in range(horizon):
        h, c = step("speed_decoder", "", x, h, c)
        velocities.append(h @ t["fc_speed.weight"].T + t["fc_speed.bias"])
    boxes = pvlstm_torch.speed2pos(torch.stack(velocities, 1), o[:, -1], clamp=True)
    return boxes + origin


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--weights", required=True, help="a 3D weights file whose decoder is last_velocity")
    p.add_argument("--input", required=True, help="CSV with a bounding_box column")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    tensors, meta = safetensors_io.load_file(a.weights)
    if meta.get("decoder", "last_velocity") != "last_velocity" or pvlstm_torch.box_dim_of(tensors) != 6:
        p.error(f"{a.weights}: not a 3D model with the last_velocity decoder")
    t = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in tensors.items()}
    with open(a.input, newline="") as f:
        obs = torch.tensor([ast.literal_eval(r["bounding_box"]) for r in csv.DictReader(f)], dtype=torch.float64)
    horizon, frame = int(meta["predict"]), meta.get("input_frame", "absolute")
    with torch.inference_mode():
        exact = predict(t, obs, horizon, frame, None, False)
        print(f"{obs.shape[0]} tracks, observe {obs.shape[1]}, predict {horizon}, H = {t['fc_speed.weight'].shape[1]}")
        print()
        print("| hidden-state rounding (weight_hh int8 per row) | max box difference (m) | 99.9th percentile (m) |")
        print("| --- | ---: | ---: |")
        for name, state in VARIANTS:
            d = (predict(t, obs, horizon, frame, state, True) - exact).abs().flatten().numpy()
            print(f"| {name} | {d.max():.4f} | {np.quantile(d, 0.999):.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
