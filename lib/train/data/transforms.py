"""OSTrack's training augmentations, drawn from a numpy Generator and applied jointly to a group of crops.

OSTrack applies grayscale conversion (probability ``DATA.AUG.GRAY_PROB``), a brightness factor drawn uniformly
from ``[1 - BRIGHTNESS_JITTER, 1 + BRIGHTNESS_JITTER]`` (on values in [0, 1], clamped) and a horizontal flip
(``FLIP_PROB``), then mean/std normalisation. One draw of :class:`PhotometricParams` is applied to every crop of a
group, so the search and history crops of a sample get the identical flip and brightness factor.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch


@dataclass(frozen=True)
class AugSettings:
    """Augmentation probabilities and strengths (``DATA.AUG``); all zero disables augmentation."""

    gray_prob: float = 0.0
    brightness_jitter: float = 0.0
    flip_prob: float = 0.0

    @classmethod
    def from_cfg(cls, aug: Any) -> "AugSettings":
        """Read ``cfg.DATA.AUG``."""
        return cls(float(aug.GRAY_PROB), float(aug.BRIGHTNESS_JITTER), float(aug.FLIP_PROB))


@dataclass(frozen=True)
class PhotometricParams:
    """One draw of the augmentations: grayscale, brightness factor, horizontal flip."""

    gray: bool
    brightness: float
    flip: bool


def draw_params(rng: np.random.Generator, aug: AugSettings) -> PhotometricParams:
    """Draw augmentation parameters (always three draws, so the rng stream does not depend on the settings)."""
    gray = bool(rng.random() < aug.gray_prob)
    brightness = float(rng.uniform(max(0.0, 1.0 - aug.brightness_jitter), 1.0 + aug.brightness_jitter))
    flip = bool(rng.random() < aug.flip_prob)
    return PhotometricParams(gray=gray, brightness=brightness, flip=flip)


def to_gray_rgb(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 3) uint8 with the luminance in every channel."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return np.repeat(gray[:, :, None], 3, axis=2)


def image_to_tensor(image: np.ndarray, params: PhotometricParams, mean: np.ndarray,
                    std: np.ndarray) -> torch.Tensor:
    """Augment and normalise one crop.

    Args:
        image: (S, S, 3) uint8 RGB crop.
        params: the group's augmentation draw.
        mean, std: (3,) float32, applied to values in [0, 1].

    Returns:
        (3, S, S) float32 ``(clamp(image / 255 * brightness, 0, 1) - mean) / std``, flipped left-right if drawn.
    """
    if params.gray:
        image = to_gray_rgb(image)
    if params.flip:
        image = image[:, ::-1]
    values = np.minimum(image.astype(np.float32) * np.float32(params.brightness / 255.0), np.float32(1.0))
    values = (values - mean) / std
    return torch.from_numpy(np.ascontiguousarray(values.transpose(2, 0, 1)))


def flip_box(box: np.ndarray, params: PhotometricParams) -> np.ndarray:
    """(4,) crop-normalised ``xywh`` -> the same box after the group's flip (``x -> 1 - x - w``).

    A zero-size box (no target) is returned unchanged, so it stays all zeros.
    """
    if not params.flip or box[2] <= 0:
        return box
    return np.array([1.0 - box[0] - box[2], box[1], box[2], box[3]], dtype=box.dtype)
