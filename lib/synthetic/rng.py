"""Random streams of one synthetic sequence, derived only from ``(seed, split, index)``.

Two independent streams per sequence: ``SIM_STREAM`` drives the label simulation (trajectories, events, scene
geometry) and ``RENDER_STREAM`` the pixels (textures, noise). Labels therefore never depend on whether pixels are
rendered, and any sequence can be regenerated alone (resume gives identical bytes).

Scenario choices that the calibration depends on (size group, event intents, speed and jitter levels) use
*stratified* draws: a Weyl sequence ``u_i = (o_k + i * alpha_k) mod 1`` over the sequence index ``i`` with a random
offset ``o_k`` per (seed, split) and an irrational step ``alpha_k`` per dimension. Any run of consecutive indices then
covers ``[0, 1)`` evenly, so a set of 40 sequences reproduces the reference shares within a few percent.
"""
from __future__ import annotations

import enum
import math
import zlib

import numpy as np

SIM_STREAM = 0
RENDER_STREAM = 1
_OFFSET_STREAM = 2


class Dim(enum.IntEnum):
    """Stratified dimensions of a sequence plan."""

    SIZE = 0
    SV = 1
    TC = 2
    OV = 3
    OC = 4
    FM = 5
    DBC = 6
    SPEED = 7
    JITTER = 8
    SCENE = 9


_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29)


def split_key(split: str) -> int:
    """Stable 32-bit key of a split name (CRC32 of its UTF-8 bytes)."""
    return zlib.crc32(split.encode("utf-8"))


def sequence_rng(seed: int, split: str, index: int, stream: int) -> np.random.Generator:
    """Generator for one stream (``SIM_STREAM`` or ``RENDER_STREAM``) of sequence ``index`` of ``split``."""
    return np.random.default_rng(np.random.SeedSequence([seed, split_key(split), index, stream]))


def stratified(seed: int, split: str, index: int, dim: Dim) -> float:
    """Stratified uniform draw in ``[0, 1)`` for ``dim`` of sequence ``index`` (see module docstring)."""
    offsets = np.random.default_rng(np.random.SeedSequence([seed, split_key(split), _OFFSET_STREAM])).random(len(Dim))
    alpha = math.sqrt(_PRIMES[int(dim)]) % 1.0
    return float((offsets[int(dim)] + index * alpha) % 1.0)
