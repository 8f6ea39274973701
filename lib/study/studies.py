"""The paper's tables as studies: which variants each trains, and the numbers the paper reports on Anti-UAV410.

A variant is a script, an experiment config and ``--cfg-options`` overrides; every variant of every study trains
with the same budget (see :mod:`lib.study.reproduce`). Paper numbers are ``(AUC, P, P_norm, SA)`` in percent.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

from lib.utils.errors import ConfigError


@dataclass(frozen=True)
class Variant:
    """One row of a study table."""

    name: str
    label: str
    script: str
    config: str
    cfg_options: tuple[str, ...] = field(default_factory=tuple)
    paper: tuple[float, float, float, float] | None = None


CMRTRACK_PAPER = (67.3, 89.9, 86.2, 68.5)
OSTRACK_PAPER = (53.7, 73.9, 70.9, 54.7)
BASELINE = Variant("ostrack", "OSTrack baseline", "ostrack", "vit_tiny_synth", paper=OSTRACK_PAPER)
# Every run with a counterfactual pass recorded before ``MODEL.CMR.COUNTERFACTUAL_NORM`` existed normalised the
# erased batch with its own BatchNorm statistics (docs/cmr.md); the variants of those runs say so explicitly, and
# the variants trained with the factual batch's statistics (the default since) carry ``_fbn`` in their name.
SEPARATE_NORM = "MODEL.CMR.COUNTERFACTUAL_NORM=separate"
FACTUAL_NORM = "MODEL.CMR.COUNTERFACTUAL_NORM=factual"
# Likewise every run of the ``cmrtrack`` script recorded before ``MODEL.CMR.MOTION_GRID`` existed averaged the
# motion map over each cell's own pixels, half a cell from the score map's points (lib/models/cmr/motion.py); the
# variants trained with the centred grid (the default since) carry ``_cg`` in their name.
PATCH_GRID = "MODEL.CMR.MOTION_GRID=patch"
CENTRED_GRID = "MODEL.CMR.MOTION_GRID=centred"
CMRTRACK = Variant("cmrtrack", "CMRTrack", "cmrtrack", "vit_tiny_synth", (SEPARATE_NORM, PATCH_GRID),
                   CMRTRACK_PAPER)
# Ablation configs that switch the target-erased history off: no counterfactual pass, nothing to normalise.
WITHOUT_COUNTERFACTUAL = ("no_counterfactual", "raw_difference", "supervised_motion")


def _ablation(name: str, label: str, paper: tuple[float, float, float, float]) -> Variant:
    options = (PATCH_GRID,) if name in WITHOUT_COUNTERFACTUAL else (SEPARATE_NORM, PATCH_GRID)
    return Variant(name, label, "cmrtrack", f"ablations/{name}", options, paper)


def _add_option(variant: Variant, new: str, suffix: str, label: str) -> Variant:
    """``variant`` with the option ``new`` appended, ``suffix`` added to its name and ``label`` to its label."""
    return replace(variant, name=f"{variant.name}{suffix}", label=f"{variant.label}{label}",
                   cfg_options=variant.cfg_options + (new,))


def _switch_option(variant: Variant, old: str, new: str, suffix: str, label: str) -> Variant:
    """``variant`` with its option ``old`` replaced by ``new`` (appended), as :func:`_add_option` names it."""
    if old not in variant.cfg_options:
        raise ConfigError(f"variant {variant.name}: has no option {old} to switch")
    dropped = replace(variant, cfg_options=tuple(option for option in variant.cfg_options if option != old))
    return _add_option(dropped, new, suffix, label)


def _factual_norm(variant: Variant) -> Variant:
    """``variant`` with the counterfactual pass normalised by the factual batch's BatchNorm statistics."""
    return _switch_option(variant, SEPARATE_NORM, FACTUAL_NORM, "_fbn", " (factual BN statistics)")


def _centred_grid(variant: Variant) -> Variant:
    """``variant`` with the motion map averaged onto the score grid in windows centred on the cells' points."""
    return _switch_option(variant, PATCH_GRID, CENTRED_GRID, "_cg", ", centred motion grid")


def _search_factor_6(variant: Variant) -> Variant:
    """``variant`` with the paper's Anti-UAV410 search factor (6.0 in training and tracking) instead of the tiny
    configs' 4.0; the crop stays 128 px, so the target covers fewer pixels and the window more context."""
    return replace(variant, name=f"{variant.name}_sf6", label=f"{variant.label}, search factor 6",
                   cfg_options=variant.cfg_options + ("DATA.SEARCH.FACTOR=6.0", "TEST.SEARCH_FACTOR=6.0"))


def _param(key: str, symbol: str, value: float, paper: tuple[float, float, float, float]) -> Variant:
    return Variant(f"{symbol}_{value:g}", f"{symbol} = {value:g}", "cmrtrack", "vit_tiny_synth",
                   (f"MODEL.CMR.{key}={value}", SEPARATE_NORM, PATCH_GRID), paper)


NO_COUNTERFACTUAL = _ablation("no_counterfactual", "w/o counterfactual learning", (63.0, 85.9, 82.0, 64.1))

SEARCH_FACTOR_6_ROWS = (_search_factor_6(BASELINE), _search_factor_6(NO_COUNTERFACTUAL), _search_factor_6(CMRTRACK))
CMRTRACK_FBN_SF6 = _search_factor_6(_factual_norm(CMRTRACK))
# Both fixes: the rows of the bar with the defaults of the code as it stands.
CENTRED_SF6_ROWS = (SEARCH_FACTOR_6_ROWS[0], _search_factor_6(_centred_grid(NO_COUNTERFACTUAL)),
                    _search_factor_6(_centred_grid(_factual_norm(CMRTRACK))))


def _sharp_softargmax(variant: Variant) -> Variant:
    """``variant`` with the soft-argmax temperature 0.1 behind the reliability input ``d_sm`` instead of 1."""
    return _add_option(variant, "MODEL.CMR.SOFTARGMAX_TEMPERATURE=0.1", "_t01", ", soft-argmax T 0.1")


# With the default soft-argmax temperature T = 1 the distance d_sm between the centres of S_t and M_t, one of the
# reliability MLP's three inputs, is uncorrelated with M_t's localisation error on val batches (the odds of the
# many background cells outweigh the peak's; ``tracking/motion_alignment.py --reliability``, docs/results.md); at
# T = 0.1 it goes with it. The rows test whether an informative d_sm changes what r_t does; `no_counterfactual`
# needs the same temperature as its partner, since its reliability MLP sees d_sm too.
SHARP_SF6_ROWS = (SEARCH_FACTOR_6_ROWS[0], _search_factor_6(_sharp_softargmax(_centred_grid(NO_COUNTERFACTUAL))),
                  _search_factor_6(_sharp_softargmax(_centred_grid(_factual_norm(CMRTRACK)))))


def _paper_loss(variant: Variant) -> Variant:
    """``variant`` trained with the paper's total loss as written: without OSTrack's focal loss on ``S_t``."""
    return _add_option(variant, "TRAIN.FOCAL_WEIGHT=0.0", "_nofocal", ", no focal loss on S_t")


# The paper's total loss names no focal loss on S_t alone (docs/cmr.md); the code keeps OSTrack's. These rows train
# the paper's sum as written, `no_counterfactual` too, so that the pair differs by the counterfactual terms only.
PAPER_LOSS_SF6_ROWS = (SEARCH_FACTOR_6_ROWS[0], _search_factor_6(_paper_loss(_centred_grid(NO_COUNTERFACTUAL))),
                       _search_factor_6(_paper_loss(_centred_grid(_factual_norm(CMRTRACK)))))

STUDIES: dict[str, tuple[Variant, ...]] = {
    "main": (BASELINE, CMRTRACK),
    "ablation": (
        BASELINE,
        NO_COUNTERFACTUAL,
        _ablation("no_token_modulation", "w/o token modulation", (62.8, 85.6, 81.7, 63.9)),
        _ablation("no_score_fusion", "w/o score fusion", (62.7, 85.9, 81.9, 63.7)),
        _ablation("no_reliability_supervision", "w/o reliability supervision", (60.3, 81.7, 78.4, 61.4)),
        CMRTRACK,
    ),
    "motion_baselines": (
        BASELINE,
        _ablation("raw_difference", "+ raw temporal difference", (56.4, 77.2, 74.0, 57.3)),
        _ablation("supervised_motion", "+ supervised motion map", (60.8, 82.9, 79.5, 61.9)),
        _ablation("fusion_without_reliability", "+ motion fusion w/o reliability", (62.7, 85.9, 81.9, 63.7)),
        CMRTRACK,
    ),
    "erasing": (
        _ablation("erase_zero", "zero fill", (65.8, 88.0, 84.6, 66.9)),
        _ablation("erase_noise", "random noise fill", (65.4, 87.5, 84.0, 66.5)),
        _ablation("erase_blur", "blur", (66.2, 88.5, 85.1, 67.4)),
        _ablation("erase_local_mean", "local mean fill", (66.7, 89.1, 85.6, 67.9)),
        replace(CMRTRACK, label="global mean fill (default)"),
    ),
    "params": (
        _param("ERASE_SCALE", "gamma", 0.8, (66.4, 88.8, 85.1, 67.5)),
        _param("ERASE_SCALE", "gamma", 1.2, (66.9, 89.3, 85.7, 68.1)),
        _param("ALPHA", "alpha", 0.3, (66.6, 89.0, 85.4, 67.7)),
        _param("ALPHA", "alpha", 0.7, (66.8, 89.2, 85.6, 68.0)),
        _param("BETA", "beta", 0.3, (66.7, 89.1, 85.5, 67.8)),
        _param("BETA", "beta", 0.7, (66.9, 89.4, 85.8, 68.1)),
        _param("MARGIN", "m", 0.08, (66.6, 89.0, 85.3, 67.6)),
        _param("MARGIN", "m", 0.16, (66.8, 89.3, 85.6, 68.0)),
        replace(CMRTRACK, label="default (gamma 1.0, alpha 0.5, beta 0.5, m 0.12)"),
    ),
    # Not a table of the paper: the rows that the bar of the study names, at the paper's search factor.
    "search_factor": (SEARCH_FACTOR_6_ROWS + (CMRTRACK_FBN_SF6,) + CENTRED_SF6_ROWS[1:]
                      + SHARP_SF6_ROWS[2:] + PAPER_LOSS_SF6_ROWS[2:] + SHARP_SF6_ROWS[1:2]
                      + PAPER_LOSS_SF6_ROWS[1:2]),
    # Not a table of the paper: tests the diagnosis in docs/results.md that CMRTrack loses abrupt jumps because
    # consecutive training frames almost never show the target and its previous position apart.
    "diagnosis": (
        BASELINE,
        Variant("history_gap_8", "CMRTrack, training history gap k in [1, 8]", "cmrtrack", "vit_tiny_synth",
                ("DATA.HISTORY.MAX_GAP=8", SEPARATE_NORM, PATCH_GRID)),
        CMRTRACK,
    ),
}


# The rows that the study's bar names (baseline, ``no_counterfactual``, full model), per search factor; checked by
# lib/study/bar.py.
BAR_ROWS: dict[str, tuple[Variant, Variant, Variant]] = {
    "search factor 4": (BASELINE, NO_COUNTERFACTUAL, CMRTRACK),
    "search factor 6": SEARCH_FACTOR_6_ROWS,
    "search factor 6, factual BN statistics": SEARCH_FACTOR_6_ROWS[:2] + (CMRTRACK_FBN_SF6,),
    "search factor 6, factual BN statistics, centred motion grid": CENTRED_SF6_ROWS,
    "search factor 6, factual BN statistics, centred motion grid, soft-argmax T 0.1": SHARP_SF6_ROWS,
    "search factor 6, factual BN statistics, centred motion grid, no focal loss on S_t": PAPER_LOSS_SF6_ROWS,
}


def get_study(name: str) -> tuple[Variant, ...]:
    """The variants of study ``name``; an unknown name raises ConfigError."""
    if name not in STUDIES:
        raise ConfigError(f"--study must be one of {', '.join(STUDIES)}, got {name!r}")
    return STUDIES[name]
