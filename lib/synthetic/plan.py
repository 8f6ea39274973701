"""The scenario of one synthetic sequence: length, size profile, motion levels, scene kind and event intents.

An *intent* (e.g. ``ov``) asks the simulation to stage an event (an exit from the frame); whether the sequence
finally carries the attribute is decided afterwards from the simulated labels (:mod:`lib.synthetic.attributes`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic.rng import Dim, stratified

IMAGE_WIDTH = 640
IMAGE_HEIGHT = 512
SCENE_KINDS = ("sky", "treeline", "buildings")

# Size groups: (cumulative share of sequences, class boundary in sqrt(area) px that the size path sweeps across,
# range of boundary / lowest size, range of highest size / boundary). Ratios stay below the SV threshold.
SIZE_GROUPS = ((0.25, 10.0, (1.2, 1.4), (1.2, 1.5)),
               (0.70, 20.0, (1.1, 1.2), (1.7, 1.95)),
               (1.0, 40.0, (1.15, 1.3), (1.3, 1.5)))
# Share of sequences with each intent (close to the Anti-UAV410 attribute shares they produce).
INTENT_SHARES = {"sv": 0.20, "tc": 0.62, "ov": 0.20, "oc": 0.10, "fm": 0.45, "dbc": 0.18}
# Piecewise-linear quantile functions (u -> value) for per-sequence levels.
TARGET_SPEED_QUANTILES = ((0.0, 0.3), (0.5, 1.5), (0.85, 4.0), (1.0, 7.0))  # px/frame, smooth target motion
JITTER_QUANTILES = ((0.0, 0.05), (0.5, 0.45), (0.85, 1.2), (1.0, 2.2))  # px, camera jitter std per axis


@dataclass(frozen=True)
class FrameRange:
    """Inclusive range of sequence lengths; ``lo == hi`` for a fixed length."""

    lo: int
    hi: int


@dataclass(frozen=True)
class SequencePlan:
    """Scenario of one sequence.

    Attributes:
        num_frames: sequence length.
        size_lo, size_hi: range of the target size sqrt(w*h) in px that the size path covers.
        size_trend: True for a monotone approach/recede (scale variation), else a periodic sweep.
        target_speed: typical smooth image speed of the target, px/frame.
        jitter: camera jitter standard deviation per axis, px.
        scene: one of :data:`SCENE_KINDS`.
        sv, tc, ov, oc, fm, dbc: event intents.
    """

    num_frames: int
    size_lo: float
    size_hi: float
    size_trend: bool
    target_speed: float
    jitter: float
    scene: str
    sv: bool
    tc: bool
    ov: bool
    oc: bool
    fm: bool
    dbc: bool


def quantile_lookup(table: tuple[tuple[float, float], ...], u: float) -> float:
    """Value of the piecewise-linear quantile function ``table`` at ``u`` in [0, 1]."""
    us, values = zip(*table)
    return float(np.interp(u, us, values))


def _size_range(u: float, sv: bool, rng: np.random.Generator) -> tuple[float, float]:
    """(lo, hi) of the size path: sweeps across the group's class boundary; wider (ratio > 2.8) for SV."""
    _, boundary, below, above = next(group for group in SIZE_GROUPS if u < group[0] or group is SIZE_GROUPS[-1])
    if sv:
        ratio = rng.uniform(2.8, 3.8)
        below = rng.uniform(0.3, 0.6)
        return boundary / ratio ** below, boundary * ratio ** (1.0 - below)
    return boundary / rng.uniform(*below), boundary * rng.uniform(*above)


def draw_plan(seed: int, split: str, index: int, frames: FrameRange, rng: np.random.Generator) -> SequencePlan:
    """Scenario of sequence ``index`` of ``split``; ``rng`` is the sequence's simulation stream."""
    num_frames = int(rng.integers(frames.lo, frames.hi + 1))
    intents = {name: stratified(seed, split, index, Dim[name.upper()]) < share
               for name, share in INTENT_SHARES.items()}
    lo, hi = _size_range(stratified(seed, split, index, Dim.SIZE), intents["sv"], rng)
    scene = SCENE_KINDS[int(stratified(seed, split, index, Dim.SCENE) * len(SCENE_KINDS))]
    return SequencePlan(
        num_frames=num_frames, size_lo=lo, size_hi=hi, size_trend=intents["sv"],
        target_speed=quantile_lookup(TARGET_SPEED_QUANTILES, stratified(seed, split, index, Dim.SPEED)),
        jitter=quantile_lookup(JITTER_QUANTILES, stratified(seed, split, index, Dim.JITTER)),
        scene=scene, **intents)
