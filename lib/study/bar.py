"""The study's bar (issue 6), checked from the committed run records, so that a fresh clone can recheck it.

The bar, on the synthetic test split with one training budget for every row: CMRTrack at least ``margin`` (5)
AUC points above the OSTrack baseline as a mean over at least ``min_seeds`` (3) seeds, the full model above
``no_counterfactual``, both above the baseline (the issue lets ablation rows use fewer seeds, so these two need one
common seed), and the baseline's val AUC no longer improving at that budget.

Every difference is paired by seed: a pair of rows is compared on the seeds that both have a record of, scored
with the same checkpoint rule on the same split, in AUC points. "No longer improving" belongs to the baseline's
training, not to a rule or split: for every baseline record of the budget, the best val AUC of the last third of
its evaluations (``len // 3``, at least one) may exceed the best one before them by at most ``tolerance`` points.
Where every baseline record was also tracked on the larger val benchmark (the ``large_val`` rule), those curves
decide, since the study's 8 val sequences move by several points between neighbouring checkpoints; the study's
own curves are reported beside them.

Each run's cosine schedule is scaled to its budget, so a curve's last third is always its low-rate end.
:func:`budget_table` therefore also compares budgets with each other: the AUC of each row's last checkpoint per
budget, paired by seed with the budget before it (a view beside the bar, not one of its conditions).
"""
from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any, Sequence

from lib.study.records import (DEFAULT_RULE_LABEL, Budget, DecodingRule, aucs_by_split, large_val_curve, load_records,
                               record_path, rule_aucs)
from lib.study.studies import BAR_ROWS, Variant
from lib.study.tables import PairedGap, paired_gap, points_side, seed_count, signed_points
from lib.test.analysis.report import markdown_table
from lib.utils.errors import ConfigError

SPLIT_LABELS = {"test": "test split (the bar's)", "holdout": "held-out set"}


def plateau_gain(val_auc: dict[str, float]) -> float:
    """``val_auc`` maps epoch (as a string, as in the records) -> val AUC. Returns the best AUC of the last third
    of the evaluations (``len // 3``, at least one) minus the best one before them: positive while it still rises.

    Raises:
        ConfigError: fewer than two evaluations.
    """
    curve = [val_auc[key] for key in sorted(val_auc, key=int)]
    if len(curve) < 2:
        raise ConfigError(f"a val curve needs two evaluations to show a plateau, got {len(curve)}")
    tail = max(1, len(curve) // 3)
    return max(curve[-tail:]) - max(curve[:-tail])


@dataclass(frozen=True)
class Plateau:
    """Whether the baseline's val AUC has stopped improving, over all its records of one budget."""

    gains: dict[int, float]  # seed -> plateau_gain of the study's val curve
    large_val_gains: dict[int, float]  # the same on the larger val benchmark, for the records tracked there
    tolerance: float

    @property
    def deciding(self) -> dict[int, float]:
        """seed -> the gain that decides it: the larger val benchmark's where the run was tracked there (more
        sequences, a steadier curve), else the study's val split's."""
        return {seed: self.large_val_gains.get(seed, gain) for seed, gain in self.gains.items()}

    @property
    def curve(self) -> str:
        """Which curves decide: ``"larger val benchmark"``, ``"study's val split"`` or, where only some runs were
        tracked on the larger benchmark, ``"larger val benchmark where tracked"``."""
        tracked = set(self.gains) & set(self.large_val_gains)
        if not tracked:
            return "study's val split"
        return "larger val benchmark" if tracked == set(self.gains) else "larger val benchmark where tracked"

    @property
    def holds(self) -> bool:
        """Every deciding gain at most ``tolerance``; False without any baseline record."""
        return bool(self.gains) and all(points_side(gain, self.tolerance) <= 0 for gain in self.deciding.values())


def baseline_plateau(baseline: Variant, records: Sequence[dict[str, Any]], budget: Budget,
                     tolerance: float) -> Plateau:
    """The :class:`Plateau` of ``records``, the baseline's runs with ``budget``.

    Raises:
        ConfigError: a record's val curve has fewer than two evaluations (names the record); the records' larger
            val curves come from benchmarks of different names or sizes.
    """
    gains: dict[int, float] = {}
    large: dict[int, float] = {}
    benchmarks: dict[int, tuple[str, int]] = {}
    for record in records:
        try:
            gains[record["seed"]] = plateau_gain(record["val_auc"])
            curve = large_val_curve(record)
            if curve is not None:
                large[record["seed"]] = plateau_gain(curve)
                source = record["rules"]["large_val"].get("large_val", {})
                if "root" in source:
                    benchmarks[record["seed"]] = source["root"], source.get("sequences")
        except ConfigError as err:
            raise ConfigError(f"{record_path(baseline, record['seed'], budget)}: {err}") from err
    if len(set(benchmarks.values())) > 1:
        found = ", ".join(f"seed {seed}: {root} ({count} sequences)" for seed, (root, count) in benchmarks.items())
        raise ConfigError(f"{baseline.name}: the larger val curves of one budget must come from one benchmark, got "
                          f"{found}")
    return Plateau(gains, large, tolerance)


@dataclass(frozen=True)
class BarCheck:
    """The bar's conditions for one setting (search factor), checkpoint rule (None: the study's default) and
    split."""

    setting: str
    rule: DecodingRule | None
    split: str
    full_vs_baseline: PairedGap
    full_vs_ablation: PairedGap
    ablation_vs_baseline: PairedGap
    plateau: Plateau
    margin: float
    min_seeds: int

    @property
    def conditions(self) -> dict[str, bool]:
        """Each condition of the bar -> whether it holds."""
        return {
            f"+{self.margin:g} over >= {self.min_seeds} seeds": self.full_vs_baseline.at_least(self.margin,
                                                                                               self.min_seeds),
            "above w/o cf": self.full_vs_ablation.above(0.0),
            "both above the baseline": self.full_vs_baseline.above(0.0) and self.ablation_vs_baseline.above(0.0),
            "plateau": self.plateau.holds,
        }

    @property
    def met(self) -> bool:
        return all(self.conditions.values())


def check_bar(setting: str, rows: tuple[Variant, Variant, Variant], budget: Budget,
              rules: Sequence[DecodingRule | None] = (None,), margin: float = 5.0, min_seeds: int = 3,
              tolerance: float = 1.0) -> list[BarCheck]:
    """The bar for ``rows`` = (baseline, ``no_counterfactual``, full model) trained with ``budget``, for each of
    ``rules`` and each split of :data:`SPLIT_LABELS`; a (rule, split) where no two rows share a seed is left out."""
    records = [load_records(variant, budget) for variant in rows]
    plateau = baseline_plateau(rows[0], records[0], budget, tolerance)
    checks = []
    for rule in rules:
        scored = [aucs_by_split(r, None if rule is None else rule.name) for r in records]
        for split in SPLIT_LABELS:
            baseline, ablation, full = (by_split[split] for by_split in scored)
            gaps = paired_gap(full, baseline), paired_gap(full, ablation), paired_gap(ablation, baseline)
            if any(gap.mean is not None for gap in gaps):
                checks.append(BarCheck(setting, rule, split, *gaps, plateau, margin, min_seeds))
    return checks


def _gains(gains: dict[int, float], tolerance: float) -> str:
    """The plateau gains by seed, each with the decimals that show its side of ``tolerance``."""
    return ", ".join(signed_points(gains[seed], tolerance) for seed in sorted(gains)) or "-"


def _check_rules(rules: Sequence[DecodingRule | None]) -> None:
    if not rules:
        raise ConfigError("--rules: give at least one rule")
    scripts = {variant.script for rows in BAR_ROWS.values() for variant in rows}
    for rule in rules:
        if rule is not None and not scripts <= set(rule.scripts):
            raise ConfigError(f"--rules: {rule.name!r} applies to {', '.join(rule.scripts)} only, not to every "
                              "row of the bar")


def bar_table(budget: Budget, rules: Sequence[DecodingRule | None] = (None,), margin: float = 5.0,
              min_seeds: int = 3, tolerance: float = 1.0) -> str:
    """Markdown, two tables for the settings of :data:`BAR_ROWS` with records of ``budget``: per setting the
    baseline's plateau gains and verdict; per setting, rule and split the three paired gaps and which of the
    bar's conditions fail; then a line naming the rules of ``rules`` that no setting has scores of.

    Raises:
        ConfigError: no rule, a rule that does not apply to every row, or no setting with two rows that share a
            seed at this budget.
    """
    _check_rules(rules)
    plateaus, table, scored_rules = [], [], set()
    for setting, rows in BAR_ROWS.items():
        checks = check_bar(setting, rows, budget, rules, margin, min_seeds, tolerance)
        if not checks:
            continue
        plateau = checks[0].plateau
        plateaus.append([setting, ",".join(map(str, sorted(plateau.gains))) or "-", _gains(plateau.gains, tolerance),
                         _gains(plateau.large_val_gains, tolerance),
                         f"{'yes' if plateau.holds else 'no'} ({plateau.curve})"])
        for check in checks:
            scored_rules.add(check.rule)
            failed = [name for name, holds in check.conditions.items() if not holds]
            table.append([setting, DEFAULT_RULE_LABEL if check.rule is None else check.rule.label,
                          SPLIT_LABELS[check.split], check.full_vs_baseline.text(margin),
                          check.full_vs_ablation.text(0.0), check.ablation_vs_baseline.text(0.0),
                          "yes" if check.met else "no: " + "; ".join(failed)])
    if not table:
        raise ConfigError(f"no records with budget {budget.epochs} epochs x {budget.samples_per_epoch} samples "
                          f"(eval every {budget.eval_every}) for two rows of any bar setting")
    plateau_header = ["setting", "baseline seeds", "val gain of the last third, study's val split",
                      "the same on the larger val benchmark", f"plateau (every gain <= {tolerance:g})"]
    header = ["setting", "checkpoint and decoding", "split", "CMRTrack - baseline", "CMRTrack - w/o cf",
              "w/o cf - baseline", "bar met"]
    parts = [markdown_table(plateau_header, plateaus), markdown_table(header, table)]
    unscored = [rule.name for rule in rules if rule is not None and rule not in scored_rules]
    if unscored:
        parts.append(f"Not scored at this budget for two rows of any setting: {', '.join(unscored)}.")
    return "\n\n".join(parts)


END_SPLITS = {"large_val": "larger val benchmark", "test": "test split", "holdout": "held-out set"}


def last_checkpoint_aucs(record: dict[str, Any]) -> dict[str, float]:
    """AUC of ``record``'s last checkpoint per split of :data:`END_SPLITS`, where it was scored: the larger val
    benchmark's curve at the last epoch, and the ``last_epoch`` rule's test and held-out scores."""
    aucs = {split: auc for split, auc in rule_aucs(record, "last_epoch").items() if split in END_SPLITS}
    curve = large_val_curve(record)
    last = str(record["budget"]["epochs"])
    if curve is not None and last in curve:
        aucs["large_val"] = curve[last]
    return aucs


def _mean_cell(aucs: dict[int, float]) -> str:
    if not aucs:
        return "-"
    return f"{statistics.mean(aucs.values()):.1f} ({seed_count(len(aucs))})"


def budget_table(variants: Sequence[Variant], budgets: Sequence[Budget]) -> str:
    """Markdown table: per variant and budget (in the order given) with records, the mean AUC of the last
    checkpoints on each split of :data:`END_SPLITS` and its paired gain over the variant's previous budget
    with records.

    Raises:
        ConfigError: fewer than two budgets, or no variant with a record of any of them.
    """
    if len(budgets) < 2:
        raise ConfigError(f"--budgets: give at least two budgets to compare, got {len(budgets)}")
    rows = []
    for variant in variants:
        previous: dict[str, dict[int, float]] | None = None
        for budget in budgets:
            records = load_records(variant, budget)
            if not records:
                continue
            aucs: dict[str, dict[int, float]] = {split: {} for split in END_SPLITS}
            for record in records:
                for split, auc in last_checkpoint_aucs(record).items():
                    aucs[split][record["seed"]] = auc
            cells = [cell for split in END_SPLITS for cell in
                     (_mean_cell(aucs[split]), "-" if previous is None else str(paired_gap(aucs[split],
                                                                                          previous[split])))]
            rows.append([variant.label, f"{budget.epochs} x {budget.samples_per_epoch}",
                         ",".join(str(record["seed"]) for record in records), *cells])
            previous = aucs
    if not rows:
        raise ConfigError("--budgets: no variant of the bar has a record of any of these budgets")
    header = ["variant", "budget (epochs x samples)", "seeds"]
    for label in END_SPLITS.values():
        header += [f"{label}, last checkpoint", "gain over the previous budget"]
    return markdown_table(header, rows)
