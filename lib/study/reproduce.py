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
checkpoints and result files go to ``<out>/<variant>/seed<k>/`` and resume when interrupted.
"""
from __future__ import annotations

import json
import logging
import multiprocessing
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal, Sequence

import matplotlib
import numpy as np

matplotlib.use("Agg")

import torch  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from lib.registry import REPO_ROOT  # noqa: E402
from lib.study.pipeline import Run, load_split, track, train  # noqa: E402
from lib.study.studies import STUDIES, Variant, get_study  # noqa: E402
from lib.synthetic.target import DEFAULT_CROSSOVER  # noqa: E402
from lib.test.analysis.plots import save_figure  # noqa: E402
from lib.test.analysis.report import evaluate_trackers, markdown_table  # noqa: E402
from lib.test.analysis.results_io import tracker_dir  # noqa: E402
from lib.test.evaluation.running import WORKER_LOG_FORMAT  # noqa: E402
from lib.test.parameter import config_label  # noqa: E402
from lib.utils.errors import ConfigError, DataError  # noqa: E402
from lib.utils.io import atomic_write_json, atomic_write_text  # noqa: E402

LOGGER = logging.getLogger("lib.study")
RESULTS_DIR = REPO_ROOT / "docs" / "results"
METRICS = ("auc", "p", "p_norm", "sa")
SEQUENCE_AUC = "sequence_auc"  # the key of a split's per-sequence AUCs in a record (see :func:`score_results`)
AUC_TOLERANCE = 1e-6  # how far result files may score from their record's AUC (points) and still be its runs'
AUC_DECIMALS = 9  # AUCs and their means are compared rounded to this many decimals: equal sums in another order tie
HOLDOUT_RUN_ID = 60  # results of the held-out set go to <config>_060/ beside the val passes' <config>_<epoch>/
LARGE_VAL_RUN_ID = 1000  # the larger val benchmark's pass of epoch e goes to <config>_<1000 + e>/
LAST_EPOCH_RUN_ID = 74
HOLDOUT_INVERT_RUN_ID = 82  # the held-out sequences with invert crossovers go to <config>_082/
# Held-out benchmarks that the chosen checkpoint of a run is tracked on once (``split`` -> results folder run id).
HOLDOUT_RUN_IDS = {"holdout": HOLDOUT_RUN_ID, "holdout_invert": HOLDOUT_INVERT_RUN_ID}
HoldoutSplit = Literal["holdout", "holdout_invert"]
# The splits whose result folders :func:`results_folder` finds, their names and their benchmarks' crossover models.
ScoredSplit = Literal["test", "holdout", "holdout_invert"]
SPLIT_NAMES = {"test": "test split", "holdout": "held-out set", "holdout_invert": "held-out set, invert crossovers"}
SPLIT_CROSSOVER = {"test": DEFAULT_CROSSOVER, "holdout": DEFAULT_CROSSOVER, "holdout_invert": "invert"}
HOLDOUT_COLUMNS = {"holdout": ("held-out AUC", "held-out ΔAUC"),
                   "holdout_invert": ("held-out AUC, invert crossovers", "its ΔAUC")}  # study table headers


@dataclass(frozen=True)
class DecodingRule:
    """A test-time rule, tried on val as a model choice: ``options`` override TEST.* keys of the trackers of
    ``scripts``; ``epoch`` says which checkpoint it tracks: the one chosen on the val split (``"chosen"``), the last
    one (``"last"``, OSTrack's ``TEST.EPOCH`` convention) or the one with the best AUC on the val split of a larger
    val benchmark (``"large_val"``; every evaluated epoch is tracked there). Its val and test results go to
    ``<config>_<run_id>/``, its held-out results to ``<config>_<run_id + 1>/``."""

    name: str
    label: str
    options: tuple[str, ...]
    scripts: tuple[str, ...]
    run_id: int
    epoch: Literal["chosen", "last", "large_val"] = "chosen"


DECODING_RULES = {rule.name: rule for rule in (
    DecodingRule("no_window", "no Hann window", ("TEST.WINDOW=False",), ("ostrack", "cmrtrack"), 70),
    DecodingRule("window_on_appearance", "window on S_t only, motion correction unwindowed",
                 ("TEST.WINDOW_ON=appearance",), ("cmrtrack",), 72),
    DecodingRule("last_epoch", "last checkpoint instead of the val-chosen one, default decoding", (),
                 ("ostrack", "cmrtrack"), LAST_EPOCH_RUN_ID, epoch="last"),
    DecodingRule("large_val", "checkpoint chosen on the larger val benchmark (--large_val), default decoding", (),
                 ("ostrack", "cmrtrack"), 76, epoch="large_val"),
    DecodingRule("reliability_one", "r_t = 1 in the fusion instead of the reliability MLP's output",
                 ("TEST.RELIABILITY=one",), ("cmrtrack",), 78),
)}
DEFAULT_RULE_LABEL = "Hann window on the decoded map (default)"
RULE_SPLITS = ("val", "test", "holdout")


@dataclass(frozen=True)
class Budget:
    """Training budget of every run: ``epochs`` x ``samples_per_epoch``; a checkpoint and a val evaluation every
    ``eval_every`` epochs (and after the last)."""

    epochs: int = 12
    samples_per_epoch: int = 2048
    eval_every: int = 2

    def options(self) -> tuple[str, ...]:
        return (f"TRAIN.EPOCH={self.epochs}", f"DATA.TRAIN.SAMPLE_PER_EPOCH={self.samples_per_epoch}",
                f"TRAIN.SAVE_INTERVAL={self.eval_every}", f"TRAIN.VAL_EPOCH_INTERVAL={self.eval_every}")

    def eval_epochs(self) -> list[int]:
        return sorted(set(range(self.eval_every, self.epochs + 1, self.eval_every)) | {self.epochs})

    @property
    def suffix(self) -> str:
        """``""`` for the default budget, else ``"__<epochs>x<samples>v<eval_every>"``: runs and tables of another
        budget are kept apart from the default study's."""
        if self == Budget():
            return ""
        return f"__{self.epochs}x{self.samples_per_epoch}v{self.eval_every}"


def parse_seeds(text: str) -> list[int]:
    """``"0,1,2"`` -> ``[0, 1, 2]`` (empty items ignored) for a ``--seeds`` option.

    Raises:
        ConfigError: an item is not an integer, or a seed is given twice (two runs would share one folder).
    """
    try:
        seeds = [int(item) for item in text.split(",") if item.strip()]
    except ValueError as err:
        raise ConfigError(f"--seeds: expected comma-separated integers, got {text!r}") from err
    repeated = sorted({seed for seed in seeds if seeds.count(seed) > 1})
    if repeated:
        raise ConfigError(f"--seeds: seed {', '.join(map(str, repeated))} given more than once in {text!r}")
    return seeds


def parse_rules(text: str, allow_default: bool = True) -> list[DecodingRule | None]:
    """``"default,last_epoch"`` -> ``[None, DECODING_RULES["last_epoch"]]`` for a ``--rules`` option; ``None``
    stands for ``default``, the study's own checkpoint choice and decoding. Empty items are ignored.

    Raises:
        ConfigError: an unknown name, or ``default`` where ``allow_default`` is False.
    """
    known = (["default"] if allow_default else []) + list(DECODING_RULES)
    rules: list[DecodingRule | None] = []
    for name in (item.strip() for item in text.split(",")):
        if not name:
            continue
        if name not in known:
            raise ConfigError(f"--rules: unknown rule {name!r} (known: {', '.join(known)})")
        rules.append(None if name == "default" else DECODING_RULES[name])
    return rules


def large_val_curve(record: dict[str, Any]) -> dict[str, float] | None:
    """``{epoch: AUC}`` of ``record``'s checkpoints on the larger val benchmark (the ``large_val`` rule), or None
    where the run was not tracked there."""
    return record.get("rules", {}).get("large_val", {}).get("large_val_auc")


def record_path(variant: Variant, seed: int, budget: Budget = Budget()) -> Path:
    """``docs/results/runs/<variant>__seed<k><budget suffix>.json``, the record of one run."""
    return RESULTS_DIR / "runs" / f"{variant.name}__seed{seed}{budget.suffix}.json"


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
    notes the torch thread count of the training: float sums, and so the trained weights, depend on it)."""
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
        "torch_threads": torch.get_num_threads(),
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
        _check_root(path, f"its {SPLIT_NAMES[split]}", record[split].get("root"), holdout_root)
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


def _check_root(path: Path, what: str, stored: str | None, root: Path | None) -> None:
    """ConfigError naming the record ``path`` where ``what`` was scored on a benchmark folder named ``stored`` and
    the command now gives ``root`` of another name (None: the command gives none, nothing to compare)."""
    if root is not None and stored is not None and stored != root.name:
        raise ConfigError(f"{path}: {what} was scored on {stored}, not on {root.name} as given now")


def _rule_epoch(record: dict[str, Any], rule: DecodingRule | None, scored: dict[str, Any]) -> int | None:
    """The checkpoint epoch that ``rule`` (``None``: the default) tracks for ``record``; ``scored`` is the rule's
    entry in the record. ``None`` for a ``large_val`` rule not yet scored."""
    if rule is None or rule.epoch == "chosen":
        return record["chosen_epoch"]
    if rule.epoch == "last":
        return record["budget"]["epochs"]
    return scored.get("epoch")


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
    run_id = _results_run_ids(rule, record, _rule_epoch(record, rule, _rule_entry(record, rule)))[split]
    return tracker_dir(run.script, config_label(run.config), "synth_ir_test", run.save_dir, run_id).resolve()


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
    _check_root(path, f"rule {rule.name!r}'s checkpoint choice", scored.get("large_val", {}).get("root"),
                large_val_root)
    if "holdout" in scored:
        _check_root(path, f"rule {rule.name!r}'s held-out set", scored["holdout"].get("root"), holdout_root)
    splits = {"val": ("synth_ir_val", data_root), "test": ("synth_ir_test", data_root)}
    if holdout_root is not None:
        splits["holdout"] = ("synth_ir_test", holdout_root)
    missing = [split for split in splits if split not in scored]
    if not missing:
        return record
    base = study_run(variant, seed, budget, out_root)
    run = replace(base, cfg_options=base.cfg_options + rule.options)
    epoch = _rule_epoch(record, rule, scored)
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


def _start_job(torch_threads: int, results_dir: Path) -> None:
    """Initialise a worker process of :func:`_complete_in_parallel`: its thread count, logging and records folder."""
    global RESULTS_DIR
    torch.set_num_threads(torch_threads)
    logging.basicConfig(level=logging.INFO, format=WORKER_LOG_FORMAT)
    RESULTS_DIR = results_dir


def _complete_in_parallel(runs: list[tuple[Variant, int]], jobs: int, arguments: dict[str, Any]) -> None:
    """:func:`complete_run` for every ``(variant, seed)`` of ``runs``, ``jobs`` of them at a time, each in its own
    process with :func:`job_threads` torch threads. The first failure cancels the runs not yet started, waits for
    those in progress (they resume anyway) and is raised."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_job,
                             initargs=(job_threads(jobs), RESULTS_DIR)) as pool:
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


def read_record(path: Path) -> dict[str, Any]:
    """The run record at ``path``.

    Raises:
        DataError: the file is not a JSON object with a ``variant`` and a ``budget`` (names the file).
    """
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataError(f"{path}: not a readable run record ({err})") from err
    if not isinstance(record, dict) or not {"variant", "budget"} <= set(record):
        raise DataError(f"{path}: not a run record (a JSON object with 'variant' and 'budget')")
    return record


def _same_settings(record: dict[str, Any], variant: Variant, budget: Budget) -> bool:
    """Whether ``record`` was made by ``variant``'s current definition (script, config, options) with ``budget``."""
    made_by = record["variant"]
    return (made_by.get("script") == variant.script and made_by.get("config") == variant.config
            and tuple(made_by.get("cfg_options", ())) == variant.cfg_options and record["budget"] == asdict(budget))


def check_record_settings(path: Path, record: dict[str, Any], variant: Variant, budget: Budget) -> None:
    """ConfigError naming ``path`` unless its ``record`` was made with ``variant``'s and ``budget``'s settings: a
    study must not skip a run because a record of other settings has its name."""
    if not _same_settings(record, variant, budget):
        raise ConfigError(f"{path}: made with other settings than variant {variant.name!r} has now "
                          f"({record['variant'].get('cfg_options')} at {record['budget']}); move it away to train "
                          "the run again")


def load_records(variant: Variant, budget: Budget = Budget()) -> list[dict[str, Any]]:
    """The finished runs of ``variant`` with ``budget`` whose settings equal its current definition, by seed.

    Raises:
        DataError: a record of the variant is unreadable (see :func:`read_record`).
    """
    records = []
    for path in sorted((RESULTS_DIR / "runs").glob(f"{variant.name}__seed*.json")):
        record = read_record(path)
        if _same_settings(record, variant, budget):
            records.append(record)
    return sorted(records, key=lambda r: r["seed"])


def records_of_seeds(variant: Variant, budget: Budget, seeds: Sequence[int] = ()) -> dict[int, dict[str, Any]]:
    """``{seed: record}`` of ``seeds`` (every recorded seed when none is given), in seed order.

    Raises:
        ConfigError: a requested seed has no record with ``budget``, or ``variant`` has none at all.
    """
    records = {record["seed"]: record for record in load_records(variant, budget)}
    if not records:
        raise ConfigError(f"{variant.name}: no record with this budget")
    missing = sorted(set(seeds) - set(records))
    if missing:
        raise ConfigError(f"{variant.name}: no record with this budget for seed {', '.join(map(str, missing))}")
    return {seed: records[seed] for seed in sorted(set(seeds) if seeds else set(records))}


def _mean_std(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def seed_count(count: int) -> str:
    """``"1 seed"``, ``"3 seeds"``: how many seeds a mean is over, as the tables write it."""
    return f"{count} seed{'' if count == 1 else 's'}"


@dataclass(frozen=True)
class PairedGap:
    """Mean over ``seeds`` of (AUC of one row - AUC of another) in AUC points, both scored on one split with one
    rule; ``mean`` is None without a common seed."""

    seeds: tuple[int, ...]
    mean: float | None

    def above(self, threshold: float) -> bool:
        """Strictly above ``threshold`` (compared to :data:`AUC_DECIMALS` decimals), on at least one seed."""
        return self.mean is not None and points_side(self.mean, threshold) > 0

    def at_least(self, threshold: float, min_seeds: int) -> bool:
        """At or above ``threshold`` (compared to :data:`AUC_DECIMALS` decimals), as a mean over at least
        ``min_seeds`` seeds."""
        return self.mean is not None and len(self.seeds) >= min_seeds and points_side(self.mean, threshold) >= 0

    def __str__(self) -> str:
        return self.text()

    def text(self, threshold: float | None = None) -> str:
        """``"+1.2 (3 seeds)"``, the mean as :func:`signed_points` writes it against ``threshold``."""
        if self.mean is None:
            return "- (no common seed)"
        return f"{signed_points(self.mean, threshold)} ({seed_count(len(self.seeds))})"


def points_side(value: float, threshold: float) -> int:
    """-1, 0 or 1: ``value`` below, on or above ``threshold`` (AUC points), compared to :data:`AUC_DECIMALS`
    decimals so that float rounding does not decide."""
    difference = round(value - threshold, AUC_DECIMALS)
    return (difference > 0) - (difference < 0)


def signed_points(value: float, threshold: float | None = None) -> str:
    """``value`` (AUC points) as ``"+1.2"``; with as many more decimals (up to :data:`AUC_DECIMALS`) as keep a
    value off ``threshold`` that one decimal would round onto it and so hide which side of it the value lies
    (4.996 against a margin of 5 reads ``"+4.996"``); a value equal to it to that precision reads as it."""
    if threshold is None:
        return f"{value:+.1f}"
    if points_side(value, threshold) == 0:
        return f"{threshold:+.1f}"
    digits = 1
    while digits < AUC_DECIMALS and round(value, digits) == threshold:
        digits += 1
    return f"{value:+.{digits}f}"


def paired_gap(row: dict[int, float], reference: dict[int, float]) -> PairedGap:
    """Mean of ``row[seed] - reference[seed]`` over the seeds that both have (``{seed: AUC}``)."""
    seeds = tuple(sorted(set(row) & set(reference)))
    return PairedGap(seeds, statistics.mean(row[s] - reference[s] for s in seeds) if seeds else None)


def _delta(records: list[dict[str, Any]], ref_records: list[dict[str, Any]], split: str, is_reference: bool) -> str:
    """:func:`paired_gap` of ``records`` over ``ref_records`` on ``split`` (``test`` or a held-out one), formatted: a
    one-seed row is compared with the reference's run of the same seed."""
    gap = paired_gap({r["seed"]: r[split]["auc"] for r in records if split in r},
                     {r["seed"]: r[split]["auc"] for r in ref_records if split in r})
    if is_reference or gap.mean is None:
        return "-"
    return f"{gap.mean:+.1f}"


def reference_variant(study: str) -> Variant:
    """The row the ΔAUC columns compare with: the baseline where the study has one (its first row), else the full
    model (its last row)."""
    variants = get_study(study)
    return variants[0] if variants[0].script == "ostrack" else variants[-1]


def study_table(study: str, budget: Budget = Budget()) -> str:
    """Markdown table: per variant the test scores (mean ± std over seeds), ΔAUC to the reference row (same
    seeds), the held-out AUC and its ΔAUC (and the same on ``holdout_invert`` where a run of the study has it),
    the seeds, the chosen epochs and the paper's numbers."""
    reference = reference_variant(study)
    ref_records = load_records(reference, budget)
    by_variant = [(variant, load_records(variant, budget)) for variant in get_study(study)]
    held_out = [split for split in HOLDOUT_RUN_IDS
                if split == "holdout" or any(split in r for _, records in by_variant for r in records)]
    rows = []
    for variant, records in by_variant:
        cells = [variant.label]
        for key in METRICS:
            cells.append(_mean_std([r["test"][key] for r in records]))
        cells.append(_delta(records, ref_records, "test", variant is reference))
        for split in held_out:
            cells.append(_mean_std([r[split]["auc"] for r in records if split in r]))
            cells.append(_delta(records, ref_records, split, variant is reference))
        cells.append(",".join(str(r["seed"]) for r in records) or "-")
        cells.append(",".join(str(r["chosen_epoch"]) for r in records) or "-")
        cells.append(" / ".join(f"{v:.1f}" for v in variant.paper) if variant.paper else "-")
        rows.append(cells)
    header = ["variant", "AUC", "P", "P_norm", "SA", f"ΔAUC vs {reference.label} (same seeds)",
              *[name for split in held_out for name in HOLDOUT_COLUMNS[split]], "seeds", "epochs",
              "paper AUC / P / P_norm / SA"]
    return markdown_table(header, rows)


def _per_seed(values: dict[int, float]) -> str:
    """``"66.4, 65.8, 58.3; 63.5"``: the values in seed order, then their mean when there are several."""
    if not values:
        return "-"
    listed = ", ".join(f"{values[seed]:.1f}" for seed in sorted(values))
    return listed if len(values) == 1 else f"{listed}; {statistics.mean(values.values()):.1f}"


def rule_aucs(record: dict[str, Any], rule: str | None) -> dict[str, float]:
    """AUC per split (``val``, ``test``, ``holdout``; ``holdout_invert`` for the default rule) of ``record`` decoded
    with the rule named ``rule``; ``None`` is the default rule, whose val AUC is the study's own val pass of the
    chosen epoch."""
    if rule is None:
        aucs = {"val": record["val_auc"][str(record["chosen_epoch"])], "test": record["test"]["auc"]}
        aucs.update({split: record[split]["auc"] for split in HOLDOUT_RUN_IDS if split in record})
        return aucs
    scored = record.get("rules", {}).get(rule, {})
    return {split: scored[split]["auc"] for split in RULE_SPLITS if split in scored}


def aucs_by_split(records: list[dict[str, Any]], rule: str | None) -> dict[str, dict[int, float]]:
    """``{split: {seed: AUC}}`` of ``records`` decoded with ``rule`` (see :func:`rule_aucs`); every split of
    :data:`RULE_SPLITS` is a key, ``holdout_invert`` only where a record has it."""
    table: dict[str, dict[int, float]] = {split: {} for split in RULE_SPLITS}
    for record in records:
        for split, auc in rule_aucs(record, rule).items():
            table.setdefault(split, {})[record["seed"]] = auc
    return table


def rules_table(study: str, budget: Budget = Budget()) -> str | None:
    """Markdown table of the decoding rules scored for the runs of ``study`` (None when no run has any): per
    variant and rule the checkpoint epoch and the val, test and held-out AUC of each seed and their mean, and
    which rule the val split chooses (the highest mean val AUC among the rules that track the chosen checkpoint
    and are scored for all of the variant's seeds; a tie keeps the default)."""
    rows = []
    for variant in get_study(study):
        records = load_records(variant, budget)
        names: list[str | None] = [None] + [name for name, rule in DECODING_RULES.items()
                                            if variant.script in rule.scripts
                                            and any(name in r.get("rules", {}) for r in records)]
        if len(names) == 1:
            continue
        by_split = {name: aucs_by_split(records, name) for name in names}
        seeds = {r["seed"] for r in records}
        complete = [name for name in names if set(by_split[name]["val"]) == seeds
                    and (name is None or DECODING_RULES[name].epoch == "chosen")]
        chosen = max(complete, key=lambda name: statistics.mean(by_split[name]["val"].values()))
        for name in names:
            rule = None if name is None else DECODING_RULES[name]
            epochs = [_rule_epoch(r, rule, r.get("rules", {}).get(name, {})) for r in records]
            cells = [_per_seed(by_split[name][split]) for split in RULE_SPLITS]
            rows.append([variant.label, DEFAULT_RULE_LABEL if rule is None else rule.label,
                         ",".join("-" if e is None else str(e) for e in epochs), *cells,
                         "yes" if name == chosen else ""])
    if not rows:
        return None
    header = ["variant", "decoding", "epochs", "val AUC (per seed; mean)", "test AUC (per seed; mean)",
              "held-out AUC (per seed; mean)", "chosen on val"]
    return markdown_table(header, rows)


def _plot_curves(ax, curves: list[tuple[str, dict[str, float]]], colors: dict[str, str]) -> None:
    """One line per ``(label, {epoch: AUC})``, in the colour ``colors[label]``."""
    for label, curve in curves:
        epochs = sorted(int(e) for e in curve)
        ax.plot(epochs, [curve[str(e)] for e in epochs], marker="o", label=label, color=colors[label])
    ax.set_xlabel("epoch")
    ax.set_ylabel("val AUC (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def val_curve_figure(study: str, budget: Budget = Budget()) -> Figure:
    """Val AUC over training epochs of every run of ``study``; beside it, where runs were scored with the
    ``large_val`` rule, their curves on the larger val benchmark. A run has the same colour in both panels."""
    runs = [(f"{variant.label}, seed {record['seed']}", record)
            for variant in get_study(study) for record in load_records(variant, budget)]
    colors = {label: f"C{index % 10}" for index, (label, _) in enumerate(runs)}
    large = [(label, record["rules"]["large_val"]) for label, record in runs if large_val_curve(record) is not None]
    fig = Figure(figsize=(14, 4.5) if large else (7, 4.5))
    axes = fig.subplots(1, 2 if large else 1, squeeze=False)[0]
    _plot_curves(axes[0], [(label, record["val_auc"]) for label, record in runs], colors)
    axes[0].set_title(f"study {study}: val AUC during training")
    if large:
        sizes = ", ".join(sorted({f"{e['large_val']['root']} ({e['large_val']['sequences']} sequences)"
                                  for _, e in large}))
        _plot_curves(axes[1], [(label, entry["large_val_auc"]) for label, entry in large], colors)
        axes[1].set_title(f"the same checkpoints on {sizes}", fontsize=9)
    return fig


def _described_sets(records: list[dict[str, Any]], split: str) -> str:
    """``"`root` (n sequences), ..."`` of the benchmarks that ``records`` scored ``split`` on ("" if none)."""
    sets = sorted({(r[split]["root"], r[split]["sequences"]) for r in records if split in r})
    return ", ".join(f"`{root}` ({count} sequences)" for root, count in sets)


def _holdout_note(records: list[dict[str, Any]]) -> str:
    described, inverted = _described_sets(records, "holdout"), _described_sets(records, "holdout_invert")
    notes = [] if described or inverted else ["No run was scored on a held-out set (`--holdout`)."]
    if described:
        notes.append(f"Held-out: the chosen checkpoint tracked once on the test split of {described}; nothing "
                     "chosen on it.")
    if inverted:
        notes.append(f"Invert crossovers: the chosen checkpoint tracked once on {inverted}, the held-out sequences "
                     "with every crossover inverted (`make_synthetic.py --crossover invert`, docs/synthetic.md).")
    return " ".join(notes)


def write_tables(study: str, budget: Budget = Budget()) -> Path:
    """Write ``docs/results/<study><suffix>.md`` and ``..._val_auc.png`` from the run records of ``budget``."""
    records = [r for v in get_study(study) for r in load_records(v, budget)]
    name = f"{study}{budget.suffix}"
    budgets = sorted({tuple(sorted(r["budget"].items())) for r in records})
    wall = sum(r["wall_time_s"]["train"] + r["wall_time_s"]["evaluate"] + r.get("holdout", {}).get("wall_time_s", 0.0)
               for r in records)
    command = f"python tracking/reproduce.py --study {study}" + (
        "" if not budget.suffix else f" --epochs {budget.epochs} --samples_per_epoch {budget.samples_per_epoch} "
                                     f"--eval_every {budget.eval_every}")
    table = study_table(study, budget)
    runs_line = (f"Budgets: {[dict(b) for b in budgets]}; {len(records)} runs, {wall / 60:.0f} min of wall time "
                 "(training and evaluation) on the machine that ran them.")
    lines = [f"# Study `{study}` (generated by `{command}`)", "",
             "Synthetic benchmark `data/synth_ir` (seed 0, train 40 / val 8 / test 20 sequences of 150 frames); "
             "epoch chosen by val AUC, test split scored once. Scores in percent, mean ± std over seeds. "
             f"{_holdout_note(records)}", "",
             table, "", runs_line, "",
             f"![val AUC]({name}_val_auc.png)", ""]
    rules = rules_table(study, budget)
    if rules is not None:
        lines += ["## Decoding rules", "",
                  "Each run's chosen checkpoint (the last one for `last_epoch`, the best one on the larger val "
                  "benchmark for `large_val`) tracked once with each test-time rule (`--rules`); the val column "
                  "is the val split of `data/synth_ir` for every rule. Per variant, the rule with the highest "
                  "mean val AUC over its seeds is marked as chosen on val (a tie keeps the default; another "
                  "checkpoint's val AUC is never above the chosen one's, so `last_epoch` and `large_val` are "
                  "references, not candidates).", "", rules, ""]
    path = RESULTS_DIR / f"{name}.md"
    atomic_write_text(path, "\n".join(lines))
    save_figure(val_curve_figure(study, budget), RESULTS_DIR / f"{name}_val_auc.png")
    sync_table_copy(RESULTS_DIR.parent / "results.md", name, [table, "", runs_line])
    return path


def sync_table_copy(doc: Path, name: str, block: list[str]) -> None:
    """Replace the copy of the study table ``name`` in ``doc`` (docs/results.md) with ``block`` (the table, a blank
    line and its ``Budgets:`` line): the lines from the first table row after the line ``Generated in
    `docs/results/<name>.md` ...`` to the next ``Budgets:`` line. A doc without such a line is left as it is.

    Raises:
        DataError: between the two lines stands something other than a table (names the doc and the line).
    """
    if not doc.is_file():
        return
    lines = doc.read_text().split("\n")
    marker = f"Generated in `docs/results/{name}.md`"
    start = next((i for i, line in enumerate(lines) if line.startswith(marker)), None)
    if start is None:
        return
    first = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("|")), None)
    last = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("Budgets:")), None)
    if first is None or last is None or last < first:
        raise DataError(f"{doc}:{start + 1}: no table and Budgets line after the line naming {name}.md")
    stray = next((i for i in range(first, last) if lines[i].strip() and not lines[i].startswith("|")), None)
    if stray is not None:
        raise DataError(f"{doc}:{stray + 1}: text inside the copy of the table of {name}.md")
    updated = lines[:first] + "\n".join(block).split("\n") + lines[last + 1:]
    if updated != lines:
        atomic_write_text(doc, "\n".join(updated))


def seed_agreement(seed: int, budget: Budget = Budget()) -> str:
    """Markdown: for every variant of every study whose run of ``seed`` was scored on both the test split and the
    held-out set, the two AUCs; then their Pearson correlation over those runs and the held-out band of the
    variants other than OSTrack (at any search factor; mean ± std, range). Tells whether one seed's ranking on
    the test split carries over to fresh sequences."""
    variants = {v.name: v for study in STUDIES.values() for v in study}
    runs = [(variant, record) for variant in variants.values() for record in load_records(variant, budget)
            if record["seed"] == seed and "holdout" in record]
    if len(runs) < 3:
        raise ConfigError(f"seed {seed}: {len(runs)} runs scored on the held-out set, at least 3 needed "
                          "(run a study with --holdout)")
    test = [r["test"]["auc"] for _, r in runs]
    held_out = [r["holdout"]["auc"] for _, r in runs]
    table = markdown_table(["variant", "test AUC", "held-out AUC"],
                           [[v.label, f"{t:.1f}", f"{h:.1f}"] for (v, _), t, h in zip(runs, test, held_out)])
    band = [h for (v, _), h in zip(runs, held_out) if v.script != "ostrack"]
    return "\n".join([table, "", f"{len(runs)} runs of seed {seed}: Pearson r(test AUC, held-out AUC) = "
                       f"{statistics.correlation(test, held_out):.2f}; held-out AUC of the {len(band)} runs other "
                       f"than OSTrack: {_mean_std(band)} (range {min(band):.1f} to {max(band):.1f})."])
