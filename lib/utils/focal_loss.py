"""CenterNet's penalty-reduced focal loss on heatmaps, as OSTrack's ``FocalLoss`` (alpha 2, beta 4)."""
from __future__ import annotations

import torch

EPS = 1e-6


def focal_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None,
               alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """Focal loss between a predicted heatmap and a Gaussian target, summed and divided by the positive pixels.

    A pixel is positive where ``target == 1``. Positive pixels contribute ``(1 - p)^alpha log p``; the others
    ``(1 - y)^beta p^alpha log(1 - p)``. The sum is negated and divided by the number of positive pixels, or not
    divided when there is none (OSTrack's rule), so a batch of negatives still gets a finite loss.

    Args:
        pred: (B, ...) probabilities (e.g. (B, 1, H, W)); clamped to [1e-6, 1 - 1e-6], which leaves the model's
            own clamp range [1e-4, 1 - 1e-4] untouched.
        target: heatmap of the same shape, values in [0, 1].
        mask: optional (B,) bool selecting the samples that count; the others contribute nothing.
        alpha: focusing exponent.
        beta: exponent of the penalty reduction around the Gaussian peaks.

    Returns:
        A scalar tensor (0, with a gradient path, when the mask selects nothing).
    """
    pred = pred.clamp(EPS, 1 - EPS)
    positive = target.eq(1).to(pred.dtype)
    negative = 1 - positive
    pos_loss = torch.log(pred) * (1 - pred) ** alpha * positive
    neg_loss = torch.log(1 - pred) * pred ** alpha * (1 - target) ** beta * negative
    per_pixel = pos_loss + neg_loss
    if mask is not None:
        weights = mask.to(device=pred.device, dtype=pred.dtype).reshape(-1, *([1] * (pred.dim() - 1)))
        per_pixel = per_pixel * weights
        positive = positive * weights
    num_positive = positive.sum()
    total = -per_pixel.sum()
    return total / num_positive if num_positive > 0 else total
