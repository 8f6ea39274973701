"""Gaussian centre heatmaps on the score-map grid, as CenterNet and OSTrack build their targets.

Boxes are normalised ``xywh`` in the search crop (top-left corner and size, as fractions of the crop side). On a
feature grid of ``size x size`` cells, the box centre is rounded to the nearest cell and a Gaussian with peak 1 is
drawn around it inside a square of half-width ``radius`` cells, where ``radius`` is CornerNet's Gaussian radius
for ``min_overlap`` 0.7 (the variant OSTrack uses) truncated to an integer, and ``sigma = (2 * radius + 1) / 6``.
"""
from __future__ import annotations

import torch

MIN_OVERLAP = 0.7


def gaussian_radius(wh: torch.Tensor, min_overlap: float = MIN_OVERLAP) -> torch.Tensor:
    """CornerNet's Gaussian radius (the unfixed variant OSTrack uses) of boxes of size ``wh`` (..., 2), in cells.

    Returns the smallest of the three quadratic roots, shape (...,), as a float tensor.
    """
    width, height = wh[..., 0], wh[..., 1]
    b1 = height + width
    c1 = width * height * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + torch.sqrt(b1 ** 2 - 4 * c1)) / 2
    b2 = 2 * (height + width)
    c2 = (1 - min_overlap) * width * height
    r2 = (b2 + torch.sqrt(b2 ** 2 - 16 * c2)) / 2
    a3 = 4 * min_overlap
    b3 = -2 * min_overlap * (height + width)
    c3 = (min_overlap - 1) * width * height
    r3 = (b3 + torch.sqrt(b3 ** 2 - 4 * a3 * c3)) / 2
    return torch.minimum(r1, torch.minimum(r2, r3))


def generate_heatmap(boxes: torch.Tensor, size: int, positive: torch.Tensor | None = None) -> torch.Tensor:
    """Gaussian target maps for a batch of boxes.

    Args:
        boxes: (B, 4) normalised ``xywh`` boxes in the search crop.
        size: side of the square feature grid (search size // backbone stride).
        positive: optional (B,) bool; samples where it is False get an all-zero map.

    Returns:
        (B, size, size) float32 maps on the device of ``boxes``, 1 at the rounded centre cell.
    """
    boxes = boxes.detach().to(torch.float64) * size
    wh = boxes[:, 2:]
    centers = torch.round(boxes[:, :2] + wh / 2)
    radius = gaussian_radius(wh).clamp(min=0).to(torch.int64).to(torch.float64)
    sigma = (2 * radius + 1) / 6
    grid = torch.arange(size, dtype=torch.float64, device=boxes.device)
    dx = grid[None, None, :] - centers[:, 0, None, None]
    dy = grid[None, :, None] - centers[:, 1, None, None]
    inside = (dx.abs() <= radius[:, None, None]) & (dy.abs() <= radius[:, None, None])
    gauss = torch.exp(-(dx ** 2 + dy ** 2) / (2 * sigma[:, None, None] ** 2))
    maps = torch.where(inside, gauss, torch.zeros_like(gauss))
    if positive is not None:
        maps = maps * positive.to(device=maps.device, dtype=maps.dtype)[:, None, None]
    return maps.to(torch.float32)
