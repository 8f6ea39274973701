"""The study's settings and its run records: the training :class:`Budget`, the test-time decoding rules
(:class:`DecodingRule`), the splits a run is scored on, and reading the committed records
``docs/results/runs/<variant>__seed<k><budget suffix>.json`` that lib/study/reproduce.py writes and
lib/study/tables.py, bar.py and bootstrap.py read.

:func:`results_dir` is ``docs/results``, or the folder that the environment variable ``CMRTRACK_RESULTS_DIR``
names (tests point it elsewhere; the worker processes of a parallel study inherit it).
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal, Sequence

from lib.registry import REPO_ROOT
from lib.study.studies import Variant
from lib.synthetic.target import DEFAULT_CROSSOVER
from lib.test.analysis.report import METRICS
from lib.utils.errors import ConfigError, DataError

RESULTS_DIR_VARIABLE = "CMRTRACK_RESULTS_DIR"  # see the module docstring
SEQUENCE_AUC = "sequence_auc"  # the key of a split's per-sequence AUCs in a record (lib.study.reproduce.score_results)
AUC_DECIMALS = 9  # AUCs and their means are compared rounded to this many decimals: equal sums in another order tie
# Results folders ``<config>_<run id>/`` of a run's passes, in three bands that never overlap: the val pass of
# epoch e (1 <= e <= MAX_EPOCHS) in <config>_<e>/, the larger val benchmark's pass of epoch e in
# <config>_<LARGE_VAL_RUN_ID + e>/, and every other pass (held-out sets, decoding rules, lib.study.oracle's modes)
# at a fixed id from PASS_RUN_ID_BASE on.
MAX_EPOCHS = 999
LARGE_VAL_RUN_ID = 1000
PASS_RUN_ID_BASE = 2000
HOLDOUT_RUN_ID = PASS_RUN_ID_BASE + 60
LAST_EPOCH_RUN_ID = PASS_RUN_ID_BASE + 74  # the last_epoch rule's test pass; its held-out pass is the id after
HOLDOUT_INVERT_RUN_ID = PASS_RUN_ID_BASE + 82
# Held-out benchmarks that the chosen checkpoint of a run is tracked on once (``split`` -> results folder run id).
HOLDOUT_RUN_IDS = {"holdout": HOLDOUT_RUN_ID, "holdout_invert": HOLDOUT_INVERT_RUN_ID}
HoldoutSplit = Literal["holdout", "holdout_invert"]
# The splits whose result folders lib.study.reproduce.results_folder finds, their names, their benchmarks' crossovers.
ScoredSplit = Literal["test", "holdout", "holdout_invert"]
SPLIT_NAMES = {"test": "test split", "holdout": "held-out set", "holdout_invert": "held-out set, invert crossovers"}
SPLIT_CROSSOVER = {"test": DEFAULT_CROSSOVER, "holdout": DEFAULT_CROSSOVER, "holdout_invert": "invert"}


@dataclass(frozen=True)
class DecodingRule:
    """A test-time rule, tried on val as a model choice: ``options`` override TEST.* keys of the trackers of
    ``scripts``; ``epoch`` says which checkpoint it tracks: the one chosen on the val split (``"chosen"``), the last
    one (``"last"``, OSTrack's ``TEST.EPOCH`` convention) or the one with the best AUC on the val split of a larger
    val benchmark (``"large_val"``; every evaluated epoch is tracked there). A rule with options tracks val and
    test into ``<config>_<run_id>/`` and the held-out set into ``<config>_<run_id + 1>/``; a rule without options
    reuses the passes that tracked its checkpoint already (lib.study.reproduce's ``_results_run_ids``)."""

    name: str
    label: str
    options: tuple[str, ...]
    scripts: tuple[str, ...]
    run_id: int
    epoch: Literal["chosen", "last", "large_val"] = "chosen"


DECODING_RULES = {rule.name: rule for rule in (
    DecodingRule("no_window", "no Hann window", ("TEST.WINDOW=False",), ("ostrack", "cmrtrack"), PASS_RUN_ID_BASE + 70),
    DecodingRule("window_on_appearance", "window on S_t only, motion correction unwindowed",
                 ("TEST.WINDOW_ON=appearance",), ("cmrtrack",), PASS_RUN_ID_BASE + 72),
    DecodingRule("last_epoch", "last checkpoint instead of the val-chosen one, default decoding", (),
                 ("ostrack", "cmrtrack"), LAST_EPOCH_RUN_ID, epoch="last"),
    DecodingRule("large_val", "checkpoint chosen on the larger val benchmark (--large_val), default decoding", (),
                 ("ostrack", "cmrtrack"), PASS_RUN_ID_BASE + 76, epoch="large_val"),
    DecodingRule("reliability_one", "r_t = 1 in the fusion instead of the reliability MLP's output",
                 ("TEST.RELIABILITY=one",), ("cmrtrack",), PASS_RUN_ID_BASE + 78),
)}

DEFAULT_RULE_LABEL = "Hann window on the decoded map (default)"
RULE_SPLITS = ("val", "test", "holdout")


@dataclass(frozen=True)
class Budget:
    """Training budget of every run: ``epochs`` x ``samples_per_epoch``; a checkpoint and a val evaluation every
    ``eval_every`` epochs (and after the last).

    Raises:
        ConfigError: a number is below 1, or ``epochs`` is above :data:`MAX_EPOCHS` (the val passes' results
            folders would run into the larger val benchmark's).
    """

    epochs: int = 12
    samples_per_epoch: int = 2048
    eval_every: int = 2

    def __post_init__(self) -> None:
        if min(self.epochs, self.samples_per_epoch, self.eval_every) < 1:
            raise ConfigError(f"budget '{self.name}': epochs, samples per epoch and eval_every must each be >= 1")
        if self.epochs > MAX_EPOCHS:
            raise ConfigError(f"budget '{self.name}': at most {MAX_EPOCHS} epochs")

    def options(self) -> tuple[str, ...]:
        return (f"TRAIN.EPOCH={self.epochs}", f"DATA.TRAIN.SAMPLE_PER_EPOCH={self.samples_per_epoch}",
                f"TRAIN.SAVE_INTERVAL={self.eval_every}", f"TRAIN.VAL_EPOCH_INTERVAL={self.eval_every}")

    def eval_epochs(self) -> list[int]:
        return sorted(set(range(self.eval_every, self.epochs + 1, self.eval_every)) | {self.epochs})

    @property
    def name(self) -> str:
        """``"<epochs>x<samples>v<eval_every>"``, e.g. ``"24x2048v2"`` (lib.study.cli.parse_budget reads it)."""
        return f"{self.epochs}x{self.samples_per_epoch}v{self.eval_every}"

    @property
    def suffix(self) -> str:
        """``""`` for the default budget, else ``"__<epochs>x<samples>v<eval_every>"``: runs and tables of another
        budget are kept apart from the default study's."""
        if self == Budget():
            return ""
        return f"__{self.name}"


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
        ConfigError: an unknown name, ``default`` where ``allow_default`` is False, or a name given twice.
    """
    known = (["default"] if allow_default else []) + list(DECODING_RULES)
    names = [item.strip() for item in text.split(",") if item.strip()]
    for name in names:
        if name not in known:
            raise ConfigError(f"--rules: unknown rule {name!r} (known: {', '.join(known)})")
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ConfigError(f"--rules: {', '.join(repeated)} given more than once in {text!r}")
    return [None if name == "default" else DECODING_RULES[name] for name in names]


def results_dir() -> Path:
    """The folder of the study's tables and of ``runs/``, the run records (see the module docstring)."""
    return Path(os.environ.get(RESULTS_DIR_VARIABLE) or REPO_ROOT / "docs" / "results")


def large_val_curve(record: dict[str, Any]) -> dict[str, float] | None:
    """``{epoch: AUC}`` of ``record``'s checkpoints on the larger val benchmark (the ``large_val`` rule), or None
    where the run was not tracked there."""
    return record.get("rules", {}).get("large_val", {}).get("large_val_auc")


def record_path(variant: Variant, seed: int, budget: Budget = Budget()) -> Path:
    """``docs/results/runs/<variant>__seed<k><budget suffix>.json``, the record of one run."""
    return results_dir() / "runs" / f"{variant.name}__seed{seed}{budget.suffix}.json"


def rule_epoch(record: dict[str, Any], rule: DecodingRule | None, scored: dict[str, Any]) -> int | None:
    """The checkpoint epoch that ``rule`` (``None``: the default) tracks for ``record``; ``scored`` is the rule's
    entry in the record. ``None`` for a ``large_val`` rule not yet scored."""
    if rule is None or rule.epoch == "chosen":
        return record["chosen_epoch"]
    if rule.epoch == "last":
        return record["budget"]["epochs"]
    return scored.get("epoch")


RECORD_FIELDS: dict[str, type] = {
    "variant": dict, "budget": dict, "seed": int, "chosen_epoch": int, "val_auc": dict, "test": dict}
"""The keys every run record has, with their JSON types, which the tables, the bar and the bootstrap read."""


def read_record(path: Path) -> dict[str, Any]:
    """The run record at ``path``.

    Raises:
        DataError: naming the file, when it is not a JSON object with the keys and types of :data:`RECORD_FIELDS`
            and the scores that :func:`_check_scores` names.
    """
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataError(f"{path}: not a readable run record ({err})") from err
    if not isinstance(record, dict):
        raise DataError(f"{path}: not a run record (a JSON object)")
    for key, kind in RECORD_FIELDS.items():
        if not isinstance(record.get(key), kind) or isinstance(record.get(key), bool):
            raise DataError(f"{path}: not a run record ('{key}' missing or not a JSON {kind.__name__})")
    _check_scores(path, record)
    return record


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_scores(path: Path, record: dict[str, Any]) -> None:
    """DataError naming ``path`` unless ``record``'s budget has :class:`Budget`'s fields as integers, its val curve
    holds the chosen epoch, its test scores have every metric of the protocol (lib.test.analysis.report) and each
    held-out split it has a numeric AUC."""
    budget = record["budget"]
    if set(budget) != set(Budget.__dataclass_fields__) or not all(isinstance(v, int) for v in budget.values()):
        raise DataError(f"{path}: not a run record ('budget' is not {{{', '.join(Budget.__dataclass_fields__)}}} "
                        f"as integers: {budget})")
    if not _is_number(record["val_auc"].get(str(record["chosen_epoch"]))):
        raise DataError(f"{path}: not a run record ('val_auc' has no number for its 'chosen_epoch' "
                        f"{record['chosen_epoch']})")
    for metric in METRICS:
        if not _is_number(record["test"].get(metric)):
            raise DataError(f"{path}: not a run record ('test' has no numeric {metric!r})")
    for split in HOLDOUT_RUN_IDS:
        if split in record and not (isinstance(record[split], dict) and _is_number(record[split].get("auc"))):
            raise DataError(f"{path}: not a run record ({split!r} has no numeric 'auc')")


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
    for path in sorted((results_dir() / "runs").glob(f"{variant.name}__seed*.json")):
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
        raise ConfigError(f"{variant.name}: no record with budget {budget.name} in {results_dir() / 'runs'}")
    missing = sorted(set(seeds) - set(records))
    if missing:
        raise ConfigError(f"{variant.name}: no record with budget {budget.name} for seed "
                          f"{', '.join(map(str, missing))} in {results_dir() / 'runs'}")
    return {seed: records[seed] for seed in sorted(set(seeds) if seeds else set(records))}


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
