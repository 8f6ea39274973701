"""Counterfactual target-erased history ``X~_{t-1} = E(X_{t-1}, gamma * b_{t-1})`` (training only).

Boxes are (B, 4) ``xywh`` normalised by the crop size, in the history crop's coordinates. The erased region is the
box scaled by ``gamma`` about its centre; a pixel is erased when its centre ``(j + 0.5)`` lies inside it. Images are
(B, C, H, W) normalised with ``DATA.MEAN`` / ``DATA.STD``; fills are computed in that space, except ``zero``, which
is black in pixel space (normalised value ``-mean / std``).

Fills (``MODEL.CMR.ERASE_MODE``, the paper's erasing-strategy table):
    global_mean: the per-channel mean of the whole history crop (the paper's default)
    local_mean: the per-channel mean of the ring between the erased box and that box doubled (else global mean)
    zero: black pixels
    noise: Gaussian noise with the crop's per-channel mean and standard deviation
    blur: the crop blurred with a box filter about twice the erased box's larger side
"""
from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F

ERASE_MODES = ("global_mean", "local_mean", "zero", "noise", "blur")


def box_mask(boxes: torch.Tensor, scale: float, height: int, width: int) -> torch.Tensor:
    """(B, 4) normalised ``xywh`` -> (B, 1, H, W) bool mask of the box scaled by ``scale`` about its centre."""
    cx = (boxes[:, 0] + 0.5 * boxes[:, 2]) * width
    cy = (boxes[:, 1] + 0.5 * boxes[:, 3]) * height
    half_w = 0.5 * scale * boxes[:, 2] * width
    half_h = 0.5 * scale * boxes[:, 3] * height
    xs = torch.arange(width, device=boxes.device, dtype=boxes.dtype) + 0.5
    ys = torch.arange(height, device=boxes.device, dtype=boxes.dtype) + 0.5
    inside_x = (xs[None, :] >= (cx - half_w)[:, None]) & (xs[None, :] < (cx + half_w)[:, None])
    inside_y = (ys[None, :] >= (cy - half_h)[:, None]) & (ys[None, :] < (cy + half_h)[:, None])
    return (inside_y[:, :, None] & inside_x[:, None, :]).unsqueeze(1)


def _masked_channel_mean(images: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    weight = mask.to(images.dtype)
    return (images * weight).sum(dim=(2, 3), keepdim=True) / weight.sum(dim=(2, 3), keepdim=True).clamp(min=1.0)


def box_filter(images: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """Mean over the ``(2r + 1) x (2r + 1)`` window of each pixel, ``r = radii[b]`` per sample, clipped at the border.

    Equal to ``avg_pool2d(kernel 2r + 1, stride 1, padding r, count_include_pad=False)`` up to float rounding, at a
    cost independent of ``r`` (summed-area table instead of a sliding window).

    Args:
        images: (B, C, H, W).
        radii: (B,) integer radii >= 0.
    Returns:
        (B, C, H, W) filtered images.
    """
    height, width = images.shape[-2:]
    table = F.pad(images.double().cumsum(dim=2).cumsum(dim=3), (1, 0, 1, 0))
    radii = radii.to(images.device).long().view(-1, 1)

    def bounds(size: int) -> tuple[torch.Tensor, torch.Tensor]:
        pos = torch.arange(size, device=images.device).view(1, -1)
        return (pos - radii).clamp(0, size), (pos + radii + 1).clamp(0, size)

    y0, y1 = bounds(height)
    x0, x1 = bounds(width)
    channels = images.shape[1]

    def corner(ys: torch.Tensor, xs: torch.Tensor) -> torch.Tensor:
        rows = table.gather(2, ys[:, None, :, None].expand(-1, channels, -1, width + 1))
        return rows.gather(3, xs[:, None, None, :].expand(-1, channels, height, -1))

    sums = corner(y1, x1) - corner(y0, x1) - corner(y1, x0) + corner(y0, x0)
    counts = ((y1 - y0)[:, :, None] * (x1 - x0)[:, None, :]).unsqueeze(1)
    return (sums / counts).to(images.dtype)


def _blurred(images: torch.Tensor, boxes: torch.Tensor, scale: float) -> torch.Tensor:
    sides = (scale * boxes[:, 2:] * images.shape[-1]).amax(dim=1)
    return box_filter(images, torch.round(sides).clamp(min=1.0))


class TargetEraser:
    """Builds the target-erased history crops.

    Args:
        mean, std: ``DATA.MEAN`` and ``DATA.STD`` (used by the ``zero`` fill).
        scale: ``gamma`` (``MODEL.CMR.ERASE_SCALE``).
        mode: one of :data:`ERASE_MODES`.
    """

    def __init__(self, mean: Sequence[float], std: Sequence[float], scale: float = 1.0,
                 mode: str = "global_mean") -> None:
        if mode not in ERASE_MODES:
            raise ValueError(f"MODEL.CMR.ERASE_MODE must be one of {', '.join(ERASE_MODES)}, got {mode!r}")
        self.black = [-m / s for m, s in zip(mean, std)]
        self.scale = scale
        self.mode = mode

    def fill(self, images: torch.Tensor, boxes: torch.Tensor, mask: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """The (B, C, H, W) values that replace the erased pixels of ``images`` (B, C, H, W); ``boxes`` (B, 4)
        normalised ``xywh`` and ``mask`` (B, 1, H, W) bool are the erased boxes and their pixels."""
        whole = torch.ones_like(mask)
        if self.mode == "global_mean":
            return _masked_channel_mean(images, whole).expand_as(images)
        if self.mode == "local_mean":
            ring = box_mask(boxes, 2.0 * self.scale, *images.shape[-2:]) & ~mask
            has_ring = ring.flatten(1).any(dim=1).view(-1, 1, 1, 1)
            local = _masked_channel_mean(images, ring)
            return torch.where(has_ring, local, _masked_channel_mean(images, whole)).expand_as(images)
        if self.mode == "zero":
            black = torch.tensor(self.black, dtype=images.dtype, device=images.device)
            return black.view(1, -1, 1, 1).expand_as(images)
        if self.mode == "noise":
            mean = _masked_channel_mean(images, whole)
            std = images.std(dim=(2, 3), keepdim=True)
            noise = torch.randn(images.shape, generator=generator, dtype=images.dtype, device=images.device)
            return mean + std * noise
        return _blurred(images, boxes, self.scale)

    def __call__(self, images: torch.Tensor, boxes: torch.Tensor, valid: torch.Tensor,
                 generator: torch.Generator | None = None) -> torch.Tensor:
        """Erase the scaled boxes of the ``valid`` (B,) samples; other samples are returned unchanged.

        Args:
            images: (B, C, H, W) normalised history crops.
            boxes: (B, 4) normalised ``xywh`` in the history crop.
            valid: (B,) bool, the target is labelled in the history frame.
        """
        mask = box_mask(boxes, self.scale, *images.shape[-2:]) & valid.view(-1, 1, 1, 1)
        return torch.where(mask, self.fill(images, boxes, mask, generator), images)
