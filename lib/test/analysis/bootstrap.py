"""Paired bootstrap intervals for the AUC difference between a tracker and a baseline over seeds and sequences.

A study compares a tracker with a baseline over ``R`` paired runs (one per training seed) that tracked the same
``S`` sequences. Its statistic is the ΔAUC of the study tables: the mean over the runs of the mean over the
sequences of the per-sequence AUC difference. Two percentile intervals are drawn from the same resamples:

- *sequences*: the ``S`` sequences are drawn with replacement, one draw shared by every run, so it says how far
  the ΔAUC of these trained models would move on another ``S`` sequences from the same distribution;
- *seeds and sequences*: the ``R`` runs are drawn with replacement as well, adding the training seed's
  variation (coarse with a handful of seeds).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BootstrapResult:
    """The paired ΔAUC and its bootstrap intervals, in the units of the differences given.

    Attributes:
        mean: mean over runs of the mean over sequences.
        sequences: (low, high) with the sequences resampled.
        seeds_and_sequences: (low, high) with the runs and the sequences resampled; None with one run, where it
            would only repeat ``sequences``.
        share_at_least: ``{threshold: share of the sequence resamples whose ΔAUC is >= threshold}``.
        level: coverage of the intervals, e.g. 0.95.
        resamples: number of bootstrap draws.
        runs: number of paired runs ``R``.
        num_sequences: number of sequences ``S``.
    """

    mean: float
    sequences: tuple[float, float]
    seeds_and_sequences: tuple[float, float] | None
    share_at_least: dict[float, float]
    level: float
    resamples: int
    runs: int
    num_sequences: int


def check_bootstrap_options(resamples: int, level: float) -> None:
    """Raise ValueError unless ``resamples`` >= 1 and 0 < ``level`` < 1."""
    if resamples < 1 or not 0.0 < level < 1.0:
        raise ValueError(f"need resamples >= 1 and 0 < level < 1, got {resamples} and {level}")


def paired_bootstrap(differences: np.ndarray, resamples: int = 10000, level: float = 0.95, rng_seed: int = 0,
                     thresholds: tuple[float, ...] = ()) -> BootstrapResult:
    """Bootstrap the mean of ``differences`` (R, S): row ``r`` holds run ``r``'s per-sequence differences
    (tracker - baseline), the columns are the same sequences in every row. Deterministic under ``rng_seed``.

    Raises:
        ValueError: ``differences`` is not a finite (R, S) array with R >= 1 and S >= 2, ``resamples`` < 1 or
            ``level`` outside (0, 1).
    """
    diffs = np.asarray(differences, dtype=np.float64)
    if diffs.ndim != 2 or diffs.shape[0] < 1 or diffs.shape[1] < 2 or not np.all(np.isfinite(diffs)):
        raise ValueError(f"differences must be a finite (runs, sequences) array with >= 2 sequences, "
                         f"got shape {diffs.shape}")
    check_bootstrap_options(resamples, level)
    runs, num_sequences = diffs.shape
    rng = np.random.default_rng(rng_seed)
    sequence_draws = rng.integers(0, num_sequences, size=(resamples, num_sequences))
    per_run = diffs[:, sequence_draws].mean(axis=2).T  # (resamples, runs)
    over_sequences = per_run.mean(axis=1)
    quantiles = ((1.0 - level) / 2.0, (1.0 + level) / 2.0)
    over_both = None
    if runs > 1:
        run_draws = rng.integers(0, runs, size=(resamples, runs))
        over_both = np.take_along_axis(per_run, run_draws, axis=1).mean(axis=1)
    return BootstrapResult(
        mean=float(diffs.mean()),
        sequences=tuple(float(q) for q in np.quantile(over_sequences, quantiles)),
        seeds_and_sequences=None if over_both is None else tuple(float(q) for q in np.quantile(over_both, quantiles)),
        share_at_least={t: float(np.mean(over_sequences >= t)) for t in thresholds},
        level=level, resamples=resamples, runs=runs, num_sequences=num_sequences)
