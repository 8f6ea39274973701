"""Procedural thermal textures (float32 grey levels) for the background of a sequence, built once per sequence.

The static texture covers the world area that the camera sees over the whole sequence: sky gradient with faint
structure, ground with texture, buildings/masts/towers with warm edges, dense cloud banks, and static warm
look-alikes. A companion *foreground* mask (1 in front of the target plane) is rasterised from the same shapes
that the label simulation uses. Drifting clouds come from small periodic tiles (see :func:`periodic_clouds`).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lib.synthetic.distractors import LookAlike
from lib.synthetic.scene import Ellipse, Ground, SceneLayout, Shape

CLOUD_FEATHER = 0.25  # soft border of a cloud bank, as a share of its radius (outside the labelled ellipse)


@dataclass(frozen=True)
class BackgroundTexture:
    """Static background.

    Attributes:
        intensity: (Ht, Wt) float32 grey levels.
        foreground: (Ht, Wt) float32 in [0, 1], 1 where the scene is in front of the target plane.
        origin: world ``(x, y)`` of texture pixel (0, 0).
    """

    intensity: np.ndarray
    foreground: np.ndarray
    origin: tuple[float, float]


def smooth_field(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """(H, W) float32 smooth noise, unit-ish amplitude, features about ``cell`` px (bicubic-upsampled randoms)."""
    small = rng.standard_normal((int(shape[0] / cell) + 3, int(shape[1] / cell) + 3)).astype(np.float32)
    big = cv2.resize(small, (int(small.shape[1] * cell), int(small.shape[0] * cell)), interpolation=cv2.INTER_CUBIC)
    return big[:shape[0], :shape[1]]


def periodic_clouds(rng: np.random.Generator, size: int, cover: float) -> np.ndarray:
    """(size, size) float32 periodic cloud field in [0, 1] (power-law spectrum noise, soft-thresholded)."""
    freq = np.fft.fftfreq(size)
    radius = np.hypot(freq[:, None], freq[None, :])
    radius[0, 0] = 1.0
    spectrum = np.fft.fft2(rng.standard_normal((size, size))) / radius ** 1.6
    field = np.real(np.fft.ifft2(spectrum))
    field = (field - field.mean()) / field.std()
    threshold = np.quantile(field, 1.0 - cover)
    return np.clip((field - threshold) / 1.2, 0.0, 1.0).astype(np.float32) ** 1.3


def _grid(origin: tuple[float, float], bounds: tuple[float, float, float, float],
          shape: tuple[int, int]) -> tuple[slice, slice, np.ndarray, np.ndarray] | None:
    """Texture slices covering ``bounds`` (world) and the world pixel-centre coordinates there."""
    low = np.clip(np.floor([bounds[0] - origin[0], bounds[1] - origin[1]]), 0, [shape[1], shape[0]])
    high = np.clip(np.ceil([bounds[2] - origin[0], bounds[3] - origin[1]]) + 1, 0, [shape[1], shape[0]])
    x0, y0, x1, y1 = int(low[0]), int(low[1]), int(high[0]), int(high[1])
    if x1 <= x0 or y1 <= y0:
        return None
    xs = origin[0] + np.arange(x0, x1) + 0.5
    ys = origin[1] + np.arange(y0, y1) + 0.5
    return slice(y0, y1), slice(x0, x1), xs[None, :], ys[:, None]


def _paint_shape(rng: np.random.Generator, shape: Shape, origin: tuple[float, float], image: np.ndarray,
                 mask: np.ndarray, sky_level: float) -> None:
    """Paint one foreground shape into ``image`` and ``mask`` (in place)."""
    if isinstance(shape, Ellipse):
        grow = 1.0 + CLOUD_FEATHER
        bounds = (shape.cx - shape.ax * grow, shape.cy - shape.ay * grow, shape.cx + shape.ax * grow,
                  shape.cy + shape.ay * grow)
    else:
        bounds = shape.bounds()
    grid = _grid(origin, bounds, image.shape)
    if grid is None:
        return
    rows, cols, xs, ys = grid
    region = image[rows, cols]
    if isinstance(shape, Ellipse):
        radius = np.sqrt(((xs - shape.cx) / shape.ax) ** 2 + ((ys - shape.cy) / shape.ay) ** 2)
        alpha = np.clip((1.0 + CLOUD_FEATHER - radius) / CLOUD_FEATHER, 0.0, 1.0).astype(np.float32)
        cloud = sky_level + rng.uniform(25.0, 60.0) + 6.0 * smooth_field(rng, region.shape, 12.0)
        image[rows, cols] = region * (1.0 - alpha) + cloud * alpha
        mask[rows, cols] = np.maximum(mask[rows, cols], alpha)
        return
    inside = np.broadcast_to(shape.contains(xs, ys), region.shape)
    if isinstance(shape, Ground):
        value = rng.uniform(105.0, 165.0) + 10.0 * smooth_field(rng, region.shape, 30.0) \
            + 4.0 * smooth_field(rng, region.shape, 4.0)
    else:
        value = np.full(region.shape, rng.uniform(85.0, 170.0), np.float32) + 3.0 * smooth_field(rng, region.shape, 6)
        edge = inside & ~cv2.erode(inside.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        value = value + 25.0 * edge
    image[rows, cols] = np.where(inside, value, region)
    mask[rows, cols] = np.maximum(mask[rows, cols], inside.astype(np.float32))


def _paint_blob(image: np.ndarray, origin: tuple[float, float], x: float, y: float, sigma: float,
                amount: float) -> None:
    """Add a separable Gaussian blob of peak ``amount`` at world ``(x, y)`` (in place)."""
    reach = 3.0 * sigma + 1.0
    grid = _grid(origin, (x - reach, y - reach, x + reach, y + reach), image.shape)
    if grid is None:
        return
    rows, cols, xs, ys = grid
    blob = np.exp(-0.5 * ((ys - y) / sigma) ** 2) * np.exp(-0.5 * ((xs - x) / sigma) ** 2)
    image[rows, cols] += (amount * blob).astype(np.float32)


def build_background(rng: np.random.Generator, layout: SceneLayout, ground: Ground | None,
                     lookalikes: list[LookAlike]) -> BackgroundTexture:
    """Static texture for ``layout`` (see module docstring); look-alikes are painted last, in front."""
    x0, y0, x1, y1 = layout.view
    origin = (float(np.floor(x0)) - 4.0, float(np.floor(y0)) - 4.0)
    shape = (int(np.ceil(y1 - origin[1])) + 5, int(np.ceil(x1 - origin[0])) + 5)
    ys = origin[1] + np.arange(shape[0], dtype=np.float32)[:, None]
    top, rise = rng.uniform(35.0, 70.0), rng.uniform(20.0, 60.0)
    horizon = ground.horizon if ground is not None else y1
    gradient = top + rise * np.clip((ys - y0) / max(horizon - y0, 1.0), 0.0, 1.0)
    intensity = (gradient + 3.0 * smooth_field(rng, shape, 40.0)).astype(np.float32)
    foreground = np.zeros(shape, np.float32)
    for item in layout.shapes:
        _paint_shape(rng, item, origin, intensity, foreground, top + rise)
    for item in lookalikes:
        _paint_blob(intensity, origin, item.x, item.y, max(item.size / 3.5, 0.7), item.contrast)
    return BackgroundTexture(intensity=intensity, foreground=foreground, origin=origin)
