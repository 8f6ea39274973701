"""Where the motion map ``M_t`` peaks relative to the Gaussian target ``G``: a check of the motion map's grid
convention (``MODEL.CMR.MOTION_GRID``, docs/cmr.md) on a trained network.

Measured on positive samples of a loader's batches (keys of :mod:`lib.train.data.processing`), network in eval
mode (BatchNorm running statistics, as in tracking).
"""
from __future__ import annotations

from typing import Iterable

import torch
from torch import nn

from lib.train.actors.cmrtrack import weighted_response
from lib.utils.errors import DataError
from lib.utils.heatmap import generate_heatmap

STATS = ("at_target", "within_one", "s_f", "s_b")


def alignment_stats(motion: torch.Tensor, heatmap: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-sample statistics of (B, 1, H, W) motion maps against their (B, 1, H, W) targets (non-zero maps):
    ``at_target`` (M's peak cell is G's), ``within_one`` (at most one cell away on both axes), ``s_f`` and ``s_b``
    (the actor's weighted responses), each (B,)."""
    width = motion.shape[-1]
    peak_m = motion.flatten(1).argmax(dim=1)
    peak_g = heatmap.flatten(1).argmax(dim=1)
    rows = (peak_m // width - peak_g // width).abs()
    cols = (peak_m % width - peak_g % width).abs()
    return {"at_target": (peak_m == peak_g).float(), "within_one": ((rows <= 1) & (cols <= 1)).float(),
            "s_f": weighted_response(motion, heatmap), "s_b": weighted_response(motion, 1.0 - heatmap)}


@torch.no_grad()
def measure_alignment(network: nn.Module, batches: Iterable[dict[str, torch.Tensor]]) -> dict[str, float]:
    """Means of :func:`alignment_stats` over the positive samples of ``batches`` whose target map is not empty
    (a centre that rounds to the cell beyond the grid has none), plus ``samples`` (their number)."""
    network.eval()
    collected: dict[str, list[torch.Tensor]] = {key: [] for key in STATS}
    for data in batches:
        positive = data["positive"].to(torch.bool)
        if not bool(positive.any()):
            continue
        out = network(data["template_images"][positive], data["search_images"][positive],
                      data["history_images"][positive])
        motion = out["motion_map"].float()
        heatmap = generate_heatmap(data["search_anno"][positive], motion.shape[-1]).unsqueeze(1)
        kept = heatmap.flatten(1).amax(dim=1) > 0
        if not bool(kept.any()):
            continue
        for key, values in alignment_stats(motion[kept], heatmap[kept]).items():
            collected[key].append(values)
    if not collected["s_f"]:
        raise DataError("no positive sample with a target cell in the batches measured (more batches?)")
    result = {key: float(torch.cat(values).mean()) for key, values in collected.items()}
    result["samples"] = float(sum(len(values) for values in collected["s_f"]))
    return result
