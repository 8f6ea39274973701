"""Default configuration of the ``cmrtrack`` script: the baseline's defaults plus the CMR plugin's keys.

Everything outside ``MODEL.CMR``, the ``TRAIN.*_WEIGHT`` loss weights of the plugin, ``TEST.HISTORY_MODE``,
``TEST.WINDOW_ON`` and ``TEST.RELIABILITY`` is the ``ostrack`` default, so a cmrtrack experiment differs from its
ostrack twin only where it says so.
"""
from __future__ import annotations

from lib.config.core import ConfigNode
from lib.config.ostrack.config import default_config as ostrack_default_config


def default_config() -> ConfigNode:
    """Fresh defaults: ``ostrack``'s, extended with the CMR plugin's keys."""
    cfg = ostrack_default_config()
    cfg.MODEL.CMR = {
        "MOTION_SOURCE": "learned",  # learned: Phi(D_t); raw_difference: D_t itself, resized (no parameters)
        "MOTION_HIDDEN": 16,  # channels of the two 3x3 conv blocks of Phi (paper: 16)
        "MOTION_INPUT_STRIDE": 1,  # D_t area-averaged by this factor before Phi (1 = paper, full resolution)
        # M_t onto the score grid: centred (windows centred on the cells' points, as G) or patch (cells' own pixels)
        "MOTION_GRID": "centred",
        "TOKEN_MODULATION": True,  # E_X * (1 + ALPHA * M_hat) before the head
        "ALPHA": 0.5,
        "SCORE_FUSION": True,  # reliability-aware score fusion
        "BETA": 0.5,
        "RELIABILITY": "learned",  # learned: r_t = MLP([p_s, p_m, d_sm]); fixed: r_t = 1
        "RELIABILITY_HIDDEN": 16,
        "FUSION_HIDDEN": 16,  # channels of the fusion 3x3 conv
        "RESIDUAL_SCALE": 2.0,  # Delta_t = RESIDUAL_SCALE * tanh(conv(...)), in logit units
        "SOFTARGMAX_TEMPERATURE": 1.0,  # soft-argmax weights = softmax(logit(map) / T)
        "COUNTERFACTUAL": True,  # build the target-erased history in training
        # BatchNorm of Phi on the erased batch: factual (the factual batch's statistics) or separate (its own)
        "COUNTERFACTUAL_NORM": "factual",
        "ERASE_SCALE": 1.0,  # gamma: the erased box is the history box scaled by gamma about its centre
        "ERASE_MODE": "global_mean",  # global_mean, local_mean, zero, noise, blur
        "MARGIN": 0.12,  # m
        "TAU": 0.05,  # temperature of the soft reliability target y_r
    }
    cfg.TRAIN.MOTION_WEIGHT = 1.0  # L_motion = focal(M_t, G_t)
    cfg.TRAIN.CF_WEIGHT = 1.0  # L_cf
    cfg.TRAIN.CF_BG_WEIGHT = 1.0  # L_cf_bg
    cfg.TRAIN.REL_WEIGHT = 1.0  # L_rel
    cfg.TRAIN.FUSION_WEIGHT = 1.0  # L_fusion = focal(S_final, G_t)
    cfg.TEST.HISTORY_MODE = "aligned"  # aligned: previous frame cropped with the current window; stored: previous crop
    cfg.TEST.WINDOW_ON = "final"  # final: Hann window times S_final; appearance: times S_t, motion correction added
    cfg.TEST.RELIABILITY = "model"  # model: r_t as trained (MODEL.CMR.RELIABILITY); one: r_t = 1 when tracking
    return cfg
