"""PyTorch reference of the PV-LSTM box predictor, written from docs/reference-semantics.md
(not from the public code): the 3D tasks (boxes (x, y, z, w, h, d)) and the 2D one
(2D_bounding_box-intention: (x, y, w, h) in pixels, hardtanh-bounded velocities fed back,
the crossing head, the image clamp). Its state_dict keys are the public PV_LSTM module's,
so a public checkpoint loads as it is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

DECODERS = ("last_velocity", "feedback")
BOX_DIM = 6
TASK_2D = "2D_bounding_box-intention"
TASKS_3D = ("3D_bounding_box", "3D_bounding_box-attribute")
TASKS = (*TASKS_3D, TASK_2D)
# Box dimension of each task: the width of every input of the network.
BOX_DIMS = {"3D_bounding_box": 6, "3D_bounding_box-attribute": 6, TASK_2D: 4}
# 2D task defaults: the public code's --hardtanh_limit and JAAD's frame size (pixels).
HARDTANH_LIMIT = 100.0
IMAGE_SIZE = (1920.0, 1080.0)
# The frames a model may see its input boxes in (weights metadata 'input_frame').
INPUT_FRAMES = ("absolute", "last_observed")
# The public code clamps x and y of predicted 3D positions to this range (metres).
CLAMP_LIMIT = 100.0


class PVLSTM(nn.Module):
    def __init__(self, hidden_size: int, box_dim: int = BOX_DIM, plstm: bool = False) -> None:
        super().__init__()
        if hidden_size < 1:
            raise ValueError(f"hidden_size must be positive, got {hidden_size}")
        self.hidden_size = hidden_size
        self.box_dim = box_dim
        self.plstm = plstm
        # Registration order matches the public module's, so that a given torch
        # seed draws the same default initialisation.
        self.speed_encoder = nn.LSTM(input_size=box_dim, hidden_size=hidden_size)
        if not plstm:
            self.pos_encoder = nn.LSTM(input_size=box_dim, hidden_size=hidden_size)
        self.pos_embedding = nn.Sequential(nn.Linear(hidden_size, box_dim), nn.ReLU())
        self.speed_decoder = nn.LSTMCell(input_size=box_dim, hidden_size=hidden_size)
        # Unused by the 3D task, kept so that state_dicts match the public module.
        self.crossing_decoder = nn.LSTMCell(input_size=box_dim, hidden_size=hidden_size)
        self.attrib_decoder = nn.LSTMCell(input_size=box_dim, hidden_size=hidden_size)
        self.fc_speed = nn.Linear(hidden_size, box_dim)
        self.fc_crossing = nn.Sequential(nn.Linear(hidden_size, 2), nn.ReLU())
        self.fc_attrib = nn.Sequential(nn.Linear(hidden_size, 3), nn.ReLU())

    def encode(self, speed: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Decoder initial state: the sum of the encoders' final states."""
        # nn.LSTM without batch_first wants [T, N, D].
        _, (h, c) = self.speed_encoder(speed.transpose(0, 1))
        h, c = h[0], c[0]
        if not self.plstm:
            _, (hp, cp) = self.pos_encoder(pos.transpose(0, 1))
            h, c = hp[0] + h, cp[0] + c
        return h, c

    def forward(self, speed: torch.Tensor, pos: torch.Tensor, horizon: int,
                decoder: str = "last_velocity", attribute: bool = False, crossing: bool = False,
                hardtanh_limit: float | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """speed [N, T_obs-1, D], pos [N, T_obs, D] -> (velocities [N, horizon, D], attribute
        [N, horizon, 3] or crossing [N, horizon, 2] probabilities or None). hardtanh_limit L
        bounds every velocity to [-L, L] before it is output or fed back (2D; None: 3D)."""
        if attribute and crossing:
            raise ValueError("a model has one classification head: attribute (3D) or crossing (2D)")
        if hardtanh_limit is not None and not hardtanh_limit > 0:
            raise ValueError(f"hardtanh_limit must be positive, got {hardtanh_limit}")
        if decoder not in DECODERS:
            raise ValueError(f"decoder must be one of {DECODERS}, got {decoder!r}")
        if horizon < 1:
            raise ValueError(f"horizon must be at least 1, got {horizon}")
        if (speed.dim() != 3 or pos.dim() != 3 or speed.shape[2] != self.box_dim
                or pos.shape[2] != self.box_dim or speed.shape[0] != pos.shape[0]
                or speed.shape[1] + 1 != pos.shape[1] or speed.shape[1] < 1):
            raise ValueError(f"expected speed [N, T-1, {self.box_dim}] and pos [N, T, {self.box_dim}] "
                             f"with T >= 2, got {list(speed.shape)} and {list(pos.shape)}")
        h0, c0 = self.encode(speed, pos)
        h, c = h0, c0
        x = speed[:, -1]
        velocities = []
        for _ in range(horizon):
            h, c = self.speed_decoder(x, (h, c))
            v = self.fc_speed(h)
            if hardtanh_limit is not None:
                v = torch.nn.functional.hardtanh(v, -hardtanh_limit, hardtanh_limit)
            velocities.append(v)
            if decoder == "feedback":
                x = v.detach()
        out = torch.stack(velocities, dim=1)

        if not (attribute or crossing):
            return out, None
        # Both heads: an LSTMCell from the encoders' state, starting from the last
        # observed box, fed back relu(pos_embedding(h)); softmax of relu(fc(h)).
        cell, fc = ((self.attrib_decoder, self.fc_attrib) if attribute
                    else (self.crossing_decoder, self.fc_crossing))
        h, c = h0, c0
        x = pos[:, -1]
        probs = []
        for _ in range(horizon):
            h, c = cell(x, (h, c))
            probs.append(torch.softmax(fc(h), dim=1))
            x = self.pos_embedding(h).detach()
        return out, torch.stack(probs, dim=1)


def speed2pos(vel: torch.Tensor, last_obs_box: torch.Tensor, clamp: bool,
              image_size: tuple[float, float] = IMAGE_SIZE) -> torch.Tensor:
    """Absolute boxes [N, T, D] from predicted velocities [N, T, D] and the last observed
    box [N, D]. `clamp`: 3D (D = 6) x and y (never z) to +-CLAMP_LIMIT, 2D (D = 4) x to
    [0, W] and y to [0, H] of image_size; never the sizes, nor the running sum."""
    # A step-by-step sum, as in the public code: torch.cumsum accumulates float32
    # in double on the CPU and would round differently.
    current = last_obs_box
    steps = []
    for t in range(vel.shape[1]):
        current = current + vel[:, t]
        steps.append(current)
    boxes = torch.stack(steps, dim=1)
    if clamp and boxes.shape[-1] == 4:
        width, height = (float(v) for v in image_size)
        boxes = torch.cat([boxes[..., :1].clamp(0.0, width), boxes[..., 1:2].clamp(0.0, height),
                           boxes[..., 2:]], dim=-1)
    elif clamp:
        boxes = torch.cat([boxes[..., :2].clamp(-CLAMP_LIMIT, CLAMP_LIMIT), boxes[..., 2:]], dim=-1)
    return boxes


def boxes_to_inputs(obs_boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Observed boxes [N, T_obs, D] -> (velocities [N, T_obs-1, D], positions)."""
    return obs_boxes[:, 1:] - obs_boxes[:, :-1], obs_boxes


def frame_origin(obs_boxes: torch.Tensor, input_frame: str) -> torch.Tensor:
    """The origin [N, 1, D] of the frame a model sees its boxes [N, T, D] in (subtracted from
    the observed, added to the predicted ones): zero for `absolute` (the public code), the
    last observed centre for `last_observed`; the size part is always zero."""
    if input_frame not in INPUT_FRAMES:
        raise ValueError(f"input_frame must be one of {INPUT_FRAMES}, got {input_frame!r}")
    origin = torch.zeros_like(obs_boxes[:, -1:])
    if input_frame == "last_observed":
        centre = obs_boxes.shape[-1] // 2  # (x, y, z) of 6, (x, y) of 4
        origin[..., :centre] = obs_boxes[:, -1:, :centre]
    return origin


def predict_boxes(model: PVLSTM, obs_boxes: Any, horizon: int, decoder: str = "last_velocity",
                  attribute: bool = False, clamp: bool = True, input_frame: str = "absolute",
                  crossing: bool = False, hardtanh_limit: float | None = None,
                  image_size: tuple[float, float] = IMAGE_SIZE) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Absolute future boxes [N, horizon, D] (and attribute or crossing probabilities) in the
    model's floating-point type. With `input_frame` last_observed (3D only) the model sees
    each track relative to its last observed centre, and the clamp applies in that frame.
    A 2D model (D = 4) needs crossing=True and hardtanh_limit (see predict_2d)."""
    if model.box_dim == 4 and input_frame != "absolute":
        raise ValueError(f"the 2D task has no input frame {input_frame!r} (absolute only)")
    dtype = next(model.parameters()).dtype
    obs = obs_boxes if isinstance(obs_boxes, torch.Tensor) else torch.as_tensor(np.asarray(obs_boxes))
    obs = obs.to(dtype)
    with torch.no_grad():
        origin = frame_origin(obs, input_frame)
        seen = obs - origin
        speed, pos = boxes_to_inputs(seen)
        vel, probs = model(speed, pos, horizon, decoder=decoder, attribute=attribute, crossing=crossing,
                           hardtanh_limit=hardtanh_limit)
        return speed2pos(vel, seen[:, -1], clamp, image_size) + origin, probs


def predict_2d(model: PVLSTM, obs_boxes: Any, horizon: int, decoder: str = "feedback", clamp: bool = True,
               hardtanh_limit: float = HARDTANH_LIMIT,
               image_size: tuple[float, float] = IMAGE_SIZE) -> tuple[torch.Tensor, torch.Tensor]:
    """The 2D task: (boxes [N, horizon, 4] in pixels, crossing probabilities [N, horizon, 2])."""
    if model.box_dim != 4:
        raise ValueError(f"predict_2d needs a 2D model (box size 4), this one has {model.box_dim}")
    boxes, probs = predict_boxes(model, obs_boxes, horizon, decoder, clamp=clamp, crossing=True,
                                 hardtanh_limit=hardtanh_limit, image_size=image_size)
    assert probs is not None
    return boxes, probs


def intention(crossing_probs: torch.Tensor) -> torch.Tensor:
    """[N] 0/1: the argmax of the last step's (not crossing, crossing), a tie giving 0."""
    last = crossing_probs[:, -1]
    return (last[:, 1] > last[:, 0]).long()


def required_keys(hidden_size: int, box_dim: int = BOX_DIM) -> dict[str, tuple[int, ...]]:
    """Every state_dict key of the public module with its shape."""
    h, d = hidden_size, box_dim
    shapes: dict[str, tuple[int, ...]] = {}
    for m in ("speed_encoder", "pos_encoder"):
        shapes.update({f"{m}.weight_ih_l0": (4 * h, d), f"{m}.weight_hh_l0": (4 * h, h),
                       f"{m}.bias_ih_l0": (4 * h,), f"{m}.bias_hh_l0": (4 * h,)})
    shapes.update({"pos_embedding.0.weight": (d, h), "pos_embedding.0.bias": (d,)})
    for m in ("speed_decoder", "crossing_decoder", "attrib_decoder"):
        shapes.update({f"{m}.weight_ih": (4 * h, d), f"{m}.weight_hh": (4 * h, h),
                       f"{m}.bias_ih": (4 * h,), f"{m}.bias_hh": (4 * h,)})
    shapes.update({"fc_speed.weight": (d, h), "fc_speed.bias": (d,),
                   "fc_crossing.0.weight": (2, h), "fc_crossing.0.bias": (2,),
                   "fc_attrib.0.weight": (3, h), "fc_attrib.0.bias": (3,)})
    return shapes


def box_dim_of(tensors: dict[str, Any]) -> int:
    """The box dimension (4: 2D task, 6: 3D) of a state_dict, from the input width of
    speed_encoder.weight_ih_l0; a KeyError / ValueError when it is missing or another width."""
    name = "speed_encoder.weight_ih_l0"
    if name not in tensors:
        raise KeyError(f"missing tensor {name!r}")
    shape = tuple(np.shape(tensors[name]))
    if len(shape) != 2 or shape[1] not in (4, 6):
        raise ValueError(f"tensor {name!r} has shape {list(shape)}: its input width must be 4 (2D boxes) "
                         f"or 6 (3D boxes)")
    return int(shape[1])


def model_from_tensors(tensors: dict[str, Any], dtype: torch.dtype = torch.float64,
                       attribute: bool = False, crossing: bool = False) -> PVLSTM:
    """A model holding `tensors` (a state_dict, perhaps without those its task does not use)
    converted to `dtype`, its hidden size and box dimension read from them; without
    pos_encoder tensors, a P-LSTM. crossing: the crossing head (2D task) must be present."""
    if "speed_encoder.weight_hh_l0" not in tensors:
        raise KeyError("missing tensor 'speed_encoder.weight_hh_l0'")
    hidden = int(np.shape(tensors["speed_encoder.weight_hh_l0"])[1])
    box_dim = box_dim_of(tensors)
    plstm = "pos_encoder.weight_ih_l0" not in tensors
    # Forking keeps the caller's random stream untouched by the default init.
    with torch.random.fork_rng(devices=[]):
        # In float64 before loading: a float32 module would round float64 weights.
        model = PVLSTM(hidden, box_dim=box_dim, plstm=plstm).to(torch.float64)
    state = {k: v.detach().to(torch.float64) if isinstance(v, torch.Tensor)
             else torch.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in tensors.items()}
    missing, unexpected = model.load_state_dict(state, strict=False)
    if unexpected:
        raise KeyError(f"unexpected tensor {unexpected[0]!r}")
    optional = ((() if crossing else ("crossing_decoder.", "fc_crossing."))
                + (() if attribute else ("attrib_decoder.", "fc_attrib."))
                + (() if attribute or crossing else ("pos_embedding.",)))
    needed = [k for k in missing if not k.startswith(optional)]
    if needed:
        raise KeyError(f"missing tensor {needed[0]!r}")
    return model.to(dtype).eval()

