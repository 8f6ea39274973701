"""CMRTrack's test tracker: the baseline's procedure with a history crop, causal, one forward pass per frame.

The history ``X_{t-1}`` given to the network with the search crop ``X_t`` is (``TEST.HISTORY_MODE``):

- ``aligned`` (default, as in training): the previous frame cropped with the *current* search window, so that a
  static scene point falls on the same crop pixel in both crops;
- ``stored``: the previous frame's search crop as it was cut (the paper's wording).

On the first tracked frame the history is the initial frame (cropped with the current window in both modes). No
counterfactual input is built at test time. The network's ``score_map`` is the fused map ``S_final``, so the
baseline's Hann window, peak decoding and absent-target rule apply unchanged.

Precision: at ``bf16`` or ``fp16`` the score fusion stays in float32, as autocast keeps ``log`` and ``softmax`` in
float32; its maps are (1, 1, 16, 16), so this costs nothing and saves the casts of its many small operations.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from lib.test.parameter import TrackerParams
from lib.test.tracker.ostrack import OSTrackTracker
from lib.utils.crop import CropWindow, crop_image
from lib.utils.errors import ConfigError

HISTORY_MODES = ("aligned", "stored")


class CMRTrackTracker(OSTrackTracker):
    """The cmrtrack tracker. ``network`` (for tests) replaces the one built from ``params``."""

    def __init__(self, params: TrackerParams, network: nn.Module | None = None) -> None:
        mode = params.cfg.TEST.HISTORY_MODE
        if mode not in HISTORY_MODES:
            raise ConfigError(f"TEST.HISTORY_MODE must be one of {', '.join(HISTORY_MODES)}, got {mode!r}")
        super().__init__(params, network)
        if self.network.score_fusion is not None:
            self.network.score_fusion.float()
        self.history_mode = mode
        self.previous_search: torch.Tensor | None = None

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """As the baseline; the initial frame becomes the first history."""
        self.previous_search = None
        return super().initialize(image, info)

    def history(self, window: CropWindow) -> torch.Tensor:
        """(1, 3, S, S) history crop for the current search ``window``."""
        if self.history_mode == "stored" and self.previous_search is not None:
            return self.previous_search
        return self.preprocess(crop_image(self.prev_image, window))

    def run_network(self, search: torch.Tensor, image: np.ndarray, window: CropWindow) -> dict[str, torch.Tensor]:
        """``network(template, search, history)``; the search crop is kept as the next ``stored`` history."""
        history = self.history(window)
        self.previous_search = search
        return self.network(self.template, search, history)
