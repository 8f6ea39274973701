"""How much a perfect motion map would give: CMRTrack tracked with the ground truth's Gaussian in place of ``M_t``.

A diagnosis, not a tracker: it reads the sequence's labels while tracking. In each frame the network's motion map
``M_t`` (token modulation and score fusion alike) is replaced by the Gaussian target ``G_t`` that ``L_motion``
trains ``M_t`` towards (:func:`lib.utils.heatmap.generate_heatmap` of the labelled box in the search crop, on the
score grid), everything else staying the trained network's. Two masks say in which frames ``G_t`` is given
(elsewhere the map is all zero, as ``M_t`` should be where there is no target motion):

- ``oracle``: every frame in which the target is labelled; the most that the fusion and the modulation can take
  from a motion map;
- ``visible``: only the frames in which the difference map ``D_t`` shows the target (:func:`visible_frames`: it
  exists in this frame and the previous one, its contrast is at least the crossover level in magnitude and it
  moved by at least ``still_px``); the most that a better motion encoder ``Phi`` could give on ``D_t``.

Where the target is outside the search crop ``G_t`` is (nearly) zero by itself.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from lib.synthetic.attributes import TC_LEVEL
from lib.test.analysis.failures import FrameConditions
from lib.test.parameter import TrackerParams
from lib.test.tracker.cmrtrack import CMRTrackTracker
from lib.utils.crop import CropWindow
from lib.utils.errors import DataError
from lib.utils.heatmap import generate_heatmap

ORACLE_MODES = ("oracle", "visible")


def visible_frames(cond: FrameConditions, still_px: float = 1.0) -> np.ndarray:
    """(N,) bool: frames ``t >= 1`` whose difference map can show the target (module docstring)."""
    previous = np.concatenate([[False], cond.exist[:-1]])
    return cond.exist & previous & (np.abs(cond.contrast) >= TC_LEVEL) & (cond.displacement >= still_px)


def crop_heatmap(box: np.ndarray, window: CropWindow, size: int) -> torch.Tensor:
    """(1, 1, size, size) Gaussian target of the image ``xywh`` ``box`` in the crop cut with ``window``, on a grid of
    ``size`` cells a side (as the training labels: normalised crop coordinates)."""
    normalised = window.box_to_crop(box) / window.out_size
    return generate_heatmap(torch.from_numpy(normalised[None]), size).unsqueeze(1)


class OracleMotionTracker(CMRTrackTracker):
    """CMRTrack's tracker with ``G_t`` as the motion map in the frames where :meth:`set_sequence`'s ``shown`` is
    True and zeros elsewhere. ``network`` (for tests) replaces the one built from ``params``."""

    def __init__(self, params: TrackerParams, network: nn.Module | None = None) -> None:
        super().__init__(params, network)
        self.grid = params.search_size // params.cfg.MODEL.BACKBONE.STRIDE
        self.boxes: np.ndarray | None = None
        self.shown: np.ndarray | None = None
        self.first = 0

    def set_sequence(self, boxes: np.ndarray, shown: np.ndarray, first: int) -> None:
        """The next sequence's (N, 4) ``xywh`` labels, (N,) bool frames with a motion map, and the frame the
        tracker is initialised on (``first``: the first labelled one)."""
        if boxes.shape != (len(shown), 4):
            raise DataError(f"{len(boxes)} label boxes for {len(shown)} frames")
        self.boxes, self.shown, self.first = np.asarray(boxes, dtype=np.float64), np.asarray(shown, bool), first

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """As CMRTrack's; :meth:`set_sequence` must have given the sequence's labels."""
        if self.boxes is None:
            raise DataError("OracleMotionTracker: set_sequence was not called before initialize")
        return super().initialize(image, info)

    def oracle_motion(self, window: CropWindow) -> torch.Tensor:
        """(1, 1, H, W) motion map of the current frame on the score grid, in the network's dtype."""
        frame = self.first + self.frame_id
        if frame >= len(self.shown):
            raise DataError(f"frame {frame}: beyond the {len(self.shown)} labelled frames given to set_sequence")
        if not self.shown[frame]:
            heatmap = torch.zeros(1, 1, self.grid, self.grid)
        else:
            heatmap = crop_heatmap(self.boxes[frame], window, self.grid)
        return heatmap.to(device=self.params.device, dtype=self.params.dtype)

    def run_network(self, search: torch.Tensor, crop: np.ndarray, window: CropWindow) -> dict[str, torch.Tensor]:
        """``network(template, search, diff=D_t, motion=G_t or zeros)``."""
        return self.network(self.template, search, diff=self.difference(crop, window),
                            motion=self.oracle_motion(window))
