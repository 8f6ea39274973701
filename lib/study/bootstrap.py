"""How far can a study's ΔAUC be trusted? A paired bootstrap over the sequences (and seeds) of its runs.

The study tables give ΔAUC = mean over seeds of (variant's AUC - reference's AUC) on the 20-sequence test split
and the 60-sequence held-out set. This module takes each run's per-sequence AUCs, pairs the runs of each seed and
bootstraps the differences (:func:`lib.test.analysis.bootstrap.paired_bootstrap`). The AUCs come from the run's
record (``"sequence_auc"`` of each scored split) or, for records written before it held them, from the result
files the study scored (they stay under ``output/study/`` on the machine that ran it), after checking that those
give the record's AUC; so the intervals are those of the runs the tables report
(:func:`lib.study.reproduce.sequence_aucs`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from lib.study.pipeline import load_split
from lib.study.records import SPLIT_NAMES, Budget, DecodingRule, ScoredSplit, load_records
from lib.study.reproduce import sequence_aucs
from lib.study.studies import Variant
from lib.test.analysis.bootstrap import check_bootstrap_options, paired_bootstrap
from lib.test.analysis.report import markdown_table
from lib.utils.antiuav_io import ATTRIBUTES
from lib.utils.errors import ConfigError, DataError

DEFAULT_LABEL = "checkpoint chosen on the study's val split, default decoding"


def parse_attribute(text: str) -> tuple[str, bool] | None:
    """``""`` -> None (every sequence); ``"TC"`` -> ``("TC", True)`` (the sequences with the flag); ``"TC=0"``
    -> ``("TC", False)`` (those without it). ConfigError names ``--attribute`` for anything else."""
    if not text:
        return None
    name, sep, value = text.partition("=")
    if name not in ATTRIBUTES or (sep and value not in ("0", "1")):
        raise ConfigError(f"--attribute: {text!r} must be FLAG or FLAG=0/1 with FLAG one of {', '.join(ATTRIBUTES)}")
    return name, value != "0"


def _attribute_mask(sequences: list, attribute: tuple[str, bool], split: str) -> np.ndarray:
    """(S,) bool: the sequences whose flag ``attribute[0]`` equals ``attribute[1]``."""
    name, wanted = attribute
    missing = [seq.name for seq in sequences if seq.attributes is None]
    if missing:
        raise DataError(f"{missing[0]}: no attribute file (att/{missing[0]}.txt) to select {name} on")
    mask = np.array([seq.attributes[name] == wanted for seq in sequences])
    if not mask.any():
        which = "has" if wanted else "lacks"
        raise ConfigError(f"--attribute: no sequence of the {SPLIT_NAMES[split]} {which} {name}")
    return mask


def paired_sequence_aucs(variant: Variant, reference: Variant, budget: Budget, split: ScoredSplit,
                         rule: DecodingRule | None, out_root: Path, root: Path, seeds: Sequence[int] = (),
                         attribute: tuple[str, bool] | None = None) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The seeds (ascending) that both variants have a record of with ``budget`` (only ``seeds`` when given) and
    the (R, S) per-sequence AUCs of ``variant`` and of ``reference`` in AUC points, row ``r`` the runs of seed
    ``r``, on ``split`` (the ``synth_ir_test`` split of the benchmark at ``root``) with the default decoding
    (``rule`` None) or ``rule``; with ``attribute`` (see :func:`parse_attribute`) only the S sequences that have
    (or lack) that flag, after each run's AUCs were read (and, from result files, checked) on all of them.

    Raises:
        ConfigError: ``variant`` is ``reference``; no common seed, a requested seed without a record, a record
            without ``split`` scores.
        DataError: as :func:`lib.study.reproduce.sequence_aucs` (a record's AUCs of other sequences, a missing or
            malformed result file, a folder whose scores differ from its record's).
    """
    if variant.name == reference.name:
        raise ConfigError(f"{variant.name} is compared with itself: give another reference")
    references = {record["seed"]: record for record in load_records(reference, budget)}
    records = {record["seed"]: record for record in load_records(variant, budget) if record["seed"] in references}
    missing = sorted(set(seeds) - set(records))
    if missing:
        raise ConfigError(f"--seeds: no pair of {variant.name} and {reference.name} records with this budget "
                          f"for seed {', '.join(map(str, missing))}")
    chosen = sorted(set(seeds) if seeds else set(records))
    if not chosen:
        raise ConfigError(f"no seed with records of both {variant.name} and {reference.name} with this budget")
    sequences = load_split("synth_ir_test", root)
    rows: dict[str, list[np.ndarray]] = {variant.name: [], reference.name: []}
    for seed in chosen:
        for v, record in ((reference, references[seed]), (variant, records[seed])):
            rows[v.name].append(sequence_aucs(v, record, out_root, rule, split, sequences))
    keep = slice(None) if attribute is None else _attribute_mask(sequences, attribute, split)
    return chosen, np.stack(rows[variant.name])[:, keep], np.stack(rows[reference.name])[:, keep]


def _interval(bounds: tuple[float, float] | None) -> str:
    return "- (one seed)" if bounds is None else f"{bounds[0]:+.1f} to {bounds[1]:+.1f}"


def _scored_splits(rules: Sequence[DecodingRule | None],
                   roots: dict[str, Path]) -> Iterator[tuple[DecodingRule | None, ScoredSplit, Path]]:
    """``(rule, split, benchmark folder)`` for each rule and split of ``roots``, rule by rule; ``holdout_invert``
    only with the default decoding (``None``), the one it is scored with.

    Raises:
        ConfigError: no rule or no split.
    """
    if not rules or not roots:
        raise ConfigError("nothing to compare: give at least one rule and one split")
    for rule in rules:
        for split, root in roots.items():
            if split != "holdout_invert" or rule is None:
                yield rule, split, root


def _attribute_note(attribute: tuple[str, bool] | None) -> str:
    return "" if attribute is None else f", sequences {'with' if attribute[1] else 'without'} {attribute[0]}"


def _pair_header(variant: Variant, reference: Variant) -> list[str]:
    """The first columns of both tables: what was scored, and each row's mean AUC."""
    return ["checkpoint and decoding", "split", "seeds", "sequences", f"AUC of {reference.name}",
            f"AUC of {variant.name}"]


def _pair_cells(rule: DecodingRule | None, split: ScoredSplit, used: Sequence[int], own: np.ndarray,
                base: np.ndarray) -> list[str]:
    """The cells under :func:`_pair_header` for (R, S) per-sequence AUCs ``own`` and ``base`` of seeds ``used``."""
    return [DEFAULT_LABEL if rule is None else rule.label, SPLIT_NAMES[split], ",".join(map(str, used)),
            str(own.shape[1]), f"{base.mean():.1f}", f"{own.mean():.1f}"]


def bootstrap_table(variant: Variant, reference: Variant, budget: Budget, rules: Sequence[DecodingRule | None],
                    roots: dict[str, Path], out_root: Path, seeds: Sequence[int] = (), resamples: int = 10000,
                    level: float = 0.95, threshold: float = 5.0, attribute: tuple[str, bool] | None = None) -> str:
    """A title line and a markdown table: for each decoding rule (``None``: the study's default) and split of
    ``roots`` (a split of :data:`SPLIT_NAMES` -> benchmark folder; see :func:`_scored_splits`), the paired ΔAUC
    of ``variant`` over ``reference``, its bootstrap intervals and the share of sequence resamples at or above
    ``threshold`` points; ``attribute`` restricts the sequences as in :func:`paired_sequence_aucs`.

    Raises:
        ConfigError: nothing to do (no rule or no split), ``attribute`` selects one sequence, and as
            :func:`paired_sequence_aucs`.
        ValueError: ``resamples`` < 1 or ``level`` outside (0, 1), before anything is read.
    """
    check_bootstrap_options(resamples, level)
    rows = []
    for rule, split, root in _scored_splits(rules, roots):
        used, own, base = paired_sequence_aucs(variant, reference, budget, split, rule, out_root, root, seeds,
                                               attribute)
        if own.shape[1] < 2:
            raise ConfigError(f"--attribute: one sequence of the {SPLIT_NAMES[split]} selected; a bootstrap over "
                              "sequences needs two or more")
        result = paired_bootstrap(own - base, resamples, level, thresholds=(threshold,))
        rows.append(_pair_cells(rule, split, used, own, base) + [
            f"{result.mean:+.1f}", _interval(result.sequences), _interval(result.seeds_and_sequences),
            f"{100.0 * result.share_at_least[threshold]:.1f} %"])
    percent = f"{100.0 * level:g} %"
    header = _pair_header(variant, reference) + [
        "ΔAUC", f"{percent} interval, sequences resampled", f"{percent} interval, seeds and sequences resampled",
        f"sequence resamples >= {threshold:+g}"]
    title = f"ΔAUC = {variant.label} - {reference.label} (paired by seed), {resamples} resamples"
    return f"{title}{_attribute_note(attribute)}\n\n{markdown_table(header, rows)}"


def best_of_two(first: np.ndarray, second: np.ndarray, shift: int) -> float:
    """The mean over rows ``r`` and sequences of ``max(first[r], second[(r + shift) % R])`` for (R, S) per-sequence
    AUCs: the score of an oracle that keeps, sequence by sequence, the better of two runs. ``shift`` 0 pairs the
    runs of the same seed, 1 each seed's run with the next seed's (the last with the first)."""
    return float(np.maximum(first, np.roll(second, -shift, axis=0)).mean())


def best_of_two_table(variant: Variant, reference: Variant, budget: Budget, rules: Sequence[DecodingRule | None],
                      roots: dict[str, Path], out_root: Path, seeds: Sequence[int] = (),
                      attribute: tuple[str, bool] | None = None) -> str:
    """A title line and a markdown table: do ``variant`` and ``reference`` lose different sequences, or only as two
    seeds of one row do? For each rule and split (as :func:`bootstrap_table`): both rows' AUC, the best of the two
    rows per sequence (:func:`best_of_two` of the same seed's runs), and the same for two seeds of each row (each
    seed with the next). The pair's best above both rows' two-seed bests says that the rows lose different
    sequences; between them, that their per-sequence differences are of the kind another seed gives.

    Raises:
        ConfigError: fewer than two common seeds, and as :func:`paired_sequence_aucs`.
    """
    rows = []
    for rule, split, root in _scored_splits(rules, roots):
        used, own, base = paired_sequence_aucs(variant, reference, budget, split, rule, out_root, root, seeds,
                                               attribute)
        if len(used) < 2:
            raise ConfigError(f"--oracle: {variant.name} and {reference.name} have runs of {len(used)} common "
                              "seed(s) with this budget; it needs two or more")
        rows.append(_pair_cells(rule, split, used, own, base) + [
            f"{best_of_two(own, base, 0):.1f}", f"{best_of_two(base, base, 1):.1f}", f"{best_of_two(own, own, 1):.1f}"])
    header = _pair_header(variant, reference) + [
        "best of the two rows, same seed", f"best of two seeds of {reference.name}",
        f"best of two seeds of {variant.name}"]
    title = f"Best of two runs per sequence: {variant.label} and {reference.label}"
    return f"{title}{_attribute_note(attribute)}\n\n{markdown_table(header, rows)}"
