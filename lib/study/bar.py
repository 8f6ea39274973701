"""The study's bar (issue 6), checked from the committed run records, so that a fresh clone can recheck it.

The bar, on the synthetic test split with one training budget for every row: CMRTrack at least ``margin`` (5)
AUC points above the OSTrack baseline as a mean over at least ``min_seeds`` (3) seeds, the full model above
``no_counterfactual``, both above the baseline, and the baseline's val AUC no longer improving at that budget.
Every difference is paired by seed: a row pair is compared on the seeds that both rows have a record of, scored
with the same checkpoint rule on the same split. "No longer improving" is measured on each baseline run's val
curve (one AUC per evaluated epoch): the best val AUC of the last third of the evaluations may exceed the best one
before them by at most ``tolerance`` AUC points. Where every baseline run was also tracked on the larger val
benchmark (the ``large_val`` rule), its curve decides, since the study's 8 val sequences move by several points
between neighbouring checkpoints; the study's own curve is reported beside it.
"""
from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any, Sequence

from lib.study.reproduce import DEFAULT_RULE_LABEL, DECODING_RULES, Budget, load_records, rule_aucs
from lib.study.studies import BAR_ROWS, Variant
from lib.test.analysis.report import markdown_table
from lib.utils.errors import ConfigError

SPLIT_LABELS = {"test": "test split (the bar's)", "holdout": "held-out set"}


@dataclass(frozen=True)
class PairedGap:
    """Mean over ``seeds`` of (AUC of one row - AUC of another), both scored on one split with one rule."""

    seeds: tuple[int, ...]
    mean: float | None  # None without a common seed

    def above(self, threshold: float, min_seeds: int = 1) -> bool:
        return self.mean is not None and len(self.seeds) >= min_seeds and self.mean > threshold

    def __str__(self) -> str:
        if self.mean is None:
            return "- (no common seed)"
        return f"{self.mean:+.1f} ({len(self.seeds)} seeds)"


def plateau_gain(val_auc: dict[str, float]) -> float:
    """``val_auc`` maps epoch (as a string, as in the records) -> val AUC. Returns the best AUC of the last third
    of the evaluations (at least one) minus the best one before them; positive while the curve still rises.

    Raises:
        ConfigError: fewer than two evaluations.
    """
    curve = [val_auc[key] for key in sorted(val_auc, key=int)]
    if len(curve) < 2:
        raise ConfigError(f"a val curve needs two evaluations to show a plateau, got {len(curve)}")
    tail = max(1, len(curve) // 3)
    return max(curve[-tail:]) - max(curve[:-tail])


def _aucs(records: Sequence[dict[str, Any]], rule: str | None, split: str) -> dict[int, float]:
    """``{seed: AUC}`` of the records scored on ``split`` with ``rule`` (None: the study's default)."""
    scored = {}
    for record in records:
        aucs = rule_aucs(record, rule)
        if split in aucs:
            scored[record["seed"]] = aucs[split]
    return scored


def paired_gap(row: dict[int, float], reference: dict[int, float]) -> PairedGap:
    """Mean of ``row[seed] - reference[seed]`` over the seeds that both have."""
    seeds = tuple(sorted(set(row) & set(reference)))
    return PairedGap(seeds, statistics.mean(row[s] - reference[s] for s in seeds) if seeds else None)


@dataclass(frozen=True)
class BarCheck:
    """The bar's conditions for one setting (search factor), checkpoint rule and split."""

    setting: str
    rule: str | None
    split: str
    full_vs_baseline: PairedGap
    full_vs_ablation: PairedGap
    ablation_vs_baseline: PairedGap
    plateau_gains: dict[int, float]  # baseline seed -> plateau_gain of the study's val curve
    large_val_gains: dict[int, float]  # the same on the larger val benchmark's curve, where it was tracked
    margin: float
    min_seeds: int
    tolerance: float

    @property
    def deciding_gains(self) -> dict[int, float]:
        """The plateau gains that decide: the larger val benchmark's where the baseline runs of the first
        comparison all have one, else the study's val split's."""
        used = self.full_vs_baseline.seeds
        return self.large_val_gains if used and set(used) <= set(self.large_val_gains) else self.plateau_gains

    @property
    def conditions(self) -> dict[str, bool]:
        """Each condition of the bar -> whether it holds; the plateau is asked of the baseline runs that the
        first comparison uses."""
        used = self.full_vs_baseline.seeds
        gains = self.deciding_gains
        return {
            f"+{self.margin:g} over >= {self.min_seeds} seeds":
                self.full_vs_baseline.mean is not None and len(used) >= self.min_seeds
                and self.full_vs_baseline.mean >= self.margin,
            "above w/o cf": self.full_vs_ablation.above(0.0),
            "both above the baseline": self.full_vs_baseline.above(0.0) and self.ablation_vs_baseline.above(0.0),
            "plateau": bool(used) and all(gains[s] <= self.tolerance for s in used),
        }

    @property
    def met(self) -> bool:
        return all(self.conditions.values())


def check_bar(setting: str, rows: tuple[Variant, Variant, Variant], budget: Budget, rule: str | None, split: str,
              margin: float = 5.0, min_seeds: int = 3, tolerance: float = 1.0) -> BarCheck | None:
    """The bar for ``rows`` = (baseline, ``no_counterfactual``, full model) trained with ``budget``, their
    records scored with ``rule`` on ``split`` (``test`` or ``holdout``); None when no two rows share a seed."""
    records = [load_records(variant, budget) for variant in rows]
    baseline, ablation, full = (_aucs(r, rule, split) for r in records)
    gaps = paired_gap(full, baseline), paired_gap(full, ablation), paired_gap(ablation, baseline)
    if all(gap.mean is None for gap in gaps):
        return None
    plateau = {record["seed"]: plateau_gain(record["val_auc"]) for record in records[0]}
    large = {record["seed"]: plateau_gain(record["rules"]["large_val"]["large_val_auc"]) for record in records[0]
             if "large_val_auc" in record.get("rules", {}).get("large_val", {})}
    return BarCheck(setting, rule, split, *gaps, plateau, large, margin, min_seeds, tolerance)


def _gains(gains: dict[int, float]) -> str:
    return ", ".join(f"{gains[seed]:+.1f}" for seed in sorted(gains)) or "-"


def _plateau_row(check: BarCheck) -> list[str]:
    curve = "larger val benchmark" if check.deciding_gains is check.large_val_gains else "study's val split"
    holds = all(gain <= check.tolerance for gain in check.deciding_gains.values())
    return [check.setting, ",".join(map(str, sorted(check.plateau_gains))), _gains(check.plateau_gains),
            _gains(check.large_val_gains), f"{'yes' if holds else 'no'} ({curve})"]


def bar_table(budget: Budget, rules: Sequence[str | None] = (None,), margin: float = 5.0, min_seeds: int = 3,
              tolerance: float = 1.0) -> str:
    """Markdown, two tables: per setting of :data:`BAR_ROWS` with records of ``budget`` the baseline's plateau
    gains; per setting, rule and split the three paired gaps and which of the bar's conditions fail.

    Raises:
        ConfigError: an unknown rule name, or no setting has two rows with a common seed at this budget.
    """
    for rule in rules:
        if rule is not None and rule not in DECODING_RULES:
            raise ConfigError(f"--rules: unknown rule {rule!r} (known: default, {', '.join(DECODING_RULES)})")
    plateaus: dict[str, list[str]] = {}
    table = []
    for setting, rows in BAR_ROWS.items():
        for rule in rules:
            for split in SPLIT_LABELS:
                check = check_bar(setting, rows, budget, rule, split, margin, min_seeds, tolerance)
                if check is None:
                    continue
                plateaus.setdefault(setting, _plateau_row(check))
                failed = [name for name, holds in check.conditions.items() if not holds]
                table.append([setting, DEFAULT_RULE_LABEL if rule is None else DECODING_RULES[rule].label,
                              SPLIT_LABELS[split], str(check.full_vs_baseline), str(check.full_vs_ablation),
                              str(check.ablation_vs_baseline), "yes" if check.met else "no: " + "; ".join(failed)])
    if not table:
        raise ConfigError(f"no records with budget {budget.epochs} epochs x {budget.samples_per_epoch} samples "
                          f"(eval every {budget.eval_every}) for two rows of any bar setting")
    plateau_header = ["setting", "baseline seeds", "val gain of the last third, study's val split",
                      "the same on the larger val benchmark", f"plateau (every gain <= {tolerance:g})"]
    header = ["setting", "checkpoint and decoding", "split", "CMRTrack - baseline", "CMRTrack - w/o cf",
              "w/o cf - baseline", "bar met"]
    return "\n\n".join([markdown_table(plateau_header, list(plateaus.values())), markdown_table(header, table)])
