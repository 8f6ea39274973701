"""What the reliability score ``r_t`` of a trained CMRTrack network responds to, on val batches.

``r_t = MLP([p_s, p_m, d_sm])`` (docs/cmr.md) can only tell a reliable motion map from an unreliable one as far as
its three inputs do. This measures, on the positive samples of :func:`lib.test.analysis.alignment.positive_outputs`
(network in eval mode), how much ``r_t`` and the soft-argmax distance ``d_sm`` vary, and how they go with the
motion map's localisation error: the distance from ``M_t``'s peak cell to ``G``'s peak cell. All distances are in
normalised crop coordinates divided by sqrt(2), as ``d_sm`` is.
"""
from __future__ import annotations

import math
from typing import Iterable

import torch
from torch import nn

from lib.models.cmr.fusion import logit, reliability_features
from lib.test.analysis.alignment import concat_samples, positive_outputs
from lib.utils.errors import ConfigError, DataError


def peak_centres(maps: torch.Tensor) -> torch.Tensor:
    """(N, K, H, W) maps -> (N, K, 2) centres ``(x, y)`` of each map's argmax cell, cell ``j`` at ``(j + 0.5) / W``
    (the convention of :func:`lib.models.cmr.fusion.soft_argmax`)."""
    height, width = maps.shape[-2:]
    index = maps.flatten(2).argmax(dim=2)
    return torch.stack([(index % width + 0.5) / width, (index // width + 0.5) / height], dim=-1)


def reliability_samples(out: dict[str, torch.Tensor], heatmap: torch.Tensor, temperature: float
                        ) -> dict[str, torch.Tensor]:
    """Per-sample (N,) values from network outputs and their (N, 1, H, W) target maps: ``r`` (r_t), ``d_sm`` (at
    the fusion's soft-argmax ``temperature``), ``d_peak`` (the same distance between the argmax cells of ``S_t``
    and ``M_t``) and ``motion_error`` (``M_t``'s argmax cell to ``G``'s)."""
    maps = torch.cat([out["score_map_app"], out["motion_map"]], dim=1).float()
    centres = peak_centres(torch.cat([maps, heatmap], dim=1))
    return {"r": out["reliability"][:, 0].float(),
            "d_sm": reliability_features(maps, logit(maps), temperature)[:, 2],
            "d_peak": (centres[:, 0] - centres[:, 1]).norm(dim=1) / math.sqrt(2.0),
            "motion_error": (centres[:, 1] - centres[:, 2]).norm(dim=1) / math.sqrt(2.0)}


def correlation(first: torch.Tensor, second: torch.Tensor) -> float:
    """Pearson correlation of two (N,) tensors; NaN where either is constant."""
    return float(torch.corrcoef(torch.stack([first.double(), second.double()]))[0, 1])


def summarise(samples: dict[str, torch.Tensor]) -> dict[str, float]:
    """Spread of ``r`` and ``d_sm`` and their correlations with ``motion_error`` (and ``d_peak``'s)."""
    error = samples["motion_error"]
    return {"r_mean": float(samples["r"].mean()), "r_std": float(samples["r"].std()),
            "d_sm_mean": float(samples["d_sm"].mean()), "d_sm_std": float(samples["d_sm"].std()),
            "corr_r_error": correlation(samples["r"], error), "corr_d_sm_error": correlation(samples["d_sm"], error),
            "corr_d_peak_error": correlation(samples["d_peak"], error), "samples": float(len(error))}


def measure_reliability(network: nn.Module, batches: Iterable[dict[str, torch.Tensor]]) -> dict[str, float]:
    """:func:`summarise` over the samples of ``batches`` (needs a network with a learned reliability MLP)."""
    fusion = getattr(network, "score_fusion", None)
    if fusion is None or fusion.reliability is None:
        raise ConfigError("the network has no learned reliability (MODEL.CMR.RELIABILITY: learned, with fusion)")
    samples = concat_samples(reliability_samples(out, heatmap, fusion.temperature)
                             for out, heatmap in positive_outputs(network, batches))
    if len(samples["r"]) < 2:
        raise DataError("only one positive sample with a target cell in the batches measured (more batches?)")
    return summarise(samples)
