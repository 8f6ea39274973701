"""Cosine (Hann) windows for score maps, as OSTrack's ``lib/test/utils/hann.py``.

The centred window of length ``n`` is ``0.5 * (1 - cos(2 pi k / (n + 1)))`` for ``k = 1..n``: strictly positive,
symmetric, and peaking in the middle (at 1 for odd ``n``). It damps the score map away from the previous position.
"""
from __future__ import annotations

import math

import torch


def hann1d(size: int) -> torch.Tensor:
    """(size,) float32 centred cosine window."""
    if size < 1:
        raise ValueError(f"window size must be positive, got {size}")
    k = torch.arange(1, size + 1, dtype=torch.float64)
    return (0.5 * (1.0 - torch.cos(2.0 * math.pi * k / (size + 1)))).float()


def hann2d(height: int, width: int) -> torch.Tensor:
    """(1, 1, height, width) float32 separable window, the outer product of two :func:`hann1d` windows."""
    return hann1d(height).view(1, 1, -1, 1) * hann1d(width).view(1, 1, 1, -1)
