"""Label-level measures shared by the attribute rules and the calibration statistics.

Boxes are ``(N, 4)`` ``[x, y, w, h]`` image px; ``labelled`` is ``(N,)`` bool (target present with a box).
"""
from __future__ import annotations

import numpy as np

# sqrt(area) edges of the size classes tiny | small | medium | normal (areas 10x10, 20x20, 40x40).
SIZE_CLASS_EDGES = (10.0, 20.0, 40.0)


def box_sides(boxes: np.ndarray) -> np.ndarray:
    """(N,) ``sqrt(w * h)`` of each box."""
    return np.sqrt(np.clip(boxes[:, 2], 0, None) * np.clip(boxes[:, 3], 0, None))


def pair_mask(labelled: np.ndarray) -> np.ndarray:
    """(N-1,) whether frames ``t`` and ``t+1`` are both labelled."""
    return labelled[:-1] & labelled[1:]


def centre_speeds(boxes: np.ndarray, labelled: np.ndarray) -> np.ndarray:
    """Centre displacement (px) between consecutive labelled frames, one value per such pair."""
    centres = boxes[:, :2] + boxes[:, 2:] / 2.0
    return np.linalg.norm(np.diff(centres, axis=0), axis=1)[pair_mask(labelled)]


def log_scale_changes(boxes: np.ndarray, labelled: np.ndarray) -> np.ndarray:
    """``|log s(t+1) - log s(t)|`` with ``s = sqrt(w h)`` over consecutive labelled pairs."""
    sides = np.where(labelled, box_sides(boxes), 1.0)
    return np.abs(np.diff(np.log(sides)))[pair_mask(labelled)]


def absence_runs(exist: np.ndarray) -> list[int]:
    """Lengths of the runs of consecutive frames with ``exist == 0``."""
    padded = np.concatenate([[False], ~exist.astype(bool), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [int(b - a) for a, b in zip(edges[::2], edges[1::2])]


def size_classes(boxes: np.ndarray, labelled: np.ndarray) -> np.ndarray:
    """(M,) size class 0..3 (tiny, small, medium, normal) of each labelled box."""
    return np.searchsorted(np.array(SIZE_CLASS_EDGES), box_sides(boxes[labelled]), side="left")
