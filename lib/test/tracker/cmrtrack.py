"""CMRTrack's test tracker: the baseline's procedure with a history crop, causal, one forward pass per frame.

The history ``X_{t-1}`` paired with the search crop ``X_t`` is (``TEST.HISTORY_MODE``):

- ``aligned`` (default, as in training): the previous frame cropped with the *current* search window, so that a
  static scene point falls on the same crop pixel in both crops;
- ``stored``: the previous frame's search crop as it was cut (the paper's wording).

On the first tracked frame the history is the initial frame (cropped with the current window in both modes). No
counterfactual input is built at test time. The tracker computes ``D_t = mean_c |X_t - X_{t-1}|`` itself, from the
two uint8 crops (:func:`pixel_difference`), and hands it to the network as ``diff``: the same map that the network's
:class:`~lib.models.cmr.motion.DifferenceMap` computes from the normalised crops in training (pixels / 255, equal up
to float rounding), without normalising the history crop, and exact where a bf16 network would round it. The
network's ``score_map`` is the fused map ``S_final``, so the baseline's peak decoding and absent-target rule apply
unchanged. Where the Hann window goes (``TEST.WINDOW_ON``, with ``TEST.WINDOW``):

- ``final`` (default): the baseline's rule on the fused map, ``hann * S_final``;
- ``appearance``: ``hann * S_t + (S_final - S_t)``, the window on the appearance map only and the motion-aware
  correction ``beta r_t (S_m - S_t)`` added unwindowed. ``D_t`` is symmetric in the two frames, so a target that
  jumps leaves motion evidence both where it is and where it was, and the latter is the window's centre, where
  ``hann * S_final`` weights it most (docs/results.md, "Testing that diagnosis", compares the rules on val).

Precision: at ``bf16`` or ``fp16`` the score fusion stays in float32, as autocast keeps ``log`` and ``softmax`` in
float32; its maps are (1, 1, 16, 16), so this costs nothing and saves the casts of its many small operations.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from lib.test.parameter import TrackerParams
from lib.test.tracker.ostrack import OSTrackTracker
from lib.utils.crop import CropWindow, crop_image

HISTORY_MODES = ("aligned", "stored")
WINDOW_TARGETS = ("final", "appearance")
CHANNEL_MEAN = np.full((1, 3), 1.0 / (3 * 255.0), dtype=np.float32)  # mean over 3 channels of pixels / 255


def pixel_difference(current: np.ndarray, history: np.ndarray, device: torch.device | str = "cpu",
                     dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``D_t = mean_c |X_t - X_{t-1}|`` of two (S, S, 3) uint8 crops, in [0, 1] (pixel / 255): (1, 1, S, S)."""
    diff = cv2.transform(cv2.absdiff(current, history).astype(np.float32), CHANNEL_MEAN)
    return torch.from_numpy(diff).to(device=device, dtype=dtype)[None, None]


class CMRTrackTracker(OSTrackTracker):
    """The cmrtrack tracker. ``network`` (for tests) replaces the one built from ``params``."""

    def __init__(self, params: TrackerParams, network: nn.Module | None = None) -> None:
        history_mode = params.cfg.choice("TEST.HISTORY_MODE", HISTORY_MODES)
        window_on = params.cfg.choice("TEST.WINDOW_ON", WINDOW_TARGETS)
        super().__init__(params, network)
        if self.network.score_fusion is not None:
            self.network.score_fusion.float()
        self.history_mode = history_mode
        self.window_on = window_on
        self.previous_crop: np.ndarray | None = None

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """As the baseline; the initial frame becomes the first history."""
        self.previous_crop = None
        return super().initialize(image, info)

    def history(self, window: CropWindow) -> np.ndarray:
        """(S, S, 3) uint8 history crop for the current search ``window``."""
        if self.history_mode == "stored" and self.previous_crop is not None:
            return self.previous_crop
        return crop_image(self.prev_image, window)

    def difference(self, crop: np.ndarray, window: CropWindow) -> torch.Tensor:
        """``D_t`` (1, 1, S, S) of the search ``crop`` cut with ``window`` and its history; the crop is kept as the
        next ``stored`` history."""
        diff = pixel_difference(crop, self.history(window), self.params.device, self.params.dtype)
        self.previous_crop = crop
        return diff

    def run_network(self, search: torch.Tensor, crop: np.ndarray, window: CropWindow) -> dict[str, torch.Tensor]:
        """``network(template, search, diff=D_t)``."""
        return self.network(self.template, search, diff=self.difference(crop, window))

    def windowed_score(self, out: dict[str, torch.Tensor]) -> torch.Tensor:
        """(1, 1, H, W) float32 map to decode: as the baseline for ``final``; for ``appearance`` the Hann window
        times ``S_t`` plus the unwindowed correction ``S_final - S_t``."""
        if self.window_on == "final" or self.output_window is None:
            return super().windowed_score(out)
        appearance = out["score_map_app"].float()
        return self.output_window * appearance + (out["score_map"].float() - appearance)
