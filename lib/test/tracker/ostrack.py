"""OSTrack's test tracker: template crop once, search crop around the previous state, Hann-windowed score peak.

Per frame (:meth:`OSTrackTracker.track`), in small steps that subclasses (the CMR tracker) override:

1. :meth:`~OSTrackTracker.search_window`: the square window of side ``ceil(sqrt(w * h) * TEST.SEARCH_FACTOR)``
   around the previous state, resized to ``TEST.SEARCH_SIZE``;
2. :meth:`~OSTrackTracker.preprocess`: crop -> normalised (1, 3, S, S) tensor in the network's dtype;
3. :meth:`~OSTrackTracker.run_network`: ``network(template, search)`` -> ``score_map`` (1, 1, H, W), ``size_map``
   and ``offset_map`` (1, 2, H, W);
4. :meth:`~OSTrackTracker.decode`: score map times the Hann window (``TEST.WINDOW``), box at the peak with
   ``box_head.cal_bbox``, mapped from crop to image pixels with the window;
5. :meth:`~OSTrackTracker.update_state`: the box clipped to the image (margin 10, as OSTrack) becomes the new state,
   unless ``TEST.ABSENT_THRESHOLD > 0`` and the windowed peak is below it: then the output is ``[]`` and the last
   state is kept.

The previous frame stays available as ``prev_image`` (the initial frame before the first ``track``). Where the
tracker starts on a sequence whose first frame has no target is decided by the sequence runner
(:mod:`lib.test.evaluation.tracker`).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from lib.test.parameter import TrackerParams
from lib.test.tracker.basetracker import BaseTracker, clip_box, load_network
from lib.test.tracker.data_utils import Preprocessor
from lib.test.utils.hann import hann2d
from lib.utils.crop import CropWindow, crop_image, window_around

CLIP_MARGIN = 10.0


class OSTrackTracker(BaseTracker):
    """The baseline's tracker. ``network`` (for tests) replaces the one built from ``params``."""

    def __init__(self, params: TrackerParams, network: nn.Module | None = None) -> None:
        super().__init__(params)
        cfg = params.cfg
        network = load_network(params) if network is None else network
        self.network = network.to(device=params.device, dtype=params.dtype).eval()
        self.preprocessor = Preprocessor(cfg.DATA.MEAN, cfg.DATA.STD, params.device, params.dtype)
        feat_size = params.search_size // cfg.MODEL.BACKBONE.STRIDE
        self.output_window = hann2d(feat_size, feat_size).to(params.device) if cfg.TEST.WINDOW else None
        self.absent_threshold = float(cfg.TEST.ABSENT_THRESHOLD)
        self.template: torch.Tensor | None = None
        self.state: list[float] = []
        self.prev_image: np.ndarray | None = None

    def initialize(self, image: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """Crop the template once around ``info["init_bbox"]`` (``[x, y, w, h]``, positive size)."""
        init_box = [float(v) for v in info["init_bbox"]]
        window = window_around(init_box, self.params.template_factor, self.params.template_size)
        with torch.inference_mode():
            self.template = self.preprocess(crop_image(image, window))
        self.state = init_box
        self.prev_image = image
        self.frame_id = 0
        return {"target_bbox": list(init_box)}

    def track(self, image: np.ndarray) -> dict[str, Any]:
        """One frame: ``{"target_bbox": [x, y, w, h] or [], "best_score": windowed peak score}``."""
        self.frame_id += 1
        window = self.search_window()
        with torch.inference_mode():
            crop = crop_image(image, window)
            out = self.run_network(self.preprocess(crop), crop, window)
            box, score = self.decode(out, window)
        return {"target_bbox": self.update_state(box, score, image), "best_score": score}

    def search_window(self) -> CropWindow:
        """The search window around the current state."""
        return window_around(self.state, self.params.search_factor, self.params.search_size)

    def preprocess(self, crop: np.ndarray) -> torch.Tensor:
        """(S, S, 3) uint8 BGR crop -> (1, 3, S, S) network input."""
        return self.preprocessor.process(crop)

    def run_network(self, search: torch.Tensor, crop: np.ndarray, window: CropWindow) -> dict[str, torch.Tensor]:
        """Network outputs for the search tensor (1, 3, S, S) made from ``crop`` ((S, S, 3) uint8, cut with
        ``window``)."""
        return self.network(template=self.template, search=search)

    def decode(self, out: dict[str, torch.Tensor], window: CropWindow) -> tuple[np.ndarray, float]:
        """-> (box ``[x, y, w, h]`` in image pixels, not clipped; windowed peak score), in float32."""
        score_map = self.windowed_score(out)
        cxcywh = self.network.box_head.cal_bbox(score_map, out["size_map"].float(), out["offset_map"].float())
        cx, cy, w, h = (cxcywh[0].double().cpu().numpy() * window.out_size).tolist()
        box = window.box_to_image(np.array([cx - 0.5 * w, cy - 0.5 * h, w, h]))
        return box, float(score_map.max())

    def windowed_score(self, out: dict[str, torch.Tensor]) -> torch.Tensor:
        """(1, 1, H, W) float32 map whose peak is decoded: ``score_map`` times the Hann window (if ``TEST.WINDOW``)."""
        score_map = out["score_map"].float()
        return score_map if self.output_window is None else score_map * self.output_window

    def update_state(self, box: np.ndarray, score: float, image: np.ndarray) -> list[float]:
        """Take ``box`` as the new state and return it clipped, or return ``[]`` (target absent, state kept)."""
        self.prev_image = image
        if 0.0 < self.absent_threshold and score < self.absent_threshold:
            return []
        height, width = image.shape[:2]
        self.state = clip_box(box, height, width, margin=CLIP_MARGIN)
        return list(self.state)
