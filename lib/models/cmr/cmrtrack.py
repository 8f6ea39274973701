"""CMRTrack: the OSTrack one-stream tracker with motion evidence, token modulation and score fusion.

Inputs are (B, 3, H, W) crops normalised with ``DATA.MEAN`` / ``DATA.STD``: the template ``Z``, the current search
region ``X_t`` and the history ``X_{t-1}``, cropped with the same window as ``X_t``. Maps are (B, 1, Hs, Ws) on the
score-map grid (``SEARCH.SIZE / STRIDE`` cells a side).
"""
from __future__ import annotations

import torch
from torch import nn

from lib.config.core import ConfigNode
from lib.utils.errors import ConfigError
from lib.models.cmr.fusion import ScoreFusion
from lib.models.cmr.motion import (COUNTERFACTUAL_NORMS, MOTION_GRIDS, DifferenceMap, MotionEvidenceEncoder,
                                   RawDifferenceMotion)
from lib.models.layers.head import CenterPredictor
from lib.models.ostrack import build_ostrack
from lib.models.ostrack.ostrack import OSTrack
from lib.models.ostrack.vit import VisionTransformer

MOTION_SOURCES = ("learned", "raw_difference")
RELIABILITY_MODES = ("learned", "fixed")
TEST_RELIABILITY_MODES = ("model", "one")


class CMRTrack(OSTrack):
    """The baseline's ``backbone`` and ``box_head`` (same parameter names, so OSTrack weights load) plus
    ``motion_encoder`` (Phi, or the parameter-free raw difference) and ``score_fusion`` (or None).

    Args:
        backbone, box_head: the baseline's modules, reused as they are.
        difference: computes ``D_t`` from the search and history crops.
        motion_encoder: ``D_t`` (B,1,Hx,Wx) and a grid size -> ``M_t`` (B,1,Hs,Ws) in [0, 1].
        score_fusion: reliability-aware fusion, or None to use ``S_t`` as the final map.
        alpha: token modulation strength; ``token_modulation`` False disables the modulation.
    """

    def __init__(self, backbone: VisionTransformer, box_head: CenterPredictor, difference: DifferenceMap,
                 motion_encoder: nn.Module, score_fusion: ScoreFusion | None, alpha: float,
                 token_modulation: bool) -> None:
        super().__init__(backbone, box_head)
        self.difference = difference
        self.motion_encoder = motion_encoder
        self.score_fusion = score_fusion
        self.alpha = alpha if token_modulation else 0.0

    def motion(self, diff: torch.Tensor) -> torch.Tensor:
        """``M_t`` (B,1,Hs,Ws) on the score-map grid from the difference map ``D_t`` (B,1,Hx,Wx)."""
        return self.motion_encoder(diff, (self.feat_sz_s, self.feat_sz_s))

    def motion_pair(self, diff: torch.Tensor, diff_cf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(``M_t``, ``M~_t``) from ``D_t`` and the counterfactual ``D~_t`` (B,1,Hx,Wx), in one call of the
        encoder so that it can normalise both batches alike (``MODEL.CMR.COUNTERFACTUAL_NORM``)."""
        return self.motion_encoder.forward_pair(diff, diff_cf, (self.feat_sz_s, self.feat_sz_s))

    def profile_inputs(self, template: torch.Tensor, search: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Inputs of one tracking step for ``tracking/profile_model.py``: a history crop beside the search crop."""
        return template, search, search.roll(shifts=1, dims=-1)

    def forward(self, template: torch.Tensor, search: torch.Tensor, history: torch.Tensor | None = None,
                history_counterfactual: torch.Tensor | None = None,
                diff: torch.Tensor | None = None, motion: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Everything :class:`OSTrack` returns, with ``score_map`` the final map ``S_final``, plus
        ``score_map_app`` (S_t), ``motion_map`` (M_t), ``diff_map`` (D_t), ``reliability`` (B, 1) and, only when
        ``history_counterfactual`` (the target-erased history, training) is given, ``motion_map_cf`` (M~_t).
        ``pred_boxes`` is decoded at the peak of ``S_final``.

        The motion input is either ``history`` (training) or ``diff``, a ``D_t`` (B, 1, Hx, Wx) in [0, 1] that the
        caller computed the same way from the same crops (the test tracker does, from its uint8 crops); exactly
        one of the two is given. ``motion`` (B, 1, Hs, Ws) in [0, 1], given only by a diagnosis
        (lib/test/analysis/oracle.py), replaces ``M_t`` downstream of the encoder (token modulation, fusion and
        the returned ``motion_map``); it cannot be combined with ``history_counterfactual``.
        """
        if (history is None) == (diff is None):
            raise ValueError("CMRTrack.forward: give exactly one of history and diff")
        if motion is not None and history_counterfactual is not None:
            raise ValueError("CMRTrack.forward: a given motion map has no counterfactual partner")
        grid = (search.shape[0], 1, self.feat_sz_s, self.feat_sz_s)
        if motion is not None and tuple(motion.shape) != grid:
            raise ValueError(f"CMRTrack.forward: a given motion map must be {grid}, got {tuple(motion.shape)}")
        feat = self.forward_backbone(template, search)
        if diff is None:
            diff = self.difference(search, history)
        if history_counterfactual is None:
            motion, motion_cf = (self.motion(diff) if motion is None else motion), None
        else:
            motion, motion_cf = self.motion_pair(diff, self.difference(search, history_counterfactual))
        feat_map = self.search_feature_map(feat)
        if self.alpha != 0.0:
            feat_map = feat_map * (1.0 + self.alpha * motion.to(feat_map.dtype))
        out = self.forward_head(feat_map)
        score_app = out["score_map"]
        if self.score_fusion is None:
            out["reliability"] = score_app.new_ones(score_app.shape[0], 1)
        else:
            fused = self.score_fusion(score_app, motion)
            out["score_map"] = fused["score_map"]
            out["reliability"] = fused["reliability"]
            out["pred_boxes"] = self.box_head.cal_bbox(out["score_map"], out["size_map"],
                                                       out["offset_map"]).view(-1, 1, 4)
        out.update(score_map_app=score_app, motion_map=motion, diff_map=diff, backbone_feat=feat)
        if motion_cf is not None:
            out["motion_map_cf"] = motion_cf
        return out


def _check_motion_grid(cfg: ConfigNode, grid: str, source: str) -> None:
    """ConfigError unless the motion map's pixels fall into the score grid's cells ``k`` by ``k``, with ``k >= 2``
    for ``centred`` (a window of one pixel cannot be centred on a cell's point)."""
    if grid != "centred":
        return
    stride = int(cfg.MODEL.BACKBONE.STRIDE)
    input_stride = int(cfg.MODEL.CMR.MOTION_INPUT_STRIDE) if source == "learned" else 1
    if stride % input_stride or stride // input_stride < 2:
        raise ConfigError(f"MODEL.CMR.MOTION_GRID=centred needs MODEL.CMR.MOTION_INPUT_STRIDE ({input_stride}) to "
                          f"divide MODEL.BACKBONE.STRIDE ({stride}) at least twice over; use a smaller input stride "
                          f"or MOTION_GRID=patch")


def build_cmrtrack(cfg: ConfigNode, training: bool = True) -> CMRTrack:
    """Build CMRTrack from ``cfg``: the baseline built by :func:`build_ostrack` (pretrained weights included),
    then the plugin's modules, randomly initialised. For tracking (``training`` False), ``TEST.RELIABILITY: one``
    builds the fusion with ``r_t = 1`` in place of the reliability MLP's output."""
    cmr = cfg.MODEL.CMR
    source = cfg.choice("MODEL.CMR.MOTION_SOURCE", MOTION_SOURCES)
    reliability = cfg.choice("MODEL.CMR.RELIABILITY", RELIABILITY_MODES)
    grid = cfg.choice("MODEL.CMR.MOTION_GRID", MOTION_GRIDS)
    _check_motion_grid(cfg, grid, source)
    ignore_reliability = not training and cfg.choice("TEST.RELIABILITY", TEST_RELIABILITY_MODES) == "one"
    base = build_ostrack(cfg, training)
    motion_encoder = (MotionEvidenceEncoder(cmr.MOTION_HIDDEN, cmr.MOTION_INPUT_STRIDE,
                                            cfg.choice("MODEL.CMR.COUNTERFACTUAL_NORM", COUNTERFACTUAL_NORMS), grid)
                      if source == "learned" else RawDifferenceMotion(grid))
    fusion = (ScoreFusion(beta=cmr.BETA, hidden=cmr.FUSION_HIDDEN, residual_scale=cmr.RESIDUAL_SCALE,
                          learned_reliability=reliability == "learned", reliability_hidden=cmr.RELIABILITY_HIDDEN,
                          temperature=cmr.SOFTARGMAX_TEMPERATURE, ignore_reliability=ignore_reliability)
              if cmr.SCORE_FUSION else None)
    return CMRTrack(base.backbone, base.box_head, DifferenceMap(cfg.DATA.STD), motion_encoder, fusion,
                    alpha=cmr.ALPHA, token_modulation=cmr.TOKEN_MODULATION)
