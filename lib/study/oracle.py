"""A study row's runs tracked with a perfect motion map (:mod:`lib.test.analysis.oracle`), beside their own scores.

Each run's val-chosen checkpoint is tracked on the ``synth_ir_test`` split of a synthetic benchmark (the study's
test split or the held-out set) once per mode, into ``<config>_<run id>/`` of the run's folder
(:data:`ORACLE_RUN_IDS`), beside the study's own passes; sequences with complete results there are not tracked
again. Tracking is sequential, in this process. The ``own M_t`` columns are the run's record: the same checkpoint
with the network's own motion map.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lib.study.failures import benchmark_conditions, folder_condition_counts, tracked_search_factor
from lib.study.pipeline import load_split
from lib.study.records import PASS_RUN_ID_BASE, SPLIT_NAMES, Budget, record_path, records_of_seeds
from lib.study.reproduce import check_records_root, require_checkpoint, results_folder, score_results, study_run
from lib.study.studies import Variant
from lib.test.analysis.failures import ConditionCounts, FrameConditions
from lib.test.analysis.oracle import ORACLE_MODES, OracleMotionTracker, shown_frames
from lib.test.analysis.report import markdown_table
from lib.test.evaluation.tracker import Tracker, track_sequence
from lib.test.parameter import build_parameters
from lib.utils.errors import ConfigError

LOGGER = logging.getLogger("lib.study")
# Results folders (``<config>_<run id>/``) per mode and split, apart from every other pass of a study's run.
ORACLE_RUN_IDS = {("visible", "test"): PASS_RUN_ID_BASE, ("visible", "holdout"): PASS_RUN_ID_BASE + 1,
                  ("oracle", "test"): PASS_RUN_ID_BASE + 2, ("oracle", "holdout"): PASS_RUN_ID_BASE + 3}
ORACLE_SPLITS = ("test", "holdout")


def oracle_folder(variant: Variant, record: dict[str, Any], mode: str, split: str, out_root: Path) -> Path:
    """The results folder of ``record``'s run tracked with ``mode``'s motion maps on ``split``."""
    run = study_run(variant, record["seed"], Budget(**record["budget"]), out_root)
    return run.results_folder("synth_ir_test", ORACLE_RUN_IDS[mode, split])


def track_oracle(variant: Variant, record: dict[str, Any], mode: str, split: str, root: Path, out_root: Path,
                 conditions: dict[str, FrameConditions]) -> dict[str, float]:
    """Track the ``synth_ir_test`` split under ``root`` with ``record``'s chosen checkpoint and ``mode``'s motion
    maps into :func:`oracle_folder` (sequences with complete results there are skipped); return the scores
    (:func:`score_results`)."""
    budget = Budget(**record["budget"])
    run = study_run(variant, record["seed"], budget, out_root)
    epoch = record["chosen_epoch"]
    require_checkpoint(run, epoch, record_path(variant, record["seed"], budget), f"the {mode} motion maps")
    params = build_parameters(run.script, run.config, list(run.cfg_options), checkpoint=run.checkpoint(epoch),
                              device="cpu", save_dir=run.save_dir)
    results = Tracker(params, "synth_ir_test", save_dir=run.save_dir, run_id=ORACLE_RUN_IDS[mode, split])
    sequences = load_split("synth_ir_test", root)
    tracker = None
    for seq in sequences:
        if results.is_complete(seq):
            continue
        tracker = OracleMotionTracker(params) if tracker is None else tracker
        tracker.set_sequence(seq, shown_frames(conditions[seq.name], mode))
        results.save(seq.name, track_sequence(tracker, seq))
    scores = score_results(sequences, results.results_dir, variant.name)
    LOGGER.info("%s seed %d, %s, %s motion maps: AUC %.1f", variant.name, record["seed"], SPLIT_NAMES[split], mode,
                scores["auc"])
    return scores


def _records(variant: Variant, budget: Budget, seeds: Sequence[int], split: str) -> list[dict[str, Any]]:
    """The records of ``seeds`` (every recorded seed when none is given); ConfigError for a split other than
    :data:`ORACLE_SPLITS`, a seed without a record, or a record without ``split`` scores."""
    if split not in ORACLE_SPLITS:
        raise ConfigError(f"split must be one of {', '.join(ORACLE_SPLITS)}, got {split!r}")
    records = records_of_seeds(variant, budget, seeds)
    for seed, record in records.items():
        if split not in record:
            raise ConfigError(f"{record_path(variant, seed, budget)}: no {SPLIT_NAMES[split]} scores")
    return list(records.values())


def _check_modes(modes: Sequence[str]) -> None:
    unknown = [mode for mode in modes if mode not in ORACLE_MODES]
    if unknown or not modes:
        raise ConfigError(f"motion modes must be some of {', '.join(ORACLE_MODES)}, got {', '.join(modes) or 'none'}")


def _cell(value: float, own: float) -> str:
    return f"{value:.1f} ({value - own:+.1f})"


def oracle_table(variant: Variant, budget: Budget, seeds: Sequence[int], split: str, root: Path, out_root: Path,
                 modes: Sequence[str], conditions: dict[str, FrameConditions] | None = None) -> str:
    """Markdown table: per seed (and their mean) the AUC and P of the run's own ``M_t`` (its record) and of each
    mode, with the differences to the own ones in brackets. Tracks what is not tracked yet. ``conditions``: the
    :func:`benchmark_conditions` of ``root``, simulated here when None.

    Raises:
        ConfigError: a seed without a record with ``budget``, a record without ``split`` scores or with scores of
            a benchmark folder of another name than ``root``, an unknown mode.
    """
    _check_modes(modes)
    records = _records(variant, budget, seeds, split)
    check_records_root(variant, budget, records, None, split, root)
    conditions = benchmark_conditions(root) if conditions is None else conditions
    scores = {"own": [record[split] for record in records]}
    for mode in modes:
        scores[mode] = [track_oracle(variant, record, mode, split, root, out_root, conditions) for record in records]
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


def oracle_conditions(variant: Variant, budget: Budget, seeds: Sequence[int], split: str,
                      conditions: dict[str, FrameConditions], out_root: Path, modes: Sequence[str],
                      **options: float) -> dict[str, ConditionCounts]:
    """:class:`ConditionCounts` per tracking (``"own M_t"`` and each mode) summed over the ``seeds``' runs on the
    sequences of ``conditions`` (:func:`benchmark_conditions` of the split's benchmark), from the result files that
    :func:`oracle_table` left; ``options`` go to :func:`count_conditions`.

    Raises:
        ConfigError: as :func:`oracle_table`; DataError: a result file is missing or malformed.
    """
    _check_modes(modes)
    records = _records(variant, budget, seeds, split)
    factor = tracked_search_factor(variant)
    folders = {"own M_t": [results_folder(variant, record, out_root, None, split) for record in records]}
    folders.update({mode: [oracle_folder(variant, record, mode, split, out_root) for record in records]
                    for mode in modes})
    return {label: folder_condition_counts(paths, conditions, factor, **options) for label, paths in folders.items()}
