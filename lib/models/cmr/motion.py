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

from lib.models.layers.head import conv_bn_relu

COUNTERFACTUAL_NORMS = ("factual", "separate")
MOTION_GRIDS = ("centred", "patch")


class DifferenceMap(nn.Module):
    """``D_t = mean_c |X_t - X_{t-1}|`` on de-normalised [0, 1] pixels.

    Args:
        std: the per-channel normalisation scale of the input images (``DATA.STD``); the mean cancels.
    """

    def __init__(self, std: Sequence[float]) -> None:
        super().__init__()
        self.register_buffer("std", torch.tensor(list(std), dtype=torch.float32).view(1, -1, 1, 1), persistent=False)

    def forward(self, current: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) normalised crops -> (B, 1, H, W) in [0, 1]."""
        return ((current - history) * self.std.to(current.dtype)).abs().mean(dim=1, keepdim=True)


def resize_to_grid(maps: torch.Tensor, size: tuple[int, int], grid: str = "centred") -> torch.Tensor:
    """Average (B, 1, H, W) maps onto the (Hs, Ws) score-map grid.

    Cell ``(i, j)`` of the score map stands for target centres near the crop point ``(j / Ws, i / Hs)`` (the
    Gaussian target ``G`` peaks at the rounded centre, a box is decoded at ``(col + dx) / Ws``), so with ``grid``
    ``centred`` each cell averages the window of ``k = H / Hs`` input pixels a side centred on that point (half a
    pixel off for an odd ``k``), and H must be a multiple of Hs; at the border the windows of the first row and
    column hold ``k / 2`` pixels and the last ``k / 2`` rows and columns fall in no cell (their centres round to
    the cell beyond the grid, as G's do). With ``patch`` (the behaviour before ``MODEL.CMR.MOTION_GRID`` existed)
    each cell averages its own pixels ``[i k, (i + 1) k)``, half a cell from the score map's points. Identity when
    the map already has the grid's size.
    """
    height, width = maps.shape[-2:]
    if (height, width) == tuple(size):
        return maps
    if grid == "patch":
        return F.interpolate(maps, size=size, mode="area")
    if grid != "centred":
        _check_choice("MOTION_GRID", grid, MOTION_GRIDS)
    if height % size[0] or width % size[1]:
        raise ValueError(f"MODEL.CMR.MOTION_GRID=centred: the motion map's {height}x{width} pixels are not a "
                         f"multiple of the {size[0]}x{size[1]} score grid")
    kernel = (height // size[0], width // size[1])
    pooled = F.avg_pool2d(maps, kernel, stride=kernel, padding=(kernel[0] // 2, kernel[1] // 2),
                          count_include_pad=False)
    return pooled[..., :size[0], :size[1]]


def _check_choice(key: str, value: str, choices: tuple[str, ...]) -> None:
    """ValueError naming ``MODEL.CMR.<key>`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"MODEL.CMR.{key} must be one of {', '.join(choices)}, got {value!r}")


class MotionEvidenceEncoder(nn.Module):
    """``Phi``: two 3x3 conv + BatchNorm + ReLU blocks, a 1x1 conv to one channel, a sigmoid, resized.

    Input ``D_t`` (B, 1, Hx, Wx) in [0, 1]; output ``M_t`` (B, 1, H, W) in [0, 1] on the score-map grid.

    Args:
        hidden: channels of the two 3x3 blocks (``MODEL.CMR.MOTION_HIDDEN``).
        input_stride: ``D_t`` is area-averaged by this factor before the convolutions
            (``MODEL.CMR.MOTION_INPUT_STRIDE``; 1 = the paper's full crop resolution). Larger strides cut the
            encoder's cost by the square of the stride, for CPU configurations.
        counterfactual_norm: how :meth:`forward_pair` normalises the counterfactual batch in training
            (``MODEL.CMR.COUNTERFACTUAL_NORM``): ``factual``, with the factual batch's BatchNorm statistics, which
            alone update the running statistics, so that ``M~_t`` is the function the tracker applies;
            ``separate``, two independent calls, each batch with its own statistics, both updating the running
            ones (the behaviour before this option existed, kept for the runs recorded with it).
        grid: how Phi's output is averaged onto the score-map grid (``MODEL.CMR.MOTION_GRID``, see
            :func:`resize_to_grid`).
    """

    def __init__(self, hidden: int = 16, input_stride: int = 1, counterfactual_norm: str = "factual",
                 grid: str = "centred") -> None:
        super().__init__()
        if input_stride < 1:
            raise ValueError(f"MODEL.CMR.MOTION_INPUT_STRIDE must be at least 1, got {input_stride}")
        _check_choice("COUNTERFACTUAL_NORM", counterfactual_norm, COUNTERFACTUAL_NORMS)
        _check_choice("MOTION_GRID", grid, MOTION_GRIDS)
        self.input_stride = input_stride
        self.counterfactual_norm = counterfactual_norm
        self.grid = grid
        self.block1 = conv_bn_relu(1, hidden, bias=False)
        self.block2 = conv_bn_relu(hidden, hidden, bias=False)
        self.predict = nn.Conv2d(hidden, 1, 1)
        self._folded: tuple[torch.Tensor, ...] = ()
        self._folded_key: tuple | None = None

    def forward(self, diff: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        """``D_t`` (B, 1, Hx, Wx) in [0, 1] -> ``M_t`` (B, 1, *grid) in [0, 1]; in eval mode the BatchNorms are
        folded into the convolutions (equal up to float rounding)."""
        diff = self._pool_input(diff)
        if self.training:
            features = self.block2(self.block1(diff))
            return resize_to_grid(torch.sigmoid(self.predict(features)), grid, self.grid)
        return resize_to_grid(torch.sigmoid(self._inference_features(diff)), grid, self.grid)

    def forward_pair(self, diff: torch.Tensor, diff_cf: torch.Tensor,
                     grid: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """(``M_t``, ``M~_t``) from ``D_t`` and the counterfactual ``D~_t``, both (B, 1, Hx, Wx) in [0, 1]; ``M_t``
        is exactly ``self(diff, grid)``. Outside training, or with ``counterfactual_norm`` ``separate``, these are
        two calls of :meth:`forward`; otherwise one pass over both batches whose BatchNorms take the statistics
        of the factual half (:func:`_factual_batch_norm`)."""
        if not self.training or self.counterfactual_norm == "separate":
            return self(diff, grid), self(diff_cf, grid)
        pair = self._pool_input(torch.cat([diff, diff_cf]))
        for conv, norm, act in (self.block1, self.block2):
            pair = act(_factual_batch_norm(norm, conv(pair), diff.shape[0]))
        maps = resize_to_grid(torch.sigmoid(self.predict(pair)), grid, self.grid)
        return maps[:diff.shape[0]], maps[diff.shape[0]:]

    def _pool_input(self, diff: torch.Tensor) -> torch.Tensor:
        """``D_t`` area-averaged by ``input_stride`` (unchanged at stride 1)."""
        return F.avg_pool2d(diff, self.input_stride) if self.input_stride > 1 else diff

    def _inference_features(self, diff: torch.Tensor) -> torch.Tensor:
        """The same function in eval mode, faster on a CPU: BatchNorm folded into the convolutions, the
        one-channel first convolution as a matrix product over 3 x 3 patches (oneDNN is slow for a single input
        channel), channels-last layout after it. Equal to the training path up to rounding."""
        batch, _, height, width = diff.shape
        patch_weight, bias1, weight2, bias2, weight3 = self._inference_weights()
        padded = F.pad(diff[:, 0], (1, 1, 1, 1))
        patches = torch.stack([padded[:, i:i + height, j:j + width] for i in range(3) for j in range(3)], dim=-1)
        x = torch.addmm(bias1, patches.view(-1, 9), patch_weight).relu_()
        x = x.view(batch, height, width, -1).permute(0, 3, 1, 2)
        x = F.conv2d(x, weight2, bias2, padding=1).relu_()
        return F.conv2d(x, weight3, self.predict.bias)

    def _inference_weights(self) -> tuple[torch.Tensor, ...]:
        """(first convolution as a (9, hidden) matrix, its bias, second convolution channels-last, its bias, the
        1x1 convolution channels-last), BatchNorm folded in.

        Without gradients (tracking) they are computed once and reused until a parameter or running statistic
        changes (new storage after ``.to()``, or an in-place update such as ``load_state_dict``, which bumps the
        tensor's version); with gradients enabled (so that they flow), or for parameters made under
        ``torch.inference_mode`` (which have no version counter), they are recomputed every call.
        """
        sources = [*self.block1[0].parameters(), *self.block1[1].parameters(), *self.block1[1].buffers(),
                   *self.block2[0].parameters(), *self.block2[1].parameters(), *self.block2[1].buffers(),
                   self.predict.weight]
        cacheable = not torch.is_grad_enabled() and not any(t.is_inference() for t in sources)
        key = tuple((t.data_ptr(), t._version, t.dtype, t.device) for t in sources) if cacheable else None
        if not cacheable or self._folded_key != key:
            weight1, bias1 = _fold_batch_norm(self.block1[0], self.block1[1])
            weight2, bias2 = _fold_batch_norm(self.block2[0], self.block2[1])
            folded = (weight1.view(weight1.shape[0], 9).t(), bias1,
                      weight2.contiguous(memory_format=torch.channels_last), bias2,
                      self.predict.weight.contiguous(memory_format=torch.channels_last))
            if not cacheable:
                return folded
            self._folded, self._folded_key = folded, key
        return self._folded


def _factual_batch_norm(norm: nn.BatchNorm2d, x: torch.Tensor, factual: int) -> torch.Tensor:
    """``norm`` in training mode on ``x`` (N, C, H, W) with the batch statistics of ``x[:factual]`` only: the first
    ``factual`` samples get exactly ``norm(x[:factual])`` (which updates the running statistics from them), the
    rest are normalised with the same mean and biased variance."""
    head = norm(x[:factual])
    mean = x[:factual].mean(dim=(0, 2, 3), keepdim=True)
    var = x[:factual].var(dim=(0, 2, 3), unbiased=False, keepdim=True)
    tail = (x[factual:] - mean) * torch.rsqrt(var + norm.eps) * norm.weight.view(1, -1, 1, 1) \
        + norm.bias.view(1, -1, 1, 1)
    return torch.cat([head, tail])


def _fold_batch_norm(conv: nn.Conv2d, norm: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weight and bias of the convolution equal to ``norm(conv(x))`` with the running statistics (eval mode)."""
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    bias = norm.bias - norm.running_mean * scale
    if conv.bias is not None:
        bias = bias + conv.bias * scale
    return conv.weight * scale.view(-1, 1, 1, 1), bias


class RawDifferenceMotion(nn.Module):
    """Motion-baseline ablation: ``M_t`` is ``D_t`` itself, resized to the grid and scaled to a peak of 1.

    Args:
        grid: how ``D_t`` is averaged onto the score-map grid (``MODEL.CMR.MOTION_GRID``, see
            :func:`resize_to_grid`).
    """

    def __init__(self, grid: str = "centred") -> None:
        super().__init__()
        _check_choice("MOTION_GRID", grid, MOTION_GRIDS)
        self.grid = grid

    def forward(self, diff: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        """``D_t`` (B, 1, Hx, Wx) -> (B, 1, *grid), each map divided by its maximum."""
        resized = resize_to_grid(diff, grid, self.grid)
        peak = resized.flatten(1).amax(dim=1).clamp(min=1e-6).view(-1, 1, 1, 1)
        return resized / peak

    def forward_pair(self, diff: torch.Tensor, diff_cf: torch.Tensor,
                     grid: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """(``M_t``, ``M~_t``): the map of each input."""
        return self(diff, grid), self(diff_cf, grid)
