"""Turning the frames a sampler drew into one training sample: crops, boxes in crop coordinates, augmentation.

Batch keys (after the default collate, ``B`` = batch size, ``Tz`` = ``DATA.TEMPLATE.SIZE``,
``Sx`` = ``DATA.SEARCH.SIZE``). Boxes are ``[x, y, w, h]`` with ``x, y`` the top-left corner, divided by the crop
size (so the crop spans [0, 1]); they are not clipped to the crop. Images are RGB, values in [0, 1] normalised with
``DATA.MEAN`` / ``DATA.STD``.

================ ==================== ===================================================================
key              shape, dtype         content
================ ==================== ===================================================================
template_images  (B, 3, Tz, Tz) f32   template crop, ``DATA.TEMPLATE.FACTOR`` x sqrt(w h) around its box
template_anno    (B, 4) f32           template box in the template crop
search_images    (B, 3, Sx, Sx) f32   search crop, ``DATA.SEARCH.FACTOR`` around the jittered search box
search_anno      (B, 4) f32           target box in the search crop; all zeros for negatives
history_images   (B, 3, Sx, Sx) f32   frame t-k cropped with exactly the search crop's window, same flip
                                      and brightness (a static pixel is identical in both crops)
history_anno     (B, 4) f32           target box in the history crop (search crop coordinates); all
                                      zeros where the history frame has no labelled box
history_valid    (B,) bool            the history frame has a labelled box (``history_anno`` is meaningful)
positive         (B,) bool            the search crop holds the target (its centre is inside the crop);
                                      False: the target is absent from the frame or the crop is placed
                                      away from it, so the crop holds no target pixel
skipped          (B,) int64           unreadable frames replaced while drawing this sample (each is logged
                                      with its file name; the batch sum is the number of skips)
================ ==================== ===================================================================

Gaussian score-map targets are computed from ``search_anno`` by the actor, as in OSTrack.

Windows follow OSTrack: the search box is jittered (size ``* exp(randn * SCALE_JITTER)``, centre
``+ (rand - 0.5) * sqrt(jittered w h) * CENTER_JITTER``) and the square window of side
``ceil(sqrt(jittered w h) * FACTOR)`` is centred on it (:func:`lib.utils.crop.window_around`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from lib.train.data.transforms import AugSettings, PhotometricParams, draw_params, flip_box, image_to_tensor
from lib.utils.crop import CropWindow, crop_image, window_around

_JITTER_TRIES = 10
_AWAY_TRIES = 8
_AWAY_MARGIN_PX = 2.0


@dataclass(frozen=True)
class CropSettings:
    """Crop geometry of one branch (``DATA.TEMPLATE`` or ``DATA.SEARCH``)."""

    size: int
    factor: float
    center_jitter: float
    scale_jitter: float

    @classmethod
    def from_cfg(cls, node: Any) -> "CropSettings":
        return cls(int(node.SIZE), float(node.FACTOR), float(node.CENTER_JITTER), float(node.SCALE_JITTER))


@dataclass
class RawSample:
    """Frames and boxes drawn by the sampler, in image pixels (``xywh``); images (H, W, 3) uint8 RGB.

    Attributes:
        template_image, template_box: the template frame and its (labelled) box.
        search_image: frame t.
        search_box: its box, or None when the target is absent (then ``anchor_box`` places the window).
        history_image: frame t-k.
        history_box: its box, or None when it has no labelled box.
        positive: the search crop must hold the target; for a negative with a ``search_box`` the window is
            placed away from that box.
        anchor_box: for negatives without ``search_box``: where the target was last seen, template-sized.
    """

    template_image: np.ndarray
    template_box: np.ndarray
    search_image: np.ndarray
    search_box: np.ndarray | None
    history_image: np.ndarray
    history_box: np.ndarray | None
    positive: bool
    anchor_box: np.ndarray | None = None


def jitter_box(box: np.ndarray, settings: CropSettings, rng: np.random.Generator) -> np.ndarray:
    """(4,) ``xywh`` -> the box with OSTrack's scale and centre jitter."""
    size = box[2:] * np.exp(rng.standard_normal(2) * settings.scale_jitter)
    max_offset = math.sqrt(float(size.prod())) * settings.center_jitter
    centre = box[:2] + 0.5 * box[2:] + max_offset * (rng.random(2) - 0.5)
    return np.concatenate([centre - 0.5 * size, size])


def holds_centre(window: CropWindow, box: np.ndarray) -> bool:
    """True if the centre of ``box`` (image ``xywh``) lies inside the crop of ``window``."""
    crop_box = window.box_to_crop(box)
    cx, cy = crop_box[:2] + 0.5 * crop_box[2:]
    return bool(0.0 <= cx < window.out_size and 0.0 <= cy < window.out_size)


def window_on_target(box: np.ndarray, settings: CropSettings, rng: np.random.Generator) -> CropWindow:
    """A jittered window whose crop holds the centre of ``box`` (redrawn up to 10 times, then unjittered)."""
    for _ in range(_JITTER_TRIES):
        window = window_around(jitter_box(box, settings, rng), settings.factor, settings.size)
        if holds_centre(window, box):
            return window
    return window_around(box, settings.factor, settings.size)


def window_away_from(box: np.ndarray, settings: CropSettings, image_hw: tuple[int, int],
                     rng: np.random.Generator) -> CropWindow:
    """A window of the jittered search size that does not overlap ``box`` (a negative crop of a labelled frame).

    The window centre is moved from the box centre in a random direction until the square and the box are
    separated along one axis, plus a margin of 2 to ``side / 2`` pixels; directions that keep the centre inside
    the image are preferred (up to 8 tries).
    """
    side = window_around(jitter_box(box, settings, rng), settings.factor, settings.size).side
    centre = box[:2] + 0.5 * box[2:]
    half_gap = 0.5 * (side + box[2:])
    height, width = image_hw
    for _ in range(_AWAY_TRIES):
        angle = rng.uniform(0.0, 2.0 * math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        distance = 1.0 / float(np.max(np.abs(direction) / half_gap))
        distance += _AWAY_MARGIN_PX + rng.uniform(0.0, 0.5 * side)
        cx, cy = centre + distance * direction
        if 0.0 <= cx < width and 0.0 <= cy < height:
            break
    return CropWindow(x0=float(round(cx - 0.5 * side)), y0=float(round(cy - 0.5 * side)), side=side,
                      out_size=settings.size)


class TrackingProcessing:
    """Crops, maps boxes and augments a :class:`RawSample` (see the module docstring for the output keys).

    Args:
        template, search: crop geometry of the two branches.
        aug: augmentation settings (all zero for validation).
        mean, std: per-channel RGB normalisation of values in [0, 1].
    """

    def __init__(self, template: CropSettings, search: CropSettings, aug: AugSettings,
                 mean: list[float], std: list[float]) -> None:
        self.template = template
        self.search = search
        self.aug = aug
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)

    @classmethod
    def from_cfg(cls, cfg: Any, training: bool) -> "TrackingProcessing":
        """Settings from ``cfg.DATA``; ``training=False`` turns the augmentations off (jitter stays, as OSTrack)."""
        aug = AugSettings.from_cfg(cfg.DATA.AUG) if training else AugSettings()
        return cls(CropSettings.from_cfg(cfg.DATA.TEMPLATE), CropSettings.from_cfg(cfg.DATA.SEARCH), aug,
                   list(cfg.DATA.MEAN), list(cfg.DATA.STD))

    def search_window(self, raw: RawSample, rng: np.random.Generator) -> CropWindow:
        """The window shared by the search and history crops."""
        if raw.positive:
            return window_on_target(raw.search_box, self.search, rng)
        if raw.search_box is None:
            return window_around(jitter_box(raw.anchor_box, self.search, rng), self.search.factor, self.search.size)
        return window_away_from(raw.search_box, self.search, raw.search_image.shape[:2], rng)

    def _crop(self, image: np.ndarray, window: CropWindow, params: PhotometricParams) -> torch.Tensor:
        return image_to_tensor(crop_image(image, window), params, self.mean, self.std)

    @staticmethod
    def _anno(window: CropWindow, box: np.ndarray | None, params: PhotometricParams) -> torch.Tensor:
        if box is None:
            return torch.zeros(4, dtype=torch.float32)
        normalised = window.box_to_crop(box) / window.out_size
        return torch.from_numpy(flip_box(normalised, params).astype(np.float32))

    def __call__(self, raw: RawSample, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """Return the sample's tensors (all keys of the module docstring except ``skipped``)."""
        template_window = window_on_target(raw.template_box, self.template, rng)
        search_window = self.search_window(raw, rng)
        template_params = draw_params(rng, self.aug)
        search_params = draw_params(rng, self.aug)
        search_box = raw.search_box if raw.positive else None
        return {
            "template_images": self._crop(raw.template_image, template_window, template_params),
            "template_anno": self._anno(template_window, raw.template_box, template_params),
            "search_images": self._crop(raw.search_image, search_window, search_params),
            "search_anno": self._anno(search_window, search_box, search_params),
            "history_images": self._crop(raw.history_image, search_window, search_params),
            "history_anno": self._anno(search_window, raw.history_box, search_params),
            "history_valid": torch.tensor(raw.history_box is not None),
            "positive": torch.tensor(bool(raw.positive)),
        }
