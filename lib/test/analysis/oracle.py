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
  moved by at least :data:`STILL_PX`); the most that a better motion encoder ``Phi`` could give on ``D_t``.

Where the target's centre is outside the search crop the map is all zero, as the training label of such a crop.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from lib.synthetic.attributes import TC_LEVEL
from lib.test.analysis.failures import FrameConditions
from lib.test.evaluation.datasets import Sequence
from lib.test.evaluation.tracker import first_labelled_frame
from lib.test.parameter import TrackerParams
from lib.test.tracker.cmrtrack import CMRTrackTracker
from lib.utils.crop import CropWindow
from lib.utils.errors import ConfigError, DataError
from lib.utils.heatmap import generate_heatmap

ORACLE_MODES = ("oracle", "visible")
STILL_PX = 1.0  # a target that moved less since the previous frame leaves no trace in D_t (failure_analysis's default)


def visible_frames(cond: FrameConditions) -> np.ndarray:
    """(N,) bool: frames ``t >= 1`` whose difference map can show the target (module docstring)."""
    previous = np.concatenate([[False], cond.exist[:-1]])
    return cond.exist & previous & (np.abs(cond.contrast) >= TC_LEVEL) & (cond.displacement >= STILL_PX)


def shown_frames(cond: FrameConditions, mode: str) -> np.ndarray:
    """(N,) bool frames in which ``mode`` gives the tracker ``G_t``: every labelled one (``oracle``) or the
    :func:`visible_frames` (``visible``)."""
    if mode == "oracle":
        return cond.exist.copy()
    if mode == "visible":
        return visible_frames(cond)
    raise ConfigError(f"motion mode must be one of {', '.join(ORACLE_MODES)}, got {mode!r}")


def crop_heatmap(box: np.ndarray, window: CropWindow, size: int) -> torch.Tensor:
    """(1, 1, size, size) Gaussian target of the image ``xywh`` ``box`` in the crop cut with ``window``, on a grid of
    ``size`` cells a side, as the training labels: normalised crop coordinates, all zero unless the box's centre
    lies inside the crop."""
    normalised = window.box_to_crop(box) / window.out_size
    centre = normalised[:2] + 0.5 * normalised[2:]
    inside = torch.tensor([bool(np.all((centre >= 0.0) & (centre < 1.0)))])
    return generate_heatmap(torch.from_numpy(normalised[None]), size, inside).unsqueeze(1)


class OracleMotionTracker(CMRTrackTracker):
    """CMRTrack's tracker with ``G_t`` as the motion map in the frames where :meth:`set_sequence`'s ``shown`` is
    True and zeros elsewhere. ``network`` (for tests) replaces the one built from ``params``."""

    def __init__(self, params: TrackerParams, network: nn.Module | None = None) -> None:
        super().__init__(params, network)
        self.grid = params.search_size // params.cfg.MODEL.BACKBONE.STRIDE
        self.sequence: Sequence | None = None  # set, not yet initialised on
        self.current: Sequence | None = None  # being tracked
        self.shown = np.zeros(0, bool)
        self.first = 0

    def set_sequence(self, seq: Sequence, shown: np.ndarray) -> None:
        """Labels of the sequence tracked next and its (N,) bool frames with a motion map; the tracker must be
        initialised on ``seq``'s first labelled frame, as :func:`~lib.test.evaluation.tracker.track_sequence` does."""
        if len(shown) != seq.num_frames:
            raise DataError(f"{seq.name}: {len(shown)} motion frames for {seq.num_frames} frames")
        self.sequence, self.shown = seq, np.asarray(shown, bool)
        self.first = first_labelled_frame(seq.labels, seq.name)

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """As CMRTrack's, once per :meth:`set_sequence` (a second sequence without it would reuse stale labels)."""
        if self.sequence is None:
            raise DataError("OracleMotionTracker: set_sequence was not called before this sequence")
        self.current, self.sequence = self.sequence, None
        return super().initialize(image, info)

    def oracle_motion(self, window: CropWindow) -> torch.Tensor:
        """(1, 1, H, W) motion map of the current frame on the score grid, in the network's dtype."""
        frame = self.first + self.frame_id
        if frame >= len(self.shown):
            raise DataError(f"{self.current.name}: frame {frame} is beyond its {len(self.shown)} frames")
        if not self.shown[frame]:
            heatmap = torch.zeros(1, 1, self.grid, self.grid)
        else:
            heatmap = crop_heatmap(self.current.labels.boxes[frame], window, self.grid)
        return heatmap.to(device=self.params.device, dtype=self.params.dtype)

    def run_network(self, search: torch.Tensor, crop: np.ndarray, window: CropWindow) -> dict[str, torch.Tensor]:
        """``network(template, search, diff=D_t, motion=G_t or zeros)``."""
        return self.network(self.template, search, diff=self.difference(crop, window),
                            motion=self.oracle_motion(window))
