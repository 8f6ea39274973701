"""The reproduction study on the synthetic benchmark: train every variant with one budget and several seeds,
choose the epoch on the val split, score the test split once, keep a small JSON per run and build the tables.

Each finished run writes ``docs/results/runs/<variant>__seed<k>.json`` (scores and settings; committed). A run
whose JSON exists is skipped, so a study can be completed over several sittings, and the tables
(``docs/results/<study>.md``) are always regenerated from those files. With a held-out benchmark (``--holdout``,
more test sequences from another generator seed, nothing chosen on it), the chosen checkpoint of each run is also
tracked there once and the scores are added to its JSON under ``"holdout"``; likewise on the same held-out
sequences rendered with the ``invert`` crossover model (``--holdout_invert``, docs/synthetic.md) under
``"holdout_invert"``. Test-time decoding rules
(:data:`DECODING_RULES`, ``--rules``; two of them choose the checkpoint differently: the last one, or the best one on
a larger val benchmark, ``--large_val``) are a model choice too: each run is tracked with each rule on val, test and
the held-out set, the scores go under ``"rules"``, and a second table marks the rule that the val split picks for
each variant. Variants shared by several studies (the baseline, the full model) are trained once. Training,
checkpoints and result files go to ``<out>/<variant>/seed<k>/`` and resume when interrupted. The records' settings
and readers are in lib/study/records.py, the tables in lib/study/tables.py.
"""
from __future__ import annotations

import logging
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import torch

from lib.study.pipeline import Run, load_split, track, train
from lib.study.records import (AUC_DECIMALS, DECODING_RULES, HOLDOUT_RUN_IDS, LARGE_VAL_RUN_ID, LAST_EPOCH_RUN_ID,
                               SEQUENCE_AUC, SPLIT_NAMES, Budget, DecodingRule, HoldoutSplit, ScoredSplit,
                               check_record_settings, read_record, record_path, rule_epoch)
from lib.study.studies import Variant, get_study
from lib.study.tables import write_tables
from lib.test.analysis.report import evaluate_trackers
from lib.test.evaluation.running import WORKER_LOG_FORMAT
from lib.utils.errors import ConfigError, DataError
from lib.utils.io import atomic_write_json
from lib.utils.machine import cpu_description

LOGGER = logging.getLogger("lib.study")
AUC_TOLERANCE = 1e-6  # how far result files may score from their record's AUC (points) and still be its runs'


def score_results(sequences: list, results_dir: Path, name: str) -> dict[str, Any]:
    """AUC, P, P_norm, SA (percent) and fps of the result files in ``results_dir`` on ``sequences``, and under
    ``"sequence_auc"`` each sequence's AUC (percent, ``{sequence name: AUC}`` in the order of ``sequences``), so that
    a record can be bootstrapped without its result files (lib/study/bootstrap.py)."""
    tracker = evaluate_trackers(sequences, {name: results_dir}).trackers[name]
    scores: dict[str, Any] = {key: 100.0 * getattr(tracker.overall, key) for key in ("auc", "p", "p_norm")}
    scores["sa"] = 100.0 * tracker.overall.sa
    scores["fps"] = tracker.overall_fps
    scores[SEQUENCE_AUC] = {seq.name: 100.0 * tracker.sequences[seq.name].auc for seq in sequences}
    return scores


def study_run(variant: Variant, seed: int, budget: Budget, out_root: Path) -> Run:
    """The :class:`Run` of ``variant`` with ``seed`` and ``budget``, in its folder under the study's ``out_root``."""
    return Run(name=variant.name, script=variant.script, config=variant.config, seed=seed,
               save_dir=out_root / variant.name / f"seed{seed}{budget.suffix}",
               cfg_options=variant.cfg_options + budget.options())


def require_checkpoint(run: Run, epoch: int, path: Path, purpose: str) -> None:
    """ConfigError naming the record ``path`` and ``purpose`` unless the run's checkpoint of ``epoch`` exists."""
    checkpoint = run.checkpoint(epoch)
    if not checkpoint.is_file():
        raise ConfigError(f"{path}: {purpose} needs the run's checkpoint {checkpoint}, which is missing "
                          "(delete the record to train the run again)")


def _best_epoch(val_auc: dict[int, float]) -> int:
    """The epoch with the highest val AUC; a tie (equal to :data:`AUC_DECIMALS` decimals, so that two equal AUCs
    summed in another order still tie) goes to the later epoch."""
    return max(val_auc, key=lambda e: (round(val_auc[e], AUC_DECIMALS), e))


def _val_curve(run: Run, budget: Budget, root: Path, run_id_offset: int, threads: int) -> tuple[dict[int, float], int]:
    """Track the val split under ``root`` with every evaluated checkpoint (epoch ``e`` into
    ``<config>_<run_id_offset + e>/``); return ``{epoch: AUC}`` and the number of val sequences."""
    sequences = load_split("synth_ir_val", root)
    curve = {}
    for epoch in budget.eval_epochs():
        results = track(run, "synth_ir_val", sequences, epoch, threads=threads, run_id=run_id_offset + epoch)
        curve[epoch] = score_results(sequences, results, run.name)["auc"]
    return curve, len(sequences)


def _split_scores(run: Run, dataset: str, root: Path, epoch: int, run_id: int | None, threads: int) -> dict[str, Any]:
    """Track ``dataset`` under ``root`` with the checkpoint of ``epoch`` into ``<config>_<run_id>/`` (sequences
    with complete results there are not tracked again) and return its scores with the sequence count and root."""
    sequences = load_split(dataset, root)
    results = track(run, dataset, sequences, epoch, threads=threads, run_id=run_id)
    return {**score_results(sequences, results, run.name), "sequences": len(sequences), "root": root.name}


def execute_run(variant: Variant, seed: int, budget: Budget, data_root: Path, out_root: Path,
                threads: int = 0) -> dict[str, Any]:
    """Train, select the epoch on ``synth_ir_val`` by AUC, score ``synth_ir_test``; write and return the record (it
    notes the torch thread count and the CPU of the training: float sums, and so the trained weights, depend on
    both)."""
    run = study_run(variant, seed, budget, out_root)
    started = time.perf_counter()
    train(run, data_root)
    trained = time.perf_counter()
    val, val_count = _val_curve(run, budget, data_root, 0, threads)
    chosen = _best_epoch(val)
    test_sequences = load_split("synth_ir_test", data_root)
    test = score_results(test_sequences, track(run, "synth_ir_test", test_sequences, chosen, threads=threads),
                         variant.name)
    record = {
        "variant": asdict(variant), "seed": seed, "budget": asdict(budget),
        "cfg_options": list(run.cfg_options), "val_auc": {str(e): v for e, v in val.items()},
        "chosen_epoch": chosen, "test": test, "sequences": {"val": val_count, "test": len(test_sequences)},
        "wall_time_s": {"train": round(trained - started, 1), "evaluate": round(time.perf_counter() - trained, 1)},
        "torch_threads": torch.get_num_threads(), "cpu": cpu_description(),
    }
    atomic_write_json(record_path(variant, seed, budget), record, indent=1)
    LOGGER.info("%s seed %d: test AUC %.1f (epoch %d)", variant.name, seed, test["auc"], chosen)
    return record


def score_holdout(variant: Variant, seed: int, budget: Budget, holdout_root: Path, out_root: Path,
                  threads: int = 0, split: HoldoutSplit = "holdout") -> dict[str, Any]:
    """Track the held-out ``synth_ir_test`` split under ``holdout_root`` with the run's chosen checkpoint, once, and
    add its scores to the run's record as ``record[split]`` (a record that has them is returned unchanged); the
    results go to the folder of run id ``HOLDOUT_RUN_IDS[split]``.

    Raises:
        ConfigError: the record's checkpoint is not under ``out_root`` (a clone that did not train the run); the
            record's scores of ``split`` are of a benchmark of another name than ``holdout_root``.
    """
    path = record_path(variant, seed, budget)
    record = read_record(path)
    if split in record:
        check_scored_root(path, f"its {SPLIT_NAMES[split]}", record[split].get("root"), holdout_root)
        return record
    run = study_run(variant, seed, budget, out_root)
    require_checkpoint(run, record["chosen_epoch"], path, f"the {SPLIT_NAMES[split]}")
    started = time.perf_counter()
    scores = _split_scores(run, "synth_ir_test", holdout_root, record["chosen_epoch"], HOLDOUT_RUN_IDS[split],
                           threads)
    record[split] = {**scores, "wall_time_s": round(time.perf_counter() - started, 1)}
    atomic_write_json(path, record, indent=1)
    LOGGER.info("%s seed %d: %s AUC %.1f", variant.name, seed, split, record[split]["auc"])
    return record


def check_scored_root(path: Path, what: str, stored: str | None, root: Path | None) -> None:
    """ConfigError naming the record ``path`` where ``what`` was scored on a benchmark folder named ``stored`` and
    the command now gives ``root`` of another name (None: the command gives none, nothing to compare)."""
    if root is not None and stored is not None and stored != root.name:
        raise ConfigError(f"{path}: {what} was scored on {stored}, not on {root.name} as given now")


def check_records_root(variant: Variant, budget: Budget, records: Iterable[dict[str, Any]],
                       rule: DecodingRule | None, split: ScoredSplit, root: Path) -> None:
    """:func:`check_scored_root` for the ``split`` scores of each of ``variant``'s ``records`` (of ``budget``)
    with the default decoding (``rule`` None) or ``rule``, against the benchmark folder ``root``; raises as
    :func:`split_scores` where a record has no such scores."""
    for record in records:
        check_scored_root(record_path(variant, record["seed"], budget), f"its {SPLIT_NAMES[split]}",
                          split_scores(variant, record, rule, split).get("root"), root)


def _results_run_ids(rule: DecodingRule | None, record: dict[str, Any], epoch: int) -> dict[str, int | None]:
    """Results folder (``run_id``) of each split for ``rule`` (``None``: the default) tracking the checkpoint of
    ``epoch``. A rule without options decodes like the default, so it reads the passes that already tracked that
    checkpoint: the training's val pass, the study's test and held-out passes of the chosen epoch, the
    ``last_epoch`` rule's of the last epoch; anything else goes to the rule's own folders. Only the chosen epoch
    with the default decoding is tracked on ``holdout_invert``."""
    if rule is not None and rule.options:
        return {"val": rule.run_id, "test": rule.run_id, "holdout": rule.run_id + 1}
    if epoch == record["chosen_epoch"]:
        return {"val": epoch, "test": None, **HOLDOUT_RUN_IDS}
    if epoch == record["budget"]["epochs"]:
        return {"val": epoch, "test": LAST_EPOCH_RUN_ID, "holdout": LAST_EPOCH_RUN_ID + 1}
    return {"val": epoch, "test": rule.run_id, "holdout": rule.run_id + 1}


def results_folder(variant: Variant, record: dict[str, Any], out_root: Path, rule: DecodingRule | None,
                   split: ScoredSplit) -> Path:
    """The folder of result files from which ``record``'s AUC on ``split`` was scored, with the default decoding
    (``rule`` None) or with ``rule``; the run's folders are under ``out_root`` as :func:`run_study` made them.

    Raises:
        ConfigError: ``record`` has no ``split`` scores for ``rule`` (``holdout_invert`` has none for any rule).
    """
    split_scores(variant, record, rule, split)
    run = study_run(variant, record["seed"], Budget(**record["budget"]), out_root)
    run_id = _results_run_ids(rule, record, rule_epoch(record, rule, _rule_entry(record, rule)))[split]
    return run.results_folder("synth_ir_test", run_id)


def _rule_entry(record: dict[str, Any], rule: DecodingRule | None) -> dict[str, Any]:
    """The part of ``record`` that holds the scores of ``rule``: the record itself for the default decoding
    (``rule`` None), else its ``"rules"`` entry (empty when the rule was not scored)."""
    return record if rule is None else record.get("rules", {}).get(rule.name, {})


def split_scores(variant: Variant, record: dict[str, Any], rule: DecodingRule | None,
                 split: ScoredSplit) -> dict[str, Any]:
    """``record``'s scores of ``split`` with the default decoding (``rule`` None) or with ``rule`` (the entry itself,
    not a copy).

    Raises:
        ConfigError: ``record`` has no ``split`` scores for ``rule`` (``holdout_invert`` has none for any rule).
    """
    if split == "holdout_invert" and rule is not None:
        raise ConfigError(f"{SPLIT_NAMES[split]}: scored with the default decoding only, not with rule {rule.name!r}")
    scored = _rule_entry(record, rule)
    if split not in scored:
        name = "the default decoding" if rule is None else f"rule {rule.name!r}"
        raise ConfigError(f"{record_path(variant, record['seed'], Budget(**record['budget']))}: no {split} scores "
                          f"with {name} (run the study with it)")
    return scored[split]


def sequence_aucs(variant: Variant, record: dict[str, Any], out_root: Path, rule: DecodingRule | None,
                  split: ScoredSplit, sequences: list) -> np.ndarray:
    """(S,) AUC (points) of each of the S ``sequences`` (the ``synth_ir_test`` split that ``split`` was scored on),
    in their order, for ``record`` decoded with ``rule`` (None: the default): the record's own per-sequence AUCs
    where it holds them, else scored from its result files under ``out_root`` (:func:`results_folder`) after
    checking that they give the record's AUC.

    Raises:
        ConfigError: ``record`` has no such scores (see :func:`split_scores`).
        DataError: the record's per-sequence AUCs name other sequences; a result file is missing or malformed; the
            folder's AUC differs from the record's.
    """
    scores = split_scores(variant, record, rule, split)
    path = record_path(variant, record["seed"], Budget(**record["budget"]))
    names = [seq.name for seq in sequences]
    stored = scores.get(SEQUENCE_AUC)
    if stored is None:
        folder = results_folder(variant, record, out_root, rule, split)
        measured = score_results(sequences, folder, variant.name)
        if abs(measured["auc"] - scores["auc"]) > AUC_TOLERANCE:
            raise DataError(f"{folder}: its results score {measured['auc']:.4f} AUC, {path.name} says "
                            f"{scores['auc']:.4f}")
        stored = measured[SEQUENCE_AUC]
    elif sorted(stored) != sorted(names):
        raise DataError(f"{path}: its {split} AUCs are of {len(stored)} sequences that are not the {len(names)} "
                        f"of the benchmark given for the {SPLIT_NAMES[split]}")
    return np.array([stored[name] for name in names])


def store_sequence_aucs(variant: Variant, seed: int, budget: Budget, out_root: Path,
                        roots: dict[ScoredSplit, Path]) -> int:
    """Add the per-sequence AUCs (:func:`score_results`) to every split of ``roots`` (split -> benchmark folder)
    that the run's record scored, with the default decoding and with each of its rules, where the record lacks them
    and the result files are under ``out_root`` (records written before the key existed); returns how many entries
    were added. Checked and raised as :func:`sequence_aucs`."""
    path = record_path(variant, seed, budget)
    record = read_record(path)
    rules = [None] + [DECODING_RULES[name] for name in record.get("rules", {}) if name in DECODING_RULES]
    added = 0
    for split, root in roots.items():
        sequences = None
        for rule in rules if split != "holdout_invert" else [None]:
            scored = _rule_entry(record, rule)
            if split not in scored or SEQUENCE_AUC in scored[split]:
                continue
            if not results_folder(variant, record, out_root, rule, split).is_dir():
                LOGGER.info("%s seed %d: no result files of %s (%s) to store per-sequence AUCs from", variant.name,
                            seed, SPLIT_NAMES[split], "default decoding" if rule is None else rule.name)
                continue
            sequences = load_split("synth_ir_test", root) if sequences is None else sequences
            aucs = sequence_aucs(variant, record, out_root, rule, split, sequences)
            scored[split][SEQUENCE_AUC] = {seq.name: float(auc) for seq, auc in zip(sequences, aucs)}
            added += 1
    if added:
        atomic_write_json(path, record, indent=1)
    return added


def _choose_on_large_val(run: Run, budget: Budget, root: Path, threads: int) -> dict[str, Any]:
    """Track every evaluated epoch on the val split under ``root`` (into ``<config>_<1000 + epoch>/``) and return
    the chosen epoch with the val curve, for a ``large_val`` rule's entry."""
    curve, count = _val_curve(run, budget, root, LARGE_VAL_RUN_ID, threads)
    return {"epoch": _best_epoch(curve), "large_val_auc": {str(e): auc for e, auc in curve.items()},
            "large_val": {"root": root.name, "sequences": count}}


def score_rule(variant: Variant, seed: int, budget: Budget, rule: DecodingRule, data_root: Path, out_root: Path,
               holdout_root: Path | None = None, large_val_root: Path | None = None,
               threads: int = 0) -> dict[str, Any]:
    """Track the checkpoint that ``rule`` takes (see :class:`DecodingRule`; a ``large_val`` rule first tracks
    every evaluated epoch on the val split under ``large_val_root``) with ``rule`` on ``synth_ir_val`` and
    ``synth_ir_test`` under ``data_root`` (and the held-out ``synth_ir_test`` under ``holdout_root``), each split
    once, and add the scores to the run's record as ``record["rules"][rule.name][split]``, with the epoch; splits
    already scored are kept as they are.

    Raises:
        ConfigError: ``rule`` does not apply to the variant's tracker; a split is missing and a checkpoint it
            needs is not under ``out_root``; a ``large_val`` rule is not scored yet and ``large_val_root`` is None;
            the record's entry of ``rule`` was scored with other options or on benchmarks of other names.
    """
    if variant.script not in rule.scripts:
        raise ConfigError(f"decoding rule {rule.name!r} applies to {', '.join(rule.scripts)}, not {variant.script}")
    path = record_path(variant, seed, budget)
    record = read_record(path)
    scored = dict(record.get("rules", {}).get(rule.name, {}))
    if scored and tuple(scored.get("options", ())) != rule.options:
        raise ConfigError(f"{path}: rule {rule.name!r} was scored with options {scored.get('options')}, not "
                          f"{list(rule.options)} as defined now")
    check_scored_root(path, f"rule {rule.name!r}'s checkpoint choice", scored.get("large_val", {}).get("root"),
                      large_val_root)
    if "holdout" in scored:
        check_scored_root(path, f"rule {rule.name!r}'s held-out set", scored["holdout"].get("root"), holdout_root)
    splits = {"val": ("synth_ir_val", data_root), "test": ("synth_ir_test", data_root)}
    if holdout_root is not None:
        splits["holdout"] = ("synth_ir_test", holdout_root)
    missing = [split for split in splits if split not in scored]
    if not missing:
        return record
    base = study_run(variant, seed, budget, out_root)
    run = replace(base, cfg_options=base.cfg_options + rule.options)
    epoch = rule_epoch(record, rule, scored)
    if epoch is None:
        if large_val_root is None:
            raise ConfigError(f"decoding rule {rule.name!r} needs a larger val benchmark (--large_val)")
        for evaluated in budget.eval_epochs():
            require_checkpoint(base, evaluated, path, f"decoding rule {rule.name!r}")
        scored.update(_choose_on_large_val(run, budget, large_val_root, threads))
        epoch = scored["epoch"]
    require_checkpoint(base, epoch, path, f"decoding rule {rule.name!r}")
    run_ids = _results_run_ids(rule, record, epoch)
    for split in missing:
        dataset, root = splits[split]
        scored[split] = _split_scores(run, dataset, root, epoch, run_ids[split], threads)
        LOGGER.info("%s seed %d, %s: %s AUC %.1f", variant.name, seed, rule.name, split, scored[split]["auc"])
    record.setdefault("rules", {})[rule.name] = {"options": list(rule.options), **scored, "epoch": epoch}
    atomic_write_json(path, record, indent=1)
    return record


def complete_run(variant: Variant, seed: int, budget: Budget, data_root: Path, out_root: Path, threads: int = 0,
                 holdout_root: Path | None = None, rules: Sequence[DecodingRule] = (),
                 large_val_root: Path | None = None, holdout_invert_root: Path | None = None) -> None:
    """Train and score the run of ``variant`` and ``seed`` unless its record exists (:func:`execute_run`), then add
    whatever its record lacks: the held-out scores with ``holdout_root`` (:func:`score_holdout`), those of
    ``holdout_invert_root`` (as ``"holdout_invert"``) and every rule of ``rules`` that applies to its tracker
    (:func:`score_rule`, a ``large_val`` rule on ``large_val_root``), and the per-sequence AUCs that a record
    written before they were kept lacks, from its result files (:func:`store_sequence_aucs`).

    Raises:
        ConfigError: the run's record was made with other settings than ``variant``'s and ``budget``'s now.
    """
    path = record_path(variant, seed, budget)
    if path.is_file():
        check_record_settings(path, read_record(path), variant, budget)
        LOGGER.info("%s seed %d: record found, skipped", variant.name, seed)
    else:
        LOGGER.info("%s seed %d: training %s/%s %s", variant.name, seed, variant.script, variant.config,
                    " ".join(variant.cfg_options))
        execute_run(variant, seed, budget, data_root, out_root, threads)
    if holdout_root is not None:
        score_holdout(variant, seed, budget, holdout_root, out_root, threads)
    if holdout_invert_root is not None:
        score_holdout(variant, seed, budget, holdout_invert_root, out_root, threads, "holdout_invert")
    for rule in rules:
        if variant.script in rule.scripts:
            score_rule(variant, seed, budget, rule, data_root, out_root, holdout_root, large_val_root, threads)
    roots = {"test": data_root, "holdout": holdout_root, "holdout_invert": holdout_invert_root}
    store_sequence_aucs(variant, seed, budget, out_root, {split: root for split, root in roots.items() if root})


def job_threads(jobs: int) -> int:
    """Torch threads of each of ``jobs`` runs trained at once: the machine's cores shared out, at least one."""
    return max(1, (os.cpu_count() or 1) // jobs)


def _start_job(torch_threads: int) -> None:
    """Initialise a worker process of :func:`_complete_in_parallel`: its thread count and logging (the records
    folder reaches it through the environment, :func:`lib.study.records.results_dir`)."""
    torch.set_num_threads(torch_threads)
    logging.basicConfig(level=logging.INFO, format=WORKER_LOG_FORMAT)


def _complete_in_parallel(runs: list[tuple[Variant, int]], jobs: int, arguments: dict[str, Any]) -> None:
    """:func:`complete_run` for every ``(variant, seed)`` of ``runs``, ``jobs`` of them at a time, each in its own
    process with :func:`job_threads` torch threads. The first failure cancels the runs not yet started, waits for
    those in progress (they resume anyway) and is raised."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_job,
                             initargs=(job_threads(jobs),)) as pool:
        futures = [pool.submit(complete_run, variant, seed, **arguments) for variant, seed in runs]
        for future in as_completed(futures):
            error = future.exception()
            if error is not None:
                LOGGER.error("a run failed (%s); waiting for the %d run(s) in progress to end", error,
                             sum(f.running() for f in futures))
                pool.shutdown(wait=True, cancel_futures=True)
                raise error


def check_study_options(study: str, only: Sequence[str], jobs: int) -> list[Variant]:
    """The variants of ``study``, after checking the options of :func:`run_study` that name them.

    Raises:
        ConfigError: a name of ``only`` is not a variant of ``study``, or ``jobs`` < 1.
    """
    variants = get_study(study)
    unknown = sorted(set(only) - {v.name for v in variants})
    if unknown:
        raise ConfigError(f"--variants: {', '.join(unknown)} not in study {study!r}")
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    return variants


def run_study(study: str, seeds: list[int], budget: Budget, data_root: Path, out_root: Path,
              threads: int = 0, only: Sequence[str] = (), holdout_root: Path | None = None,
              rules: Sequence[DecodingRule] = (), large_val_root: Path | None = None,
              holdout_invert_root: Path | None = None, jobs: int = 1) -> Path:
    """:func:`complete_run` for every run of ``study`` with ``seeds`` (a run whose JSON exists is not trained
    again), then rebuild its table and return its path. Runs go seed by seed so that an interrupted study holds
    complete seeds; with ``jobs`` > 1 that many are trained at once (:func:`_complete_in_parallel`). ``only``
    restricts the study to those variant names."""
    variants = check_study_options(study, only, jobs)
    runs = [(variant, seed) for seed in seeds for variant in variants if not only or variant.name in only]
    arguments = {"budget": budget, "data_root": data_root, "out_root": out_root, "threads": threads,
                 "holdout_root": holdout_root, "rules": tuple(rules), "large_val_root": large_val_root,
                 "holdout_invert_root": holdout_invert_root}
    if jobs == 1 or len(runs) == 1:
        for variant, seed in runs:
            complete_run(variant, seed, **arguments)
    else:
        _complete_in_parallel(runs, min(jobs, len(runs)), arguments)
    return write_tables(study, budget)
