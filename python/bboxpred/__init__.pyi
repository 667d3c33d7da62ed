"""Type stubs of bboxpred (the extension bboxpred._core). Boxes: (x, y, z, w, h, d),
metres, camera frame; arrays [N, T, 6] of float32 or float64 (integers are converted to
float64)."""
from __future__ import annotations

import os
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.floating[Any]]

class Error(ValueError):
    """Every failure the library detects, with its message (shapes, non-finite values,
    files, limits, refused memory)."""

class PerStep(TypedDict, total=False):
    displacement: npt.NDArray[np.float64]  # [T], m
    iou: npt.NDArray[np.float64]  # [T]
    size_error: npt.NDArray[np.float64]  # [T, 3], m
    accuracy: npt.NDArray[np.float64]  # [T], with attributes

class MetricsResult(TypedDict, total=False):
    ade: float  # m
    fde: float  # m
    aiou: float
    fiou: float
    count: int  # tracks averaged over
    horizon: int
    dropped: int  # batch_mean: tracks of the dropped partial batch
    batch_mean: int | None
    size_error: tuple[float, float, float]  # mean |w|, |h|, |d| errors, m
    degenerate: int
    degenerate_predicted: int
    degenerate_truth: int
    accuracy: float  # with attributes: last step
    accuracy_all_steps: float
    confusion: npt.NDArray[np.int64]  # [3, 3], row = true class
    confusion_all_steps: npt.NDArray[np.int64]
    attribute_count: int
    per_step: PerStep

def metrics(pred: ArrayLike, true: ArrayLike, batch_mean: int | None = None, per_step: bool = False, *,
            pred_attributes: ArrayLike | None = None, true_attributes: ArrayLike | None = None) -> MetricsResult:
    """ADE, FDE (m), AIOU, FIOU of pred against true [N, T, 6]. batch_mean=B: the public
    code's mean of per-batch means, last partial batch dropped; None: pooled."""

class MetricsAccumulator:
    """Streams (pred, true) batches [n, T, 6]; result() equals one metrics() call computed
    in the accumulator's dtype (float32 inputs: pass dtype="float32" to match metrics())."""
    def __init__(self, horizon: int | None = None, batch_mean: int | None = None,
                 dtype: npt.DTypeLike = "float64") -> None: ...
    def add(self, pred: ArrayLike, true: ArrayLike, pred_attributes: ArrayLike | None = None,
            true_attributes: ArrayLike | None = None, first_sample: int | None = None) -> None: ...
    def merge(self, other: MetricsAccumulator) -> None: ...
    def result(self, per_step: bool = False) -> MetricsResult: ...
    @property
    def horizon(self) -> int | None: ...
    @property
    def samples(self) -> int: ...
    @property
    def dtype(self) -> str: ...

class ActionAccuracy(TypedDict):
    accuracy: float  # last step, the paper's number
    accuracy_all_steps: float
    per_step: npt.NDArray[np.float64]  # [T]
    confusion: npt.NDArray[np.int64]  # [3, 3] at the last step, row = true class
    confusion_all_steps: npt.NDArray[np.int64]
    count: int

def action_accuracy(probs: ArrayLike, labels: ArrayLike) -> ActionAccuracy:
    """probs [N, T, 3] against labels [N, T, 3] (one-hot) or [N, T] (class indices)."""

def iou3d(a: ArrayLike, b: ArrayLike) -> Any:
    """Axis-aligned 3D IoU of [..., 6] boxes, broadcast; float for two single boxes."""

def iou2d(a: ArrayLike, b: ArrayLike) -> Any:
    """Axis-aligned 2D IoU of [..., 4] image boxes (x, y, w, h; pixels), broadcast."""

def oriented_iou3d(a: ArrayLike, b: ArrayLike, vertical_axis: int = 1) -> Any:
    """IoU of yawed boxes [..., 7] (x, y, z, w, h, d, yaw in radians), broadcast."""

def zero_velocity(obs: ArrayLike, horizon: int, clamp: bool = False) -> FloatArray:
    """[N, horizon, 6]: the last observed box of obs [N, T_obs, 6], repeated."""

def constant_velocity(obs: ArrayLike, horizon: int, window: int = 1, extrapolate_size: bool = False,
                      clamp: bool = False) -> FloatArray:
    """[N, horizon, 6]: centres moved on with the mean of the last `window` velocities."""

class Workspace:
    """Scratch memory of one model for `capacity` pedestrians at a time."""
    @property
    def capacity(self) -> int: ...
    @property
    def threads(self) -> int: ...

class ModelConfig(TypedDict):
    task: str
    attribute: bool
    hidden_size: int
    observe: int
    horizon: int
    decoder: str
    clamp: bool
    input_frame: str
    position_encoder: bool
    bf16_weights: bool
    kernel: str
    dtype: str
    threads: int
    path: str

class PVLSTM:
    """A loaded PV-LSTM; immutable, threads may predict at once."""
    @staticmethod
    def load(path: str | os.PathLike[str], task: str | None = None, horizon: int | None = None,
             decoder: str | None = None, bf16: bool = False, threads: int = 1, *,
             dtype: npt.DTypeLike = "float32", clamp: bool | None = None, input_frame: str | None = None,
             kernel: str | None = None, verify_self_test: bool = True) -> PVLSTM: ...
    @property
    def config(self) -> ModelConfig: ...
    @property
    def kernel(self) -> str: ...
    @property
    def self_test(self) -> dict[str, Any] | None: ...
    def check_self_test(self) -> dict[str, Any]: ...
    def make_workspace(self, capacity: int = 64, threads: int | None = None) -> Workspace: ...
    def predict(self, obs: ArrayLike, horizon: int | None = None,
                workspace: Workspace | None = None) -> tuple[FloatArray, FloatArray | None]:
        """obs [N, T_obs, 6] -> (boxes [N, T_pred, 6], attributes [N, T_pred, 3] or None)."""
