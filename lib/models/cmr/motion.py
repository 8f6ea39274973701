"""Motion evidence: the temporal difference map ``D_t`` and the motion evidence encoder ``Phi``.

Value range: the network sees images normalised with ``DATA.MEAN`` / ``DATA.STD``; ``D_t`` is computed on the
de-normalised pixels in [0, 1] (pixel value / 255), identically in training and tracking, so
``D_t = mean_c |X_t - X_{t-1}|`` lies in [0, 1].
"""
from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn


class DifferenceMap(nn.Module):
    """``D_t = mean_c |X_t - X_{t-1}|`` on de-normalised [0, 1] pixels.

    Args:
        std: the per-channel normalisation scale of the input images (``DATA.STD``); the mean cancels.
    """

    def __init__(self, std: Sequence[float]) -> None:
        super().__init__()
        self.register_buffer("std", torch.tensor(list(std), dtype=torch.float32).view(1, -1, 1, 1), persistent=False)

    def forward(self, current: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) normalised crops -> (B, 1, H, W) in [0, 1].

        In eval mode the channel mean is one weighted sum (``einsum``), which is about twice as fast for the
        channels-last crops the test tracker makes; equal up to rounding.
        """
        if self.training:
            return ((current - history) * self.std.to(current.dtype)).abs().mean(dim=1, keepdim=True)
        weights = (self.std.flatten() / self.std.numel()).to(current.dtype)
        return torch.einsum("bchw,c->bhw", (current - history).abs_(), weights).unsqueeze(1)


def resize_to_grid(maps: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize (B, 1, H, W) maps to the score-map grid with area averaging (identity if already that size)."""
    if tuple(maps.shape[-2:]) == tuple(size):
        return maps
    return F.interpolate(maps, size=size, mode="area")


def _conv_bn_relu(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=False),
                         nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True))


class MotionEvidenceEncoder(nn.Module):
    """``Phi``: two 3x3 conv + BatchNorm + ReLU blocks, a 1x1 conv to one channel, a sigmoid, resized.

    Input ``D_t`` (B, 1, Hx, Wx) in [0, 1]; output ``M_t`` (B, 1, H, W) in [0, 1] on the score-map grid.

    Args:
        hidden: channels of the two 3x3 blocks (``MODEL.CMR.MOTION_HIDDEN``).
        input_stride: ``D_t`` is area-averaged by this factor before the convolutions
            (``MODEL.CMR.MOTION_INPUT_STRIDE``; 1 = the paper's full crop resolution). Larger strides cut the
            encoder's cost by the square of the stride, for CPU configurations.
    """

    def __init__(self, hidden: int = 16, input_stride: int = 1) -> None:
        super().__init__()
        if input_stride < 1:
            raise ValueError(f"MODEL.CMR.MOTION_INPUT_STRIDE must be at least 1, got {input_stride}")
        self.input_stride = input_stride
        self.block1 = _conv_bn_relu(1, hidden)
        self.block2 = _conv_bn_relu(hidden, hidden)
        self.predict = nn.Conv2d(hidden, 1, 1)

    def forward(self, diff: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        if self.input_stride > 1:
            diff = F.avg_pool2d(diff, self.input_stride)
        if self.training:
            features = self.block2(self.block1(diff))
            return resize_to_grid(torch.sigmoid(self.predict(features)), grid)
        return resize_to_grid(torch.sigmoid(self._inference_features(diff)), grid)

    def _inference_features(self, diff: torch.Tensor) -> torch.Tensor:
        """The same function in eval mode, faster on a CPU: BatchNorm folded into the convolutions, the
        one-channel first convolution as a matrix product over 3 x 3 patches (oneDNN is slow for a single input
        channel), channels-last layout after it. Equal to the training path up to rounding."""
        batch, _, height, width = diff.shape
        weight, bias = _fold_batch_norm(self.block1[0], self.block1[1])
        padded = F.pad(diff[:, 0], (1, 1, 1, 1))
        patches = torch.stack([padded[:, i:i + height, j:j + width] for i in range(3) for j in range(3)], dim=-1)
        x = torch.addmm(bias, patches.view(-1, 9), weight.view(weight.shape[0], 9).t()).relu_()
        x = x.view(batch, height, width, -1).permute(0, 3, 1, 2)
        weight, bias = _fold_batch_norm(self.block2[0], self.block2[1])
        x = F.conv2d(x, weight.contiguous(memory_format=torch.channels_last), bias, padding=1).relu_()
        return F.conv2d(x, self.predict.weight.contiguous(memory_format=torch.channels_last), self.predict.bias)


def _fold_batch_norm(conv: nn.Conv2d, norm: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weight and bias of the convolution equal to ``norm(conv(x))`` with the running statistics (eval mode)."""
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    bias = norm.bias - norm.running_mean * scale
    if conv.bias is not None:
        bias = bias + conv.bias * scale
    return conv.weight * scale.view(-1, 1, 1, 1), bias


class RawDifferenceMotion(nn.Module):
    """Motion-baseline ablation: ``M_t`` is ``D_t`` itself, resized to the grid and scaled to a peak of 1."""

    def forward(self, diff: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        resized = resize_to_grid(diff, grid)
        peak = resized.flatten(1).amax(dim=1).clamp(min=1e-6).view(-1, 1, 1, 1)
        return resized / peak
