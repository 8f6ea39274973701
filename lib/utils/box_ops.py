"""Box conversions and overlaps for torch tensors (..., 4).

Formats: ``xywh`` = top-left corner and size, ``cxcywh`` = centre and size, ``xyxy`` = corners.
"""
from __future__ import annotations

import torch


def box_cxcywh_to_xyxy(box: torch.Tensor) -> torch.Tensor:
    """(..., 4) ``cxcywh`` -> (..., 4) ``xyxy``, same units."""
    cx, cy, w, h = box.unbind(-1)
    return torch.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], dim=-1)


def box_xywh_to_xyxy(box: torch.Tensor) -> torch.Tensor:
    """(..., 4) ``xywh`` -> (..., 4) ``xyxy``, same units."""
    x, y, w, h = box.unbind(-1)
    return torch.stack([x, y, x + w, y + h], dim=-1)


def box_iou_pairwise(boxes1: torch.Tensor, boxes2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU and union of matching rows of two (N, 4) ``xyxy`` tensors."""
    area1 = (boxes1[:, 2] - boxes1[:, 0]).clamp(min=0) * (boxes1[:, 3] - boxes1[:, 1]).clamp(min=0)
    area2 = (boxes2[:, 2] - boxes2[:, 0]).clamp(min=0) * (boxes2[:, 3] - boxes2[:, 1]).clamp(min=0)
    lt = torch.max(boxes1[:, :2], boxes2[:, :2])
    rb = torch.min(boxes1[:, 2:], boxes2[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(dim=1)
    union = area1 + area2 - inter
    return inter / union.clamp(min=1e-7), union


def generalized_box_iou_pairwise(boxes1: torch.Tensor, boxes2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised IoU and IoU of matching rows of two (N, 4) ``xyxy`` tensors."""
    iou, union = box_iou_pairwise(boxes1, boxes2)
    lt = torch.min(boxes1[:, :2], boxes2[:, :2])
    rb = torch.max(boxes1[:, 2:], boxes2[:, 2:])
    area = (rb - lt).clamp(min=0).prod(dim=1)
    return iou - (area - union) / area.clamp(min=1e-7), iou


def giou_loss(pred_xyxy: torch.Tensor, target_xyxy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean ``1 - GIoU`` and mean IoU of matching rows (N, 4); both 0 for N = 0."""
    if pred_xyxy.shape[0] == 0:
        zero = pred_xyxy.sum() * 0.0
        return zero, zero.detach()
    giou, iou = generalized_box_iou_pairwise(pred_xyxy, target_xyxy)
    return (1.0 - giou).mean(), iou.detach().mean()
