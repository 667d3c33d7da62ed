"""Type stubs of bboxpred (the extension bboxpred._core). Boxes: 3D (x, y, z, w, h, d),
metres, camera frame, arrays [N, T, 6]; or, for the metrics, 2D image boxes (x, y, w, h),
centre and size in pixels, arrays [N, T, 4]; float32 or float64 (integers are converted
to float64)."""
from __future__ import annotations

import os
from typing import Any, Hashable, Literal, Sequence, TypedDict, overload

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.floating[Any]]

class Error(ValueError):
    """Every failure the library detects, with its message (shapes, non-finite values,
    files, limits, refused memory)."""

class PerStep(TypedDict, total=False):
    displacement: npt.NDArray[np.float64]  # [T], m (3D) or px (2D)
    iou: npt.NDArray[np.float64]  # [T]
    size_error: npt.NDArray[np.float64]  # [T, 3] (w, h, d) or [T, 2] (w, h)
    accuracy: npt.NDArray[np.float64]  # [T], with attributes
    state_accuracy: npt.NDArray[np.float64]  # [T], with crossing data

class MetricsResult(TypedDict, total=False):
    ade: float  # m (3D, over x, y, z) or pixels (2D, over x, y)
    fde: float
    aiou: float  # 3D or 2D axis-aligned IoU
    fiou: float
    count: int  # tracks averaged over
    horizon: int
    box_dim: int  # 6 or 4
    dropped: int  # batch_mean: tracks of the dropped partial batch
    batch_mean: int | None
    size_error: tuple[float, ...]  # mean |w|, |h|, |d| errors (3D) or |w|, |h| (2D)
    degenerate: int
    degenerate_predicted: int
    degenerate_truth: int
    accuracy: float  # with attributes: last step
    accuracy_all_steps: float
    confusion: npt.NDArray[np.int64]  # [3, 3], row = true class
    confusion_all_steps: npt.NDArray[np.int64]
    attribute_count: int
    state_accuracy: float  # with crossing data (2D): per-step states, all steps
    state_recall: float  # positive = crossing; 1 without positive targets (zero_division=1)
    state_precision: float  # 1 without positive predictions
    intention_accuracy: float  # argmax of the last step (tie -> 0) against label
    state_confusion: npt.NDArray[np.int64]  # [2, 2], row = true state, column = predicted
    intention_confusion: npt.NDArray[np.int64]  # [2, 2], row = label
    crossing_count: int
    intention_auc: float | None  # last step's P(crossing) against label, pooled
    intention_average_precision: float | None
    intention_f1: float
    intention_precision: float
    intention_recall: float
    intention_balanced_accuracy: float
    per_step: PerStep

def metrics(pred: ArrayLike, true: ArrayLike, batch_mean: int | None = None, per_step: bool = False, *,
            pred_attributes: ArrayLike | None = None, true_attributes: ArrayLike | None = None,
            crossing: ArrayLike | None = None, crossing_true: ArrayLike | None = None,
            label: ArrayLike | None = None, crossing_threshold: float = 0.5) -> MetricsResult:
    """ADE, FDE, AIOU, FIOU of pred against true, [N, T, 6] (3D, metres) or [N, T, 4]
    (2D, pixels). batch_mean=B: the public code's mean of per-batch means, last partial
    batch dropped; None: pooled. 3D: pred_attributes / true_attributes [N, T, 3] add the
    action accuracy. 2D: crossing [N, T, 2] probabilities of (not crossing, crossing),
    crossing_true [N, T] states 0 / 1 (or one-hot [N, T, 2]) and label [N] 0 / 1 add
    test_2d's state and intention figures (pooled over the kept tracks with batch_mean)."""

class MetricsAccumulator:
    """Streams (pred, true) batches [n, T, 6] or [n, T, 4] (one box dimension per
    accumulator); result() equals one metrics() call computed in the accumulator's dtype
    (float32 inputs: pass dtype="float32" to match metrics())."""
    def __init__(self, horizon: int | None = None, batch_mean: int | None = None,
                 dtype: npt.DTypeLike = "float64", *, box_dim: int | None = None,
                 crossing_threshold: float = 0.5) -> None: ...
    def add(self, pred: ArrayLike, true: ArrayLike, pred_attributes: ArrayLike | None = None,
            true_attributes: ArrayLike | None = None, first_sample: int | None = None, *,
            crossing: ArrayLike | None = None, crossing_true: ArrayLike | None = None,
            label: ArrayLike | None = None) -> None: ...
    def merge(self, other: MetricsAccumulator) -> None: ...
    def result(self, per_step: bool = False) -> MetricsResult: ...
    @property
    def horizon(self) -> int | None: ...
    @property
    def box_dim(self) -> int | None: ...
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

class MultimodalAccumulator:
    """Streams K-mode batches for multimodal_metrics(); mergeable and picklable."""
    def __init__(self, modes: int, horizon: int, *, k: int | None = None, miss_threshold: float = 2.0) -> None: ...
    def add(self, pred: ArrayLike, true: ArrayLike, probabilities: ArrayLike | None = None) -> None: ...
    def merge(self, other: MultimodalAccumulator) -> None: ...
    def result(self, per_step: bool = False) -> dict[str, Any]: ...
    @property
    def count(self) -> int: ...

def multimodal_metrics(pred: ArrayLike, true: ArrayLike, probabilities: ArrayLike | None = None,
                       k: int | None = None, miss_threshold: float = 2.0, per_step: bool = False) -> dict[str, Any]:
    """pred [N, K, T, D], true [N, T, D], probabilities [N, K] -> min_ade, min_fde, ade_of_min_fde,
    miss_rate, miss_rate_fde, brier_min_fde (None without probabilities), count[, per_step]."""

def binary_metrics(scores: ArrayLike, labels: ArrayLike, threshold: float = 0.5) -> dict[str, Any]:
    """scikit-learn's auc, average_precision (None when undefined), f1, precision, recall
    (zero_division=1), balanced_accuracy and accuracy at score > threshold; count, positives."""

def action_accuracy(probs: ArrayLike, labels: ArrayLike) -> ActionAccuracy:
    """probs [N, T, 3] against labels [N, T, 3] (one-hot) or [N, T] (class indices)."""

def iou3d(a: ArrayLike, b: ArrayLike) -> Any:
    """Axis-aligned 3D IoU of [..., 6] boxes, broadcast; float for two single boxes."""

def iou2d(a: ArrayLike, b: ArrayLike) -> Any:
    """Axis-aligned 2D IoU of [..., 4] image boxes (x, y, w, h; pixels), broadcast."""

def oriented_iou3d(a: ArrayLike, b: ArrayLike, vertical_axis: int = 1) -> Any:
    """IoU of yawed boxes [..., 7] (x, y, z, w, h, d, yaw in radians), broadcast."""

def zero_velocity(obs: ArrayLike, horizon: int, clamp: bool = False) -> FloatArray:
    """[N, horizon, D]: the last observed box of obs [N, T_obs, D] (D = 6 or 4), repeated."""

def constant_velocity(obs: ArrayLike, horizon: int, window: int = 1, extrapolate_size: bool = False,
                      clamp: bool = False) -> FloatArray:
    """[N, horizon, D]: centres moved on with the mean of the last `window` velocities (D = 6 or 4)."""

class Workspace:
    """Scratch memory of one model for `capacity` pedestrians at a time."""
    @property
    def capacity(self) -> int: ...
    @property
    def threads(self) -> int: ...

class ModelConfig(TypedDict, total=False):
    task: str
    attribute: bool
    crossing: bool  # the 2D task's crossing head
    box_dim: int  # 6 (3D) or 4 (2D)
    hardtanh_limit: float  # 2D only
    image_size: tuple[float, float]  # 2D only: (width, height), px
    hidden_size: int
    observe: int
    horizon: int
    decoder: str
    clamp: bool
    input_frame: str
    fps: float | None
    uncertainty: dict[str, Any] | None
    position_encoder: bool
    bf16_weights: bool
    int8_weights: bool
    int8_products: bool
    kernel: str
    dtype: str
    threads: int
    path: str

class PVLSTM:
    """A loaded PV-LSTM; immutable, threads may predict at once."""
    @staticmethod
    def load(path: str | bytes | os.PathLike[str] | os.PathLike[bytes], task: str | None = None, horizon: int | None = None,
             decoder: str | None = None, bf16: bool = False, threads: int = 1, *,
             dtype: npt.DTypeLike = "float32", clamp: bool | None = None, input_frame: str | None = None,
             kernel: str | None = None, verify_self_test: bool = True, hardtanh_limit: float | None = None,
             image_size: tuple[float, float] | None = None, int8: bool = False) -> PVLSTM: ...
    @property
    def config(self) -> ModelConfig: ...
    @property
    def kernel(self) -> str: ...
    @property
    def self_test(self) -> dict[str, Any] | None: ...
    def check_self_test(self) -> dict[str, Any]: ...
    def make_workspace(self, capacity: int = 64, threads: int | None = None) -> Workspace: ...
    @overload
    def predict(self, obs: ArrayLike, horizon: int | None = None, workspace: Workspace | None = None, *,
                with_std: Literal[False] = False) -> tuple[FloatArray, FloatArray | None]:
        """obs [N, T_obs, D] -> (boxes [N, T_pred, D], probabilities): the attribute task's
        [N, T_pred, 3], the 2D task's crossing [N, T_pred, 2], or None."""
    @overload
    def predict(self, obs: ArrayLike, horizon: int | None = None, workspace: Workspace | None = None, *,
                with_std: Literal[True]) -> tuple[FloatArray, FloatArray | None, FloatArray]:
        """... and std [N, T_pred, D] from the file's calibrated 'uncertainty'."""

class Tracker:
    """Predictions from a tracker's stream on the model's time base (docs/streaming.md)."""
    def __init__(self, model: PVLSTM, max_gap: float | None = None, evict_after: float | None = None, *,
                 fps: float | None = None, capacity: int = 256, history: int = 256) -> None: ...
    @overload
    def update(self, timestamp: float, ids: Sequence[Hashable], boxes: ArrayLike, *,
               with_std: Literal[False] = False) -> tuple[list[Hashable], FloatArray, FloatArray | None, FloatArray]:
        """One frame -> (ids, boxes [m, H, D], probabilities [m, H, C] or None, future timestamps [H])."""
    @overload
    def update(self, timestamp: float, ids: Sequence[Hashable], boxes: ArrayLike, *,
               with_std: Literal[True]) -> tuple[list[Hashable], FloatArray, FloatArray | None, FloatArray, FloatArray]:
        """One frame -> (ids, boxes, probabilities, std [m, H, D], future timestamps [H])."""
    @property
    def evicted(self) -> list[Hashable]: ...
    @property
    def fps(self) -> float: ...
    @property
    def max_gap(self) -> float: ...
    @property
    def evict_after(self) -> float: ...
    @property
    def live_tracks(self) -> int: ...
