"""The test-tracker interface, network loading and box clipping shared by every script's tracker.

A tracker follows pytracking/OSTrack: ``initialize(image, {"init_bbox": [x, y, w, h]})`` on the first frame, then
``track(image) -> {"target_bbox": [x, y, w, h] or [], "best_score": float}`` on each following frame. Images are
(H, W, 3) uint8 BGR arrays; boxes are ``[x, y, w, h]`` in image pixels with ``x, y`` the top-left corner.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from torch import nn

from lib.models.load_pretrained import load_pretrained
from lib.registry import get_script
from lib.test.parameter import TrackerParams


class BaseTracker:
    """Base class of the test trackers; subclasses implement :meth:`initialize` and :meth:`track`."""

    def __init__(self, params: TrackerParams) -> None:
        self.params = params
        self.frame_id = 0

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """Start tracking ``info["init_bbox"]`` in ``image``; returns ``{"target_bbox": init_bbox}``."""
        raise NotImplementedError

    def track(self, image: np.ndarray) -> dict[str, Any]:
        """Locate the target in the next frame; ``target_bbox`` is ``[]`` when it is reported absent."""
        raise NotImplementedError


def load_network(params: TrackerParams) -> nn.Module:
    """Build the script's network (``training=False``) and load ``params.checkpoint`` into it (key ``net``,
    ``strict=True``, ``weights_only=True``). The network stays float32 on the CPU.

    Raises:
        CheckpointError: missing, truncated or unsafe file, or a checkpoint of another architecture.
    """
    network = get_script(params.script).build_model(params.cfg, training=False)
    load_pretrained(network, params.checkpoint, strict=True)
    return network


def clip_box(box: Sequence[float], height: int, width: int, margin: float = 0.0) -> list[float]:
    """Clip an ``[x, y, w, h]`` box to a ``height x width`` image, as OSTrack's ``clip_box``.

    The top-left corner is kept in ``[0, W - margin] x [0, H - margin]``, the bottom-right corner in
    ``[margin, W] x [margin, H]``, and the size is at least ``margin``; so at least ``margin`` pixels of the box
    stay inside the image.
    """
    x1, y1, w, h = (float(v) for v in box)
    x2, y2 = x1 + w, y1 + h
    x1 = min(max(0.0, x1), width - margin)
    x2 = min(max(margin, x2), float(width))
    y1 = min(max(0.0, y1), height - margin)
    y2 = min(max(margin, y2), float(height))
    return [x1, y1, max(margin, x2 - x1), max(margin, y2 - y1)]
