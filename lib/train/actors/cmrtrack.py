"""The ``cmrtrack`` training actor: the baseline's losses plus the motion, counterfactual, reliability and fusion
terms of CMRTrack.

With the Gaussian target map ``G`` (B,1,H,W) and ``Gb = 1 - G``, the responses of a motion map ``M`` are the
weighted means ``s_f = sum(M G) / sum(G)`` and ``s_b = sum(M Gb) / sum(Gb)`` (the paper writes ``Avg(M * G)``; a
plain mean over all cells would keep ``s_f`` below the margin ``m = 0.12`` for small targets, so the weighted mean
is used). Terms (weights ``TRAIN.*_WEIGHT``; weight 0 removes a term):

    location  focal(S_t, G)                           all samples (zero map for negatives), TRAIN.FOCAL_WEIGHT
    giou, l1  box losses at the peak of S_final       positives
    fusion    focal(S_final, G)                       all samples
    motion    focal(M_t, G)                           positives
    cf        relu(m - s_f + s~_f)                    positives whose history box was erased
    cf_bg     relu(m - s_f + max(s_b, s~_b))          positives (s~_b left out where there is no counterfactual)
    rel       BCE(r_t, y_r), y_r = sigmoid((s_f - max(s~_f, s_b)) / tau), no gradient through y_r   positives
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lib.config.core import ConfigNode
from lib.models.cmr.counterfactual import TargetEraser
from lib.train.actors.ostrack import LossTerms, OSTrackActor
from lib.utils.focal_loss import focal_loss


def weighted_response(motion: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """(B,1,H,W) maps and weights -> (B,) ``sum(motion * weight) / sum(weight)``."""
    return (motion * weight).flatten(1).sum(dim=1) / weight.flatten(1).sum(dim=1).clamp(min=1e-6)


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` (B,) over ``mask`` (B,) bool; 0 with a gradient path when the mask is empty."""
    return values[mask].mean() if bool(mask.any()) else values.sum() * 0.0


class CMRTrackActor(OSTrackActor):
    """Batch keys used beyond the baseline's: ``history_images`` (B,3,Hx,Wx), ``history_anno`` (B,4) normalised
    ``xywh`` in the history crop and ``history_valid`` (B,) bool. The target-erased history is built here, in
    training mode only, when ``MODEL.CMR.COUNTERFACTUAL`` is set."""

    location_key = "score_map_app"

    def __init__(self, net: nn.Module, cfg: ConfigNode) -> None:
        super().__init__(net, cfg)
        cmr = cfg.MODEL.CMR
        self.eraser = (TargetEraser(cfg.DATA.MEAN, cfg.DATA.STD, cmr.ERASE_SCALE, cmr.ERASE_MODE)
                       if cmr.COUNTERFACTUAL else None)

    def forward_pass(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Network outputs on template, search and history crops (and the erased history when training)."""
        counterfactual = None
        if self.eraser is not None and self.net.training:
            counterfactual = self.eraser(data["history_images"], data["history_anno"], data["history_valid"])
        return self.net(data["template_images"], data["search_images"], data["history_images"], counterfactual)

    def loss_terms(self, out: dict[str, torch.Tensor], data: dict[str, torch.Tensor],
                   heatmap: torch.Tensor) -> tuple[LossTerms, dict[str, float]]:
        """The baseline's terms (focal on ``S_t``, boxes from ``S_final``) plus the plugin's."""
        terms, stats = super().loss_terms(out, data, heatmap)
        train = self.cfg.TRAIN
        positive = data["positive"].to(device=heatmap.device, dtype=torch.bool)
        motion_terms, motion_stats = self.motion_terms(out, data, heatmap, positive)
        terms["fusion"] = (train.FUSION_WEIGHT, focal_loss(out["score_map"], heatmap))
        terms["motion"] = (train.MOTION_WEIGHT, focal_loss(out["motion_map"], heatmap, mask=positive))
        terms.update(motion_terms)
        return terms, {**stats, **motion_stats}

    def motion_terms(self, out: dict[str, torch.Tensor], data: dict[str, torch.Tensor], heatmap: torch.Tensor,
                     positive: torch.Tensor) -> tuple[LossTerms, dict[str, float]]:
        """``cf``, ``cf_bg`` and ``rel`` terms and the mean responses, on positive samples."""
        cmr, train = self.cfg.MODEL.CMR, self.cfg.TRAIN
        background = 1.0 - heatmap
        s_f = weighted_response(out["motion_map"], heatmap)
        s_b = weighted_response(out["motion_map"], background)
        competitor_bg = s_b
        competitor_rel = s_b
        cf_samples = torch.zeros_like(positive)
        stats = {}
        if "motion_map_cf" in out:
            s_f_cf = weighted_response(out["motion_map_cf"], heatmap)
            s_b_cf = weighted_response(out["motion_map_cf"], background)
            cf_samples = positive & data["history_valid"].to(device=positive.device, dtype=torch.bool)
            competitor_bg = torch.where(cf_samples, torch.maximum(s_b, s_b_cf), s_b)
            competitor_rel = torch.where(cf_samples, torch.maximum(s_f_cf, s_b), s_b)
            l_cf = _masked_mean(F.relu(cmr.MARGIN - s_f + s_f_cf), cf_samples)
            stats["Resp/s_f_cf"] = float(_masked_mean(s_f_cf, cf_samples).detach())
        else:
            l_cf = s_f.sum() * 0.0
        l_cf_bg = _masked_mean(F.relu(cmr.MARGIN - s_f + competitor_bg), positive)
        target = torch.sigmoid((s_f - competitor_rel) / cmr.TAU).detach()
        reliability = out["reliability"][:, 0].clamp(1e-6, 1 - 1e-6)
        l_rel = _masked_mean(F.binary_cross_entropy(reliability, target, reduction="none"), positive)
        stats.update({"Resp/s_f": float(_masked_mean(s_f, positive).detach()),
                      "Resp/s_b": float(_masked_mean(s_b, positive).detach()),
                      "Reliability": float(out["reliability"].detach().mean())})
        terms = {"cf": (train.CF_WEIGHT, l_cf), "cf_bg": (train.CF_BG_WEIGHT, l_cf_bg),
                 "rel": (train.REL_WEIGHT, l_rel)}
        return terms, stats
