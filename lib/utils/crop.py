"""Square crop windows around a box, as OSTrack's ``sample_target``, shared by training and tracking.

Coordinates are continuous pixels with the image's top-left corner at (0, 0); a box is ``[x, y, w, h]`` with
``x, y`` its top-left corner. A window of side ``side`` whose top-left corner is ``(x0, y0)`` is resized to
``out_size x out_size``; a point maps as ``crop = (image - x0) * out_size / side``. Pixels outside the image are
filled with zeros (OSTrack pads with zeros too).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class CropWindow:
    """A square window in image coordinates and the size it is resized to."""

    x0: float
    y0: float
    side: float
    out_size: int

    @property
    def scale(self) -> float:
        """Crop pixels per image pixel (OSTrack's ``resize_factor``)."""
        return self.out_size / self.side

    def box_to_crop(self, box: np.ndarray) -> np.ndarray:
        """(..., 4) image ``xywh`` -> crop ``xywh`` in crop pixels."""
        box = np.asarray(box, dtype=np.float64)
        out = box.copy()
        out[..., 0] = (box[..., 0] - self.x0) * self.scale
        out[..., 1] = (box[..., 1] - self.y0) * self.scale
        out[..., 2:] = box[..., 2:] * self.scale
        return out

    def box_to_image(self, box: np.ndarray) -> np.ndarray:
        """(..., 4) crop ``xywh`` in crop pixels -> image ``xywh``."""
        box = np.asarray(box, dtype=np.float64)
        out = box.copy()
        out[..., 0] = box[..., 0] / self.scale + self.x0
        out[..., 1] = box[..., 1] / self.scale + self.y0
        out[..., 2:] = box[..., 2:] / self.scale
        return out


def window_around(box: np.ndarray | list[float], factor: float, out_size: int) -> CropWindow:
    """The window of side ``ceil(sqrt(w * h) * factor)`` centred on ``box`` (OSTrack's crop size rule)."""
    x, y, w, h = (float(v) for v in box)
    if not (w > 0 and h > 0 and math.isfinite(w * h)):
        raise ValueError(f"cannot place a crop window around a box of size {w} x {h}")
    side = max(math.ceil(math.sqrt(w * h) * factor), 1)
    return CropWindow(x0=float(round(x + 0.5 * w - 0.5 * side)), y0=float(round(y + 0.5 * h - 0.5 * side)),
                      side=float(side), out_size=int(out_size))


def crop_image(image: np.ndarray, window: CropWindow) -> np.ndarray:
    """Crop ``window`` out of an (H, W, C) uint8 image and resize it to (out_size, out_size, C), zero-padded, with
    bilinear sampling in both directions (as OSTrack's ``cv2.resize``; ``warpAffine`` has no area filter)."""
    s = window.scale
    shift = 0.5 * s - 0.5  # pixel centres: crop pixel j covers image [x0 + j/s, x0 + (j+1)/s)
    matrix = np.array([[s, 0.0, -window.x0 * s + shift], [0.0, s, -window.y0 * s + shift]], dtype=np.float64)
    crop = cv2.warpAffine(image, matrix, (window.out_size, window.out_size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return crop if crop.ndim == 3 else crop[:, :, None]
