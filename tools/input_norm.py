"""Input standardisation for training, folded into the exported weights.

PV-LSTM feeds raw boxes to its LSTMs: on the 2D task, pixel positions up to 1920 against
velocities of a few pixels, which saturates the position encoder's gates at the default
initialisation. Training can instead see (x - mean) / std per coordinate; since every
wrapped layer is affine in its input, W (x - m) / s + b = (W / s) x + (b - W m / s), so the
exported file is the public architecture with plain weights and needs no metadata.

Velocity statistics go in front of the speed encoder and decoder (the decoder's fed-back
velocities too), position statistics in front of the position encoder and the two head
decoders (their fed-back embeddings too): the same fixed affine map for every input of a
layer, which is what makes the fold exact.
"""
from __future__ import annotations

import torch
from torch import nn

VELOCITY_LAYERS = ("speed_encoder", "speed_decoder")
POSITION_LAYERS = ("pos_encoder", "crossing_decoder", "attrib_decoder")


class Standardized(nn.Module):
    """An nn.LSTM or nn.LSTMCell that sees (x - shift) / scale, per input coordinate."""

    def __init__(self, inner: nn.Module, shift: torch.Tensor, scale: torch.Tensor) -> None:
        super().__init__()
        self.inner = inner
        self.register_buffer("shift", shift.detach().clone().to(torch.get_default_dtype()))
        self.register_buffer("scale", scale.detach().clone().to(torch.get_default_dtype()))

    def forward(self, x: torch.Tensor, *state: object) -> object:
        return self.inner((x - self.shift) / self.scale, *state)


def input_stats(speed: torch.Tensor, pos: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """(mean, std) per coordinate of observed velocities [N, T-1, D] and boxes [N, T, D]; a
    constant coordinate keeps std 1, so it is shifted but never divided by zero."""
    out = {}
    for name, x in (("velocity", speed), ("position", pos)):
        flat = x.reshape(-1, x.shape[-1]).double()
        std = flat.std(dim=0, unbiased=False)
        out[name] = (flat.mean(dim=0), torch.where(std > 0, std, torch.ones_like(std)))
    return out


def standardize(model: nn.Module, stats: dict[str, tuple[torch.Tensor, torch.Tensor]]) -> None:
    """Wrap model's input layers in place; its parameters stay the same objects, in order."""
    for names, key in ((VELOCITY_LAYERS, "velocity"), (POSITION_LAYERS, "position")):
        for name in names:
            if hasattr(model, name):
                setattr(model, name, Standardized(getattr(model, name), *stats[key]))


def fold(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A standardized model's state_dict -> the plain module's, with the map folded into
    each wrapped layer's input weights and input bias; a plain state_dict passes through."""
    out = {k: v for k, v in state.items() if ".inner." not in k and not k.endswith((".shift", ".scale"))}
    for key in state:
        if not key.endswith(".shift"):
            continue
        layer = key[: -len(".shift")]
        shift, scale = state[key], state[f"{layer}.scale"]
        for suffix in ("_l0", ""):  # nn.LSTM's names, then nn.LSTMCell's
            w = state.get(f"{layer}.inner.weight_ih{suffix}")
            if w is not None:
                break
        for name, v in state.items():
            if name.startswith(f"{layer}.inner."):
                out[f"{layer}.{name[len(layer) + len('.inner.'):]}"] = v
        out[f"{layer}.weight_ih{suffix}"] = w / scale.to(w.dtype)
        b = state[f"{layer}.inner.bias_ih{suffix}"]
        out[f"{layer}.bias_ih{suffix}"] = b - w @ (shift / scale).to(w.dtype)
    return out
