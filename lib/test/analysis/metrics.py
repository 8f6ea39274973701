"""The Anti-UAV410 protocol, vectorised over the frames of one sequence.

Boxes are ``(N, 4)`` float64 arrays ``[x, y, w, h]`` (top-left corner and size, pixels). A prediction is *present*
in a frame when the tracker reported four numbers there; an empty prediction (``[]`` or a single value, as the
official toolkit's ``len(pred) in (0, 1)``) is stored as zeros with ``present`` False.

Rules, as the official Anti-UAV410 Python toolkit computes them (``experiments/anti_uav.py``, ``utils/metrics.py``):

- success / precision curves: the first prediction is replaced by the first ground truth; IoU and centre error are
  -1 where the ground truth box is not all-positive (``x, y, w, h > 0``); every frame stays in the denominator, so a
  -1 frame is a miss in the success curve (``-1 > thr`` is false) and a hit in the (normalised) precision curves
  (``-1 <= thr`` is true).
- state accuracy: IoU where the target exists (0 for an empty prediction), 1 where it is absent and the prediction
  is empty, else 0; frames where the target exists but has no (or an all-zero) box are skipped. The first frame is
  scored as predicted (no replacement).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.utils.antiuav_io import SequenceLabels

SUCCESS_THRESHOLDS = np.linspace(0.0, 1.0, 21)
PRECISION_THRESHOLDS = np.arange(0, 51, dtype=np.float64)
NORM_PRECISION_THRESHOLDS = np.arange(0, 51, dtype=np.float64) / 100.0
PRECISION_INDEX = 20
NORM_PRECISION_INDEX = 20
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class SequenceScores:
    """Scores of one tracker on one sequence.

    Attributes:
        success: (21,) fraction of frames with IoU > each of :data:`SUCCESS_THRESHOLDS`.
        precision: (51,) fraction of frames with centre error <= 0, 1, ..., 50 px.
        norm_precision: (51,) fraction of frames with normalised centre error <= 0, 0.01, ..., 0.5.
        sa: state accuracy (NaN when no frame is scored).
    """

    success: np.ndarray
    precision: np.ndarray
    norm_precision: np.ndarray
    sa: float

    @property
    def auc(self) -> float:
        """Area under the success curve: the mean of its 21 points."""
        return float(np.mean(self.success))

    @property
    def p(self) -> float:
        """Precision at 20 px."""
        return float(self.precision[PRECISION_INDEX])

    @property
    def p_norm(self) -> float:
        """Normalised precision at 0.2."""
        return float(self.norm_precision[NORM_PRECISION_INDEX])


def gt_valid(gt: np.ndarray) -> np.ndarray:
    """(N,) bool: the ground-truth box has all four values positive (the toolkit's ``sum(gt > 0) == 4``)."""
    return np.all(gt > 0, axis=1)


def box_iou(pred: np.ndarray, gt: np.ndarray, eps: float = _EPS) -> np.ndarray:
    """(N,) IoU of matching rows of two (N, 4) ``xywh`` arrays, in [0, 1].

    The intersection is clamped at 0 and the union gets ``eps`` added, as the toolkit's ``rect_iou``; with
    ``eps=0`` this is its scalar ``iou`` used for state accuracy (0 where nothing overlaps).
    """
    x1 = np.maximum(pred[:, 0], gt[:, 0])
    y1 = np.maximum(pred[:, 1], gt[:, 1])
    x2 = np.minimum(pred[:, 0] + pred[:, 2], gt[:, 0] + gt[:, 2])
    y2 = np.minimum(pred[:, 1] + pred[:, 3], gt[:, 1] + gt[:, 3])
    inter = np.maximum(x2 - x1, 0.0) * np.maximum(y2 - y1, 0.0)
    union = pred[:, 2] * pred[:, 3] + gt[:, 2] * gt[:, 3] - inter + eps
    iou = np.divide(inter, union, out=np.zeros_like(inter), where=inter > 0)
    return np.clip(iou, 0.0, 1.0)


def centres(boxes: np.ndarray) -> np.ndarray:
    """(N, 2) box centres ``x + (w - 1) / 2, y + (h - 1) / 2`` (the toolkit's pixel-centre convention)."""
    return boxes[:, :2] + (boxes[:, 2:] - 1.0) / 2.0


def centre_error(pred: np.ndarray, gt: np.ndarray, normalized: bool = False) -> np.ndarray:
    """(N,) Euclidean centre distance; -1 where the gt is not all-positive.

    ``normalized`` divides the offset by the gt width and height (each at least 1), as the Anti-UAV410 toolkit's
    ``normalized_center_error``.
    """
    offset = centres(pred) - centres(gt)
    if normalized:
        offset = offset / np.maximum(gt[:, 2:], 1.0)
    errors = np.sqrt(np.sum(offset * offset, axis=1))
    errors[~gt_valid(gt)] = -1.0
    return errors


def overlap_curve(ious: np.ndarray) -> np.ndarray:
    """(21,) fraction of all frames with IoU strictly greater than each success threshold."""
    return np.mean(ious[:, None] > SUCCESS_THRESHOLDS[None, :], axis=0)


def error_curve(errors: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """(T,) fraction of all frames with error at most each threshold (-1 frames count as hits)."""
    return np.mean(errors[:, None] <= thresholds[None, :], axis=0)


def curve_boxes(pred: np.ndarray, labels: SequenceLabels) -> np.ndarray:
    """(N, 4) predictions used by the curves: a copy with the first row replaced by the first gt box."""
    boxes = np.array(pred, dtype=np.float64, copy=True)
    boxes[0] = labels.boxes[0]
    return boxes


def state_accuracy(pred: np.ndarray, present: np.ndarray, labels: SequenceLabels) -> float:
    """State accuracy of one sequence (NaN when every frame is skipped).

    Args:
        pred: (N, 4) predictions ``xywh``, zeros where empty.
        present: (N,) bool, the prediction holds four numbers.
        labels: ground truth; frames with ``exist`` and no box are skipped.
    """
    exist = labels.exist
    scored = ~exist | labels.labelled
    if not np.any(scored):
        return float("nan")
    iou = np.where(present, box_iou(pred, labels.boxes, eps=0.0), 0.0)
    per_frame = np.where(exist, iou, (~present).astype(np.float64))
    return float(np.mean(per_frame[scored]))


def score_sequence(pred: np.ndarray, present: np.ndarray, labels: SequenceLabels) -> SequenceScores:
    """All protocol scores of one sequence.

    Args:
        pred: (N, 4) predictions ``xywh``, zeros where empty; N equals ``len(labels)``.
        present: (N,) bool, the prediction holds four numbers.
        labels: ground truth of the sequence.
    """
    boxes = curve_boxes(pred, labels)
    gt = labels.boxes
    ious = box_iou(boxes, gt)
    ious[~gt_valid(gt)] = -1.0
    return SequenceScores(
        success=overlap_curve(ious),
        precision=error_curve(centre_error(boxes, gt), PRECISION_THRESHOLDS),
        norm_precision=error_curve(centre_error(boxes, gt, normalized=True), NORM_PRECISION_THRESHOLDS),
        sa=state_accuracy(pred, present, labels),
    )
