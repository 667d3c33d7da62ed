"""bboxpred: the PV-LSTM pedestrian 3D bounding box predictor and the papers' metrics
(ADE, FDE, AIOU, FIOU, action accuracy; for 2D boxes also the crossing state and
intention figures) on NumPy arrays.

A thin binding over the C++ headers (include/bboxpred): the same code as the library and
its command line. 3D boxes are (x, y, z, w, h, d), centre and size in metres in the
camera frame, as arrays [N, T, 6] (N tracks of T steps); the metrics also take 2D image
boxes (x, y, w, h), centre and size in pixels, as arrays [N, T, 4]. Every failure the
library detects raises bboxpred.Error, a ValueError, with the library's message.
"""
from ._core import (
    Error,
    MetricsAccumulator,
    MultimodalAccumulator,
    PVLSTM,
    Tracker,
    Workspace,
    __version__,
    action_accuracy,
    binary_metrics,
    constant_velocity,
    iou2d,
    iou3d,
    metrics,
    multimodal_metrics,
    oriented_iou3d,
    zero_velocity,
)

__all__ = [
    "Error",
    "MetricsAccumulator",
    "MultimodalAccumulator",
    "PVLSTM",
    "Tracker",
    "Workspace",
    "__version__",
    "action_accuracy",
    "binary_metrics",
    "constant_velocity",
    "iou2d",
    "iou3d",
    "metrics",
    "multimodal_metrics",
    "oriented_iou3d",
    "zero_velocity",
]


def _restore_accumulator(kind: str, state):
    """Unpickles an accumulator (their __reduce_ex__): a module function, which every
    pickle protocol can name."""
    cls = {"MetricsAccumulator": MetricsAccumulator, "MultimodalAccumulator": MultimodalAccumulator}.get(kind)
    if cls is None:
        raise Error(f"unpickling: {kind!r} is not a bboxpred accumulator")
    acc = cls.__new__(cls)
    acc.__setstate__(state)
    return acc

