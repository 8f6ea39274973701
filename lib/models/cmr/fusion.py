"""Reliability-aware score fusion of the appearance score map ``S_t`` and the motion map ``M_t``.

All maps are (B, 1, H, W) in [0, 1]. Soft-argmax centres are in normalised [0, 1] grid coordinates with cell ``j``
at ``(j + 0.5) / W``, half a cell from the point ``j / W`` that the score map's cell stands for (docs/cmr.md); the
fusion uses only the distance between two such centres, in which the offset cancels.
"""
from __future__ import annotations

import math

import torch
from torch import nn

EPS = 1e-4


def logit(p: torch.Tensor) -> torch.Tensor:
    """``log(p / (1 - p))`` with ``p`` clamped to ``[EPS, 1 - EPS]``."""
    return torch.logit(p, eps=EPS)


def soft_argmax(logits: torch.Tensor, temperature: float = 1.0) -> torch.Tensor:
    """(B, K, H, W) logits of K probability maps -> (B, K, 2) centres ``(x, y)`` in [0, 1], one per map, with
    weights ``softmax(logits / T)`` over each map's cells."""
    b, k, h, w = logits.shape
    weights = torch.softmax(logits.flatten(2) / temperature, dim=2).view(b, k, h, w)
    xs = torch.linspace(0.5 / w, 1.0 - 0.5 / w, w, device=logits.device, dtype=logits.dtype)
    ys = torch.linspace(0.5 / h, 1.0 - 0.5 / h, h, device=logits.device, dtype=logits.dtype)
    return torch.stack([weights.sum(dim=2) @ xs, weights.sum(dim=3) @ ys], dim=-1)


def centre_distance(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """(B, 2) and (B, 2) centres in normalised grid coordinates -> (B,) distances / sqrt(2), in [0, 1]."""
    return (first - second).norm(dim=1) / math.sqrt(2.0)


def reliability_features(maps: torch.Tensor, logits: torch.Tensor, temperature: float) -> torch.Tensor:
    """``[p_s, p_m, d_sm]`` (B, 3) from ``maps`` = ``[S_t, M_t]`` (B, 2, H, W) and their ``logit``: the peaks of both
    maps and the :func:`centre_distance` of their soft-argmax centres."""
    peaks = maps.flatten(2).amax(dim=2)
    centres = soft_argmax(logits, temperature)
    return torch.cat([peaks, centre_distance(centres[:, 0], centres[:, 1]).unsqueeze(1)], dim=1)


class ScoreFusion(nn.Module):
    """``S_final = S_t + beta * r_t * (S_m - S_t)`` with ``S_m = sigmoid(logit(S_t) + Delta_t)``.

    ``Delta_t = residual_scale * tanh(conv1x1(GELU(BN(conv3x3([S_t, M_t])))))``; ``r_t = MLP([p_s, p_m, d_sm])``
    ending in a sigmoid (``learned``) or 1 (``fixed``). The statistics fed to the MLP are detached, so ``r_t`` is
    trained by the fusion and reliability losses through the MLP only.

    Args:
        beta: fusion coefficient.
        hidden: channels of the 3x3 conv.
        residual_scale: bound of ``|Delta_t|`` in logit units.
        learned_reliability: ``False`` fixes ``r_t = 1``.
        reliability_hidden: width of the reliability MLP.
        temperature: soft-argmax temperature.
        ignore_reliability: use ``r_t = 1`` in the fusion although the MLP exists (a test-time rule,
            ``TEST.RELIABILITY: one``; the MLP's parameters stay, so a trained checkpoint loads unchanged, and the
            returned ``reliability`` is still the MLP's).
    """

    def __init__(self, beta: float, hidden: int = 16, residual_scale: float = 2.0, learned_reliability: bool = True,
                 reliability_hidden: int = 16, temperature: float = 1.0, ignore_reliability: bool = False) -> None:
        super().__init__()
        self.beta = beta
        self.ignore_reliability = ignore_reliability
        self.residual_scale = residual_scale
        self.temperature = temperature
        self.residual = nn.Sequential(nn.Conv2d(2, hidden, 3, padding=1, bias=False), nn.BatchNorm2d(hidden),
                                      nn.GELU(), nn.Conv2d(hidden, 1, 1))
        self.reliability = (nn.Sequential(nn.Linear(3, reliability_hidden), nn.ReLU(inplace=True),
                                          nn.Linear(reliability_hidden, 1), nn.Sigmoid())
                            if learned_reliability else None)

    def forward(self, score: torch.Tensor, motion: torch.Tensor) -> dict[str, torch.Tensor]:
        """``score`` S_t and ``motion`` M_t, both (B,1,H,W) in (0, 1) on the score grid -> ``score_map`` (S_final),
        ``score_map_motion`` (S_m), ``delta`` (B,1,H,W), ``reliability`` (B,1).

        Computes in the dtype of its own parameters, whatever the inputs' dtype: the test tracker keeps this module
        in float32 when the network runs in bf16 or fp16 (see :mod:`lib.test.tracker.cmrtrack`).
        """
        dtype = self.residual[0].weight.dtype
        maps = torch.cat([score.to(dtype), motion.to(dtype)], dim=1)
        score, logits = maps[:, :1], logit(maps)
        delta = self.residual_scale * torch.tanh(self.residual(maps))
        motion_score = torch.sigmoid(logits[:, :1] + delta)
        if self.reliability is None:
            reliability = score.new_ones(score.shape[0], 1)
        else:
            reliability = self.reliability(reliability_features(maps, logits, self.temperature).detach())
        weight = self.beta if self.ignore_reliability else self.beta * reliability.view(-1, 1, 1, 1)
        fused = torch.lerp(score, motion_score, weight)
        return {"score_map": fused, "score_map_motion": motion_score, "delta": delta, "reliability": reliability}
