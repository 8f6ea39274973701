"""A study row's runs tracked with a perfect motion map (:mod:`lib.test.analysis.oracle`), beside their own scores.

Each run's val-chosen checkpoint is tracked on the ``synth_ir_test`` split of a synthetic benchmark (the study's
test split or a held-out set) once per mode, into ``<config>_<run id>/`` of the run's folder
(:data:`ORACLE_RUN_IDS`, + 1 on a held-out set), beside the study's own passes; sequences with complete results
there are not tracked again. The ``model`` column is the run's record: the same checkpoint with its own ``M_t``.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lib.study.failures import benchmark_conditions, tracked_search_factor
from lib.study.pipeline import load_split
from lib.study.reproduce import (SPLIT_NAMES, Budget, ScoredSplit, load_records, record_path, require_checkpoint,
                                 results_folder, score_results, study_run)
from lib.study.studies import Variant
from lib.test.analysis.failures import ConditionCounts, FrameConditions, count_conditions
from lib.test.analysis.oracle import ORACLE_MODES, OracleMotionTracker, visible_frames
from lib.test.analysis.report import markdown_table
from lib.test.analysis.results_io import read_result_file, tracker_dir
from lib.test.evaluation.tracker import Tracker, first_labelled_frame, track_sequence
from lib.test.parameter import build_parameters, config_label
from lib.utils.errors import ConfigError

LOGGER = logging.getLogger("lib.study")
# Beside the decoding rules' folders (70 to 79) and the held-out sets' (60, 82); + 1 on a held-out set.
ORACLE_RUN_IDS = {"visible": 86, "oracle": 88}


def shown_frames(cond: FrameConditions, mode: str, still_px: float) -> np.ndarray:
    """(N,) bool frames in which ``mode`` gives the tracker ``G_t`` (:mod:`lib.test.analysis.oracle`)."""
    if mode == "oracle":
        return cond.exist.copy()
    if mode == "visible":
        return visible_frames(cond, still_px)
    raise ConfigError(f"motion mode must be one of {', '.join(ORACLE_MODES)}, got {mode!r}")


def _run_id(mode: str, split: ScoredSplit) -> int:
    return ORACLE_RUN_IDS[mode] + (split != "test")


def oracle_folder(variant: Variant, record: dict[str, Any], mode: str, split: ScoredSplit, out_root: Path) -> Path:
    """The results folder of ``record``'s run tracked with ``mode``'s motion maps on ``split``."""
    run = study_run(variant, record["seed"], Budget(**record["budget"]), out_root)
    return tracker_dir(run.script, config_label(run.config), "synth_ir_test", run.save_dir,
                       _run_id(mode, split)).resolve()


def track_oracle(variant: Variant, record: dict[str, Any], mode: str, split: ScoredSplit, root: Path,
                 out_root: Path, conditions: dict[str, FrameConditions], still_px: float = 1.0) -> dict[str, float]:
    """Track the ``synth_ir_test`` split under ``root`` with ``record``'s chosen checkpoint and ``mode``'s motion
    maps (resuming); return the scores (:func:`score_results`)."""
    budget = Budget(**record["budget"])
    run = study_run(variant, record["seed"], budget, out_root)
    epoch = record["chosen_epoch"]
    require_checkpoint(run, epoch, record_path(variant, record["seed"], budget), f"the {mode} motion maps")
    params = build_parameters(run.script, run.config, list(run.cfg_options), checkpoint=run.checkpoint(epoch),
                              device="cpu", save_dir=run.save_dir)
    results = Tracker(params, "synth_ir_test", save_dir=run.save_dir, run_id=_run_id(mode, split))
    sequences = load_split("synth_ir_test", root)
    tracker = None
    for seq in sequences:
        if results.is_complete(seq):
            continue
        if seq.name not in conditions:
            raise ConfigError(f"{root}: sequence {seq.name} has no simulated conditions")
        tracker = OracleMotionTracker(params) if tracker is None else tracker
        tracker.set_sequence(seq.labels.boxes, shown_frames(conditions[seq.name], mode, still_px),
                             first_labelled_frame(seq.labels, seq.name))
        results.save(seq.name, track_sequence(tracker, seq))
    scores = score_results(sequences, results.results_dir, variant.name)
    LOGGER.info("%s seed %d, %s, %s motion maps: AUC %.1f", variant.name, record["seed"], SPLIT_NAMES[split], mode,
                scores["auc"])
    return scores


def _records(variant: Variant, budget: Budget, seeds: Sequence[int], split: ScoredSplit) -> list[dict[str, Any]]:
    """The records of ``seeds``; ConfigError for a seed without one, or a record without ``split`` scores."""
    records = {record["seed"]: record for record in load_records(variant, budget)}
    missing = [seed for seed in seeds if seed not in records]
    if missing or not seeds:
        raise ConfigError(f"{variant.name}: no record with this budget for seed "
                          f"{', '.join(map(str, missing)) if missing else 'any'}")
    for seed in seeds:
        if split not in records[seed]:
            raise ConfigError(f"{record_path(variant, seed, budget)}: no {SPLIT_NAMES[split]} scores")
    return [records[seed] for seed in seeds]


def _check_modes(modes: Sequence[str]) -> None:
    unknown = [mode for mode in modes if mode not in ORACLE_MODES]
    if unknown or not modes:
        raise ConfigError(f"motion modes must be some of {', '.join(ORACLE_MODES)}, got {', '.join(modes) or 'none'}")


def _cell(value: float, own: float) -> str:
    return f"{value:.1f} ({value - own:+.1f})"


def oracle_table(variant: Variant, budget: Budget, seeds: Sequence[int], split: ScoredSplit, root: Path,
                 out_root: Path, modes: Sequence[str], still_px: float = 1.0) -> str:
    """Markdown table: per seed (and their mean) the AUC and P of the run's own ``M_t`` (its record) and of each
    mode, with the differences to the own ones in brackets. Tracks what is not tracked yet.

    Raises:
        ConfigError: a seed without a record with ``budget``, a record without ``split`` scores, an unknown mode.
    """
    _check_modes(modes)
    records = _records(variant, budget, seeds, split)
    conditions = benchmark_conditions(root)
    scores = {"own": [record[split] for record in records]}
    for mode in modes:
        scores[mode] = [track_oracle(variant, record, mode, split, root, out_root, conditions, still_px)
                        for record in records]
    means = {label: {key: float(np.mean([value[key] for value in values])) for key in ("auc", "p")}
             for label, values in scores.items()}
    labelled = [([str(record["seed"]), str(record["chosen_epoch"])], {label: values[k] for label, values in
                 scores.items()}) for k, record in enumerate(records)]
    rows = [first + [f"{values['own']['auc']:.1f}", f"{values['own']['p']:.1f}"]
            + [_cell(values[mode][key], values["own"][key]) for mode in modes for key in ("auc", "p")]
            for first, values in labelled + [(["mean", ""], means)]]
    header = ["seed", "chosen epoch", "own M_t AUC", "own M_t P"]
    header += [f"{mode} {metric}" for mode in modes for metric in ("AUC", "P")]
    return markdown_table(header, rows)


def oracle_conditions(variant: Variant, budget: Budget, seeds: Sequence[int], split: ScoredSplit, root: Path,
                      out_root: Path, modes: Sequence[str], **options: float) -> dict[str, ConditionCounts]:
    """:class:`ConditionCounts` per tracking (``"own M_t"`` and each mode) summed over the ``seeds``' runs, from the
    result files that :func:`oracle_table` left; ``options`` go to :func:`count_conditions`.

    Raises:
        ConfigError: as :func:`oracle_table`; DataError: a result file is missing or malformed.
    """
    _check_modes(modes)
    records = _records(variant, budget, seeds, split)
    conditions = benchmark_conditions(root)
    factor = tracked_search_factor(variant)
    totals = {}
    for label in ["own M_t", *modes]:
        totals[label] = ConditionCounts.zeros()
        for record in records:
            folder = results_folder(variant, record, out_root, None, split) if label == "own M_t" else \
                oracle_folder(variant, record, label, split, out_root)
            for name, cond in conditions.items():
                pred = read_result_file(folder / f"{name}.txt", len(cond.exist)).boxes
                totals[label].add(count_conditions(cond, pred, factor, **options))
    return totals
