"""Where the motion map ``M_t`` peaks relative to the Gaussian target ``G``: a check of the motion map's grid
convention (``MODEL.CMR.MOTION_GRID``, docs/cmr.md) on a trained network.

Measured on positive samples of a loader's batches (keys of :mod:`lib.train.data.processing`), network in eval
mode (BatchNorm running statistics, as in tracking).
"""
from __future__ import annotations

from typing import Iterable, Iterator

import torch
from torch import nn

from lib.train.actors.cmrtrack import weighted_response
from lib.utils.errors import DataError
from lib.utils.heatmap import generate_heatmap


def peak_cells(maps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 1, H, W) maps -> the (B,) row and (B,) column of each map's argmax cell."""
    index = maps.flatten(1).argmax(dim=1)
    return index // maps.shape[-1], index % maps.shape[-1]


def alignment_stats(motion: torch.Tensor, heatmap: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-sample statistics of (B, 1, H, W) motion maps against their (B, 1, H, W) targets (non-zero maps):
    ``at_target`` (M's peak cell is G's), ``within_one`` (at most one cell away on both axes), ``s_f`` and ``s_b``
    (the actor's weighted responses), each (B,)."""
    (rows_m, cols_m), (rows_g, cols_g) = peak_cells(motion), peak_cells(heatmap)
    rows, cols = (rows_m - rows_g).abs(), (cols_m - cols_g).abs()
    return {"at_target": ((rows == 0) & (cols == 0)).float(), "within_one": ((rows <= 1) & (cols <= 1)).float(),
            "s_f": weighted_response(motion, heatmap), "s_b": weighted_response(motion, 1.0 - heatmap)}


@torch.no_grad()
def positive_outputs(network: nn.Module, batches: Iterable[dict[str, torch.Tensor]]
                     ) -> Iterator[tuple[dict[str, torch.Tensor], torch.Tensor]]:
    """The network's outputs (eval mode) on the positive samples of ``batches`` whose target map is not empty (a
    centre that rounds to the cell beyond the grid has none), with their (N, 1, H, W) target maps ``G``."""
    network.eval()
    for data in batches:
        positive = data["positive"].to(torch.bool)
        if not bool(positive.any()):
            continue
        out = network(data["template_images"][positive], data["search_images"][positive],
                      data["history_images"][positive])
        heatmap = generate_heatmap(data["search_anno"][positive], out["motion_map"].shape[-1]).unsqueeze(1)
        kept = heatmap.flatten(1).amax(dim=1) > 0
        if bool(kept.any()):
            yield {key: value[kept] for key, value in out.items()}, heatmap[kept]


def concat_samples(per_batch: Iterable[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Per-sample statistics (dicts of (N,) tensors, one per batch) joined over the batches."""
    collected: dict[str, list[torch.Tensor]] = {}
    for stats in per_batch:
        for key, values in stats.items():
            collected.setdefault(key, []).append(values)
    if not collected:
        raise DataError("no positive sample with a target cell in the batches measured (more batches?)")
    return {key: torch.cat(values) for key, values in collected.items()}


Outputs = Iterable[tuple[dict[str, torch.Tensor], torch.Tensor]]


def alignment_summary(outputs: Outputs) -> dict[str, float]:
    """Means of :func:`alignment_stats` over the samples of ``outputs`` (as :func:`positive_outputs` yields them),
    plus ``samples``."""
    samples = concat_samples(alignment_stats(out["motion_map"].float(), heatmap) for out, heatmap in outputs)
    return {**{key: float(values.mean()) for key, values in samples.items()}, "samples": float(len(samples["s_f"]))}
