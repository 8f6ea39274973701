"""Attribute rules: the 10 Anti-UAV410 flags of a sequence, derived from its simulated labels and events.

Rules (N frames; "labelled" frames have a box):

- TC (thermal crossover): the target contrast is below ``TC_LEVEL`` grey levels (near zero or inverted) in at least
  ``TC_MIN_SHARE`` of the frames where it exists.
- OV (out of view): some absent frame has the target centre outside the image.
- SV (scale variation): the 5-frame median of the unclipped size ``sqrt(w h)`` over existing frames spans a ratio
  above ``SV_RATIO`` (max / min).
- FM (fast motion): at least ``FM_MIN_PAIRS`` consecutive labelled pairs move the box centre more than ``FM_SPEED`` px.
- OC (occlusion): some absent frame has the target centre inside the image, hidden behind a building or cloud
  (at least ``OCCLUDED_SHARE`` of the box covered).
- DBC (dynamic background clutter): a bird or a warm look-alike is within ``max(3 s, 30)`` px of the target centre
  in at least ``DBC_MIN_SHARE`` of the labelled frames.
- TS / SS / MS / NS: at least ``SIZE_CLASS_MIN_SHARE`` of the labelled boxes have an area in the class
  (tiny < 10x10 <= small < 20x20 <= medium < 40x40 <= normal).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic.distractors import near_distance
from lib.synthetic.measures import centre_speeds, size_classes
from lib.utils.antiuav_io import ATTRIBUTES

OCCLUDED_SHARE = 0.6
TC_LEVEL = 8.0
TC_MIN_SHARE = 0.05
SV_RATIO = 2.5
FM_SPEED = 20.0
FM_MIN_PAIRS = 3
DBC_MIN_SHARE = 0.05
SIZE_CLASS_MIN_SHARE = 0.10


@dataclass(frozen=True)
class Evidence:
    """What the rules read, all (N,) per frame.

    Attributes:
        exist: target present (label ``exist``).
        boxes: (N, 4) label boxes ``[x, y, w, h]`` (clipped to the image; zeros where absent).
        outside: target centre outside the image.
        side: unclipped target size ``sqrt(w h)`` in px.
        contrast: target contrast in grey levels.
        nearest: image distance to the nearest visible distractor (inf if none).
    """

    exist: np.ndarray
    boxes: np.ndarray
    outside: np.ndarray
    side: np.ndarray
    contrast: np.ndarray
    nearest: np.ndarray


def _median5(values: np.ndarray) -> np.ndarray:
    """Running median over 5 samples (edges padded)."""
    padded = np.pad(values, 2, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, 5), axis=1)


def size_flags(boxes: np.ndarray, labelled: np.ndarray) -> list[bool]:
    """TS, SS, MS, NS flags from the labelled boxes."""
    classes = size_classes(boxes, labelled)
    if classes.size == 0:
        return [False] * 4
    shares = np.bincount(classes, minlength=4) / classes.size
    return [bool(share >= SIZE_CLASS_MIN_SHARE) for share in shares]


def derive_attributes(ev: Evidence) -> dict[str, bool]:
    """The 10 flags, keyed in :data:`ATTRIBUTES` order."""
    exist = ev.exist.astype(bool)
    absent = ~exist
    side = _median5(ev.side[exist]) if exist.any() else np.ones(1)
    near = ev.nearest[exist] < near_distance(ev.side[exist])
    flags = {
        "TC": bool(exist.any() and np.mean(ev.contrast[exist] < TC_LEVEL) >= TC_MIN_SHARE),
        "OV": bool((absent & ev.outside).any()),
        "SV": bool(side.max() / side.min() > SV_RATIO),
        "FM": bool((centre_speeds(ev.boxes, exist) > FM_SPEED).sum() >= FM_MIN_PAIRS),
        "OC": bool((absent & ~ev.outside).any()),
        "DBC": bool(near.size and near.mean() >= DBC_MIN_SHARE),
    }
    flags.update(zip(("TS", "SS", "MS", "NS"), size_flags(ev.boxes, exist)))
    return {name: flags[name] for name in ATTRIBUTES}
