"""What the reliability score ``r_t`` of a trained CMRTrack network and its inputs respond to, on val batches.

``r_t = MLP([p_s, p_m, d_sm])`` (docs/cmr.md) can only tell a reliable motion map from an unreliable one as far as
its three inputs do. This measures, on the positive samples of :func:`lib.test.analysis.alignment.positive_outputs`
(network in eval mode), how much ``r_t`` and ``d_sm`` vary and how ``r_t`` and each input go with the motion map's
localisation error, the distance from ``M_t``'s peak cell to ``G``'s peak cell. Distances are
:func:`lib.models.cmr.fusion.centre_distance` values (normalised crop coordinates / sqrt(2)), as ``d_sm`` is.
"""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from lib.models.cmr.fusion import centre_distance, logit, reliability_features
from lib.test.analysis.alignment import Outputs, concat_samples, peak_cells
from lib.utils.errors import ConfigError, DataError


def peak_centres(maps: torch.Tensor) -> torch.Tensor:
    """(N, 1, H, W) maps -> (N, 2) centres ``(x, y)`` of each map's argmax cell, cell ``j`` at ``(j + 0.5) / W``
    (the convention of :func:`lib.models.cmr.fusion.soft_argmax`)."""
    rows, cols = peak_cells(maps)
    height, width = maps.shape[-2:]
    return torch.stack([(cols + 0.5) / width, (rows + 0.5) / height], dim=-1)


def reliability_samples(out: dict[str, torch.Tensor], heatmap: torch.Tensor, temperature: float,
                        other_temperatures: Sequence[float] = ()) -> dict[str, torch.Tensor]:
    """Per-sample (N,) values from network outputs and their (N, 1, H, W) target maps: ``r`` (r_t), ``p_s``,
    ``p_m`` and ``d_sm`` (r_t's inputs, ``d_sm`` at the fusion's soft-argmax ``temperature``), ``d_sm_T<t>`` for each
    of ``other_temperatures`` (the maps' distance only: r_t was computed at ``temperature``), ``d_peak`` (the
    distance between the argmax cells of ``S_t`` and ``M_t``) and ``motion_error`` (``M_t``'s argmax cell to
    ``G``'s)."""
    maps = torch.cat([out["score_map_app"], out["motion_map"]], dim=1).float()
    logits = logit(maps)
    features = reliability_features(maps, logits, temperature)
    score, motion, target = (peak_centres(m) for m in (maps[:, :1], maps[:, 1:], heatmap))
    samples = {"r": out["reliability"][:, 0].float(), "p_s": features[:, 0], "p_m": features[:, 1],
               "d_sm": features[:, 2]}
    for other in other_temperatures:
        samples[f"d_sm_T{other:g}"] = reliability_features(maps, logits, other)[:, 2]
    return {**samples, "d_peak": centre_distance(score, motion), "motion_error": centre_distance(motion, target)}


def correlation(first: torch.Tensor, second: torch.Tensor) -> float:
    """Pearson correlation of two (N,) tensors; NaN where either is constant."""
    return float(torch.corrcoef(torch.stack([first.double(), second.double()]))[0, 1])


def summarise(samples: dict[str, torch.Tensor]) -> dict[str, float]:
    """Mean and spread of ``r`` and ``d_sm``, the mean ``motion_error``, and the correlation of ``motion_error``
    with every other per-sample value (``corr_<key>_error``)."""
    error = samples["motion_error"]
    summary = {"r_mean": float(samples["r"].mean()), "r_std": float(samples["r"].std()),
               "d_sm_mean": float(samples["d_sm"].mean()), "d_sm_std": float(samples["d_sm"].std()),
               "motion_error_mean": float(error.mean())}
    summary.update({f"corr_{key}_error": correlation(values, error)
                    for key, values in samples.items() if key != "motion_error"})
    return {**summary, "samples": float(len(error))}


def reliability_temperature(network: nn.Module) -> float:
    """The soft-argmax temperature of ``network``'s fusion; ConfigError when it has no learned reliability MLP."""
    fusion = getattr(network, "score_fusion", None)
    if fusion is None or fusion.reliability is None:
        raise ConfigError("the network has no learned reliability (MODEL.CMR.RELIABILITY: learned, with fusion)")
    return fusion.temperature


def reliability_summary(outputs: Outputs, temperature: float, other_temperatures: Sequence[float] = ()
                        ) -> dict[str, float]:
    """:func:`summarise` over the samples of ``outputs`` (as :func:`positive_outputs` yields them)."""
    samples = concat_samples(reliability_samples(out, heatmap, temperature, other_temperatures)
                             for out, heatmap in outputs)
    if len(samples["r"]) < 2:
        raise DataError("only one positive sample with a target cell in the batches measured (more batches?)")
    return summarise(samples)
