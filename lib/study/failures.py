"""Where a study's runs lose the target: :mod:`lib.test.analysis.failures` applied to the result files of a study
row's runs (as :mod:`lib.study.bootstrap` finds them under the study's ``--out``)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from lib.registry import get_script
from lib.study.pipeline import load_split
from lib.study.records import Budget, DecodingRule, ScoredSplit, records_of_seeds
from lib.study.reproduce import check_records_root, results_folder
from lib.study.studies import Variant
from lib.test.analysis.failures import (ConditionCounts, FrameConditions, conditions_from_simulation,
                                        count_conditions, simulate_benchmark_sequence)
from lib.test.analysis.results_io import read_result_file


def benchmark_conditions(root: Path) -> dict[str, FrameConditions]:
    """:class:`FrameConditions` of every sequence of the ``synth_ir_test`` split under the benchmark ``root``."""
    return {seq.name: conditions_from_simulation(simulate_benchmark_sequence(root, seq.name))
            for seq in load_split("synth_ir_test", root)}


def tracked_search_factor(variant: Variant) -> float:
    """``TEST.SEARCH_FACTOR`` that ``variant``'s runs were tracked with (its config and options)."""
    cfg = get_script(variant.script).load_config(variant.config, list(variant.cfg_options))
    return float(cfg.TEST.SEARCH_FACTOR)


def row_condition_counts(variant: Variant, budget: Budget, rule: DecodingRule | None,
                         split: ScoredSplit, conditions: dict[str, FrameConditions], root: Path, out_root: Path,
                         seeds: Sequence[int] = (), **options: float) -> tuple[list[int], ConditionCounts]:
    """The seeds used (every recorded seed, or ``seeds``) and the condition counts summed over their runs on
    ``split``, tracked with the default decoding (``rule`` None) or ``rule``; ``conditions`` are the
    :func:`benchmark_conditions` of the benchmark folder ``root``; ``options`` go to :func:`count_conditions`
    (``iou_threshold``, ``min_run``, ``still_px``, ``fast_px``).

    Raises:
        ConfigError: a requested seed has no record with ``budget``, or ``variant`` has none at all; a record
            scored ``split`` on a benchmark folder of another name than ``root``; as :func:`results_folder`.
        DataError: a result file is missing or malformed.
    """
    records = records_of_seeds(variant, budget, seeds)
    check_records_root(variant, budget, records.values(), rule, split, root)
    folders = [results_folder(variant, record, out_root, rule, split) for record in records.values()]
    return list(records), folder_condition_counts(folders, conditions, tracked_search_factor(variant), **options)


def folder_condition_counts(folders: Sequence[Path], conditions: dict[str, FrameConditions], factor: float,
                            **options: float) -> ConditionCounts:
    """The condition counts of every sequence of ``conditions`` summed over the result ``folders`` (one per run),
    tracked with search factor ``factor``; ``options`` go to :func:`count_conditions`.

    Raises:
        DataError: a result file is missing or malformed.
    """
    total = ConditionCounts.zeros()
    for folder in folders:
        for name, cond in conditions.items():
            pred = read_result_file(folder / f"{name}.txt", len(cond.exist)).boxes
            total.add(count_conditions(cond, pred, factor, **options))
    return total
