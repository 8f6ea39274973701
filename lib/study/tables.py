"""The study's tables and plots, built from the run records alone (lib/study/records.py): the study table
(test and held-out scores per variant, mean ± std over seeds, paired ΔAUC), the decoding rules table, the val
curves, and the copies of the tables in docs/results.md.
"""
from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from matplotlib.figure import Figure

from lib.study import records as run_records
from lib.study.pipeline import BENCHMARK_FRAMES, BENCHMARK_SPLITS, STUDY_BENCHMARK_SEED
from lib.study.records import (AUC_DECIMALS, DECODING_RULES, DEFAULT_RULE_LABEL, HOLDOUT_RUN_IDS, RULE_SPLITS, Budget,
                               aucs_by_split, large_val_curve, load_records, rule_epoch)
from lib.study.studies import STUDIES, Variant, get_study
from lib.test.analysis.plots import save_figure
from lib.test.analysis.report import METRICS, markdown_table
from lib.utils.errors import ConfigError, DataError
from lib.utils.io import atomic_write_text

HOLDOUT_COLUMNS = {"holdout": ("held-out AUC", "held-out ΔAUC"),
                   "holdout_invert": ("held-out AUC, invert crossovers", "its ΔAUC")}  # study table headers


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


def _per_seed(values: dict[int, float], seeds: Sequence[int]) -> str:
    """``"66.4, -, 58.3; 62.4"``: the value of each of ``seeds`` in order (``-`` for a seed without one), then the
    mean of the values when there are several; ``-`` without any."""
    if not values:
        return "-"
    listed = ", ".join("-" if seed not in values else f"{values[seed]:.1f}" for seed in seeds)
    return listed if len(values) == 1 else f"{listed}; {statistics.mean(values.values()):.1f}"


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
            epochs = [rule_epoch(r, rule, r.get("rules", {}).get(name, {}))
                      if name is None or name in r.get("rules", {}) else None for r in records]
            cells = [_per_seed(by_split[name][split], [r["seed"] for r in records]) for split in RULE_SPLITS]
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


def _benchmark_description() -> str:
    """The study's benchmark as :func:`lib.study.pipeline.ensure_benchmark` generates it, in words."""
    splits = " / ".join(f"{split} {count}" for split, count in BENCHMARK_SPLITS.items())
    return (f"Synthetic benchmark `data/synth_ir` (seed {STUDY_BENCHMARK_SEED}, {splits} sequences of "
            f"{BENCHMARK_FRAMES} frames)")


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
    """Write ``docs/results/<study><suffix>.md`` and ``..._val_auc.png`` from the run records of ``budget``, and
    replace the copy of its table in ``docs/results.md`` (:func:`sync_table_copy`)."""
    records = [r for v in get_study(study) for r in load_records(v, budget)]
    name = f"{study}{budget.suffix}"
    budgets = sorted({tuple(sorted(r["budget"].items())) for r in records})
    wall = sum(r["wall_time_s"]["train"] + r["wall_time_s"]["evaluate"]
               + sum(r.get(split, {}).get("wall_time_s", 0.0) for split in HOLDOUT_RUN_IDS) for r in records)
    command = f"python tracking/reproduce.py --study {study}" + (
        "" if not budget.suffix else f" --epochs {budget.epochs} --samples_per_epoch {budget.samples_per_epoch} "
                                     f"--eval_every {budget.eval_every}")
    table = study_table(study, budget)
    runs_line = (f"Budgets: {[dict(b) for b in budgets]}; {len(records)} runs, {wall / 60:.0f} min of wall time "
                 "(training, evaluation and the held-out sets; the decoding rules' passes are not timed) on the "
                 "machine that ran them.")
    lines = [f"# Study `{study}` (generated by `{command}`)", "",
             f"{_benchmark_description()}; epoch chosen by val AUC, test split scored once. Scores in percent, "
             "mean ± std over seeds. "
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
    folder = run_records.results_dir()
    path = folder / f"{name}.md"
    atomic_write_text(path, "\n".join(lines))
    save_figure(val_curve_figure(study, budget), folder / f"{name}_val_auc.png")
    sync_table_copy(folder.parent / "results.md", name, [table, "", runs_line])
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
