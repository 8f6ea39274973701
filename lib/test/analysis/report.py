"""Scoring several trackers on a dataset: overall and per-attribute tables, the diff against a baseline, JSON.

Python API (the CLI ``tracking/analysis_results.py`` is a thin wrapper)::

    from lib.test.evaluation.datasets import get_dataset
    from lib.test.analysis.report import evaluate_trackers, write_report

    seqs = get_dataset("antiuav410_test")
    report = evaluate_trackers(seqs, {"ostrack": "output/.../ostrack/vitb_256/antiuav410_test"}, baseline="ostrack")
    print(report.to_markdown())
    write_report(report, "output/test/analysis/antiuav410_test")

All numbers are fractions in [0, 1] in the API and in ``performance.json``; the tables print percentages.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence as Seq

import numpy as np

from lib.test.analysis.attributes import ATTRIBUTE_NAMES, attribute_groups, load_attributes
from lib.test.analysis.metrics import (NORM_PRECISION_THRESHOLDS, PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS,
                                       SequenceScores, score_sequence)
from lib.test.analysis.plots import write_plots
from lib.test.analysis.results_io import Prediction, TrackerSource, load_tracker_results
from lib.utils.antiuav_io import SequenceLabels
from lib.utils.errors import ConfigError, DataError
from lib.utils.io import atomic_write_json, atomic_write_text

METRICS = ("auc", "p", "p_norm", "sa")
METRIC_TITLES = {"auc": "AUC", "p": "P", "p_norm": "P_norm", "sa": "SA"}


def summarize(scores: Seq[SequenceScores]) -> SequenceScores:
    """Mean curves and mean SA over sequences (the toolkit's overall rule); NaN when ``scores`` is empty."""
    if not scores:
        nan = float("nan")
        return SequenceScores(np.full(SUCCESS_THRESHOLDS.size, nan), np.full(PRECISION_THRESHOLDS.size, nan),
                              np.full(NORM_PRECISION_THRESHOLDS.size, nan), nan)
    return SequenceScores(
        success=np.mean([s.success for s in scores], axis=0),
        precision=np.mean([s.precision for s in scores], axis=0),
        norm_precision=np.mean([s.norm_precision for s in scores], axis=0),
        sa=float(np.mean([s.sa for s in scores])),
    )


def metric(scores: SequenceScores, key: str) -> float:
    """One of :data:`METRICS` from ``scores``."""
    return float(getattr(scores, key))


@dataclass(frozen=True)
class TrackerReport:
    """One tracker's scores.

    Attributes:
        name: display name.
        sequences: per-sequence scores, in dataset order.
        fps: per-sequence speed (None without a time file).
        overall: mean over ``sequences``.
        attributes: ``{attribute: mean over the sequences carrying it}``.
        overall_fps: total frames / total time over the timed sequences, None when none is timed.
    """

    name: str
    sequences: dict[str, SequenceScores]
    fps: dict[str, float | None]
    overall: SequenceScores
    attributes: dict[str, SequenceScores]
    overall_fps: float | None


def _overall_fps(predictions: Iterable[Prediction]) -> float | None:
    """Total frames / total time over the predictions that have a time file."""
    timed = [p.times for p in predictions if p.fps is not None]
    if not timed:
        return None
    return float(sum(t.size for t in timed) / sum(float(np.sum(t)) for t in timed))


@dataclass
class Report:
    """Scores of several trackers on the same sequences.

    Attributes:
        dataset: dataset name.
        sequence_names: the sequences scored (common to all trackers), in dataset order.
        trackers: per-tracker reports, in command-line order.
        baseline: name of the tracker the deltas are taken against, or None.
        groups: ``{attribute: scored sequences carrying it}`` (empty without attribute files).
        left_out: ``{sequence: reason}`` of sequences left out (only with ``allow_missing``).
        labels: ground truth by sequence (for the centre-error plot).
        predictions: ``{tracker: {sequence: Prediction}}``.
    """

    dataset: str
    sequence_names: list[str]
    trackers: dict[str, TrackerReport]
    baseline: str | None
    groups: dict[str, list[str]]
    left_out: dict[str, str] = field(default_factory=dict)
    labels: dict[str, SequenceLabels] = field(default_factory=dict)
    predictions: dict[str, dict[str, Prediction]] = field(default_factory=dict)

    def delta(self, scores: SequenceScores, attribute: str | None = None) -> dict[str, float] | None:
        """``scores - baseline`` for each metric (overall, or on ``attribute``); None without a baseline."""
        if self.baseline is None:
            return None
        base = self.trackers[self.baseline]
        ref = base.overall if attribute is None else base.attributes[attribute]
        return {key: metric(scores, key) - metric(ref, key) for key in METRICS}

    def auc_differences(self, name: str) -> np.ndarray:
        """(S,) per-sequence AUC of ``name`` minus the baseline's, in :attr:`sequence_names` order."""
        if self.baseline is None:
            raise ConfigError("no baseline given: per-sequence differences need one")
        own, base = self.trackers[name].sequences, self.trackers[self.baseline].sequences
        return np.array([own[s].auc - base[s].auc for s in self.sequence_names])

    def main_table(self) -> str:
        """Markdown table: tracker, AUC, P, P_norm, SA (%), deltas to the baseline, fps, number of sequences."""
        header = ["Tracker", *[f"{METRIC_TITLES[k]} (%)" for k in METRICS]]
        if self.baseline is not None:
            header += [f"Δ{METRIC_TITLES[k]}" for k in METRICS]
        header += ["FPS", "#Seq"]
        rows = []
        for name, rep in self.trackers.items():
            row = [name, *[_pct(metric(rep.overall, k)) for k in METRICS]]
            row += _delta_cells(self.delta(rep.overall), name == self.baseline, METRICS)
            row += [_num(rep.overall_fps, 1), str(len(rep.sequences))]
            rows.append(row)
        return markdown_table(header, rows)

    def attribute_table(self, attribute: str) -> str:
        """Markdown table of one attribute: AUC, P, P_norm, SA (%), ΔAUC, and the count of sequences."""
        header = ["Tracker", *[f"{METRIC_TITLES[k]} (%)" for k in METRICS]]
        header += ["ΔAUC"] if self.baseline is not None else []
        header += ["#Seq"]
        count = str(len(self.groups[attribute]))
        rows = []
        for name, rep in self.trackers.items():
            scores = rep.attributes[attribute]
            row = [name, *[_pct(metric(scores, k)) for k in METRICS]]
            row += _delta_cells(self.delta(scores, attribute), name == self.baseline, ("auc",))
            rows.append(row + [count])
        return markdown_table(header, rows)

    def to_markdown(self) -> str:
        """The main table followed by one table per attribute carried by at least one scored sequence."""
        parts = [f"## {self.dataset}: {len(self.sequence_names)} sequences"
                 + (f", baseline {self.baseline}" if self.baseline else ""), "", self.main_table()]
        if self.left_out:
            parts += ["", "Left out: " + ", ".join(sorted(self.left_out))]
        for att in (a for a, seqs in self.groups.items() if seqs):
            parts += ["", f"### {att} ({ATTRIBUTE_NAMES[att]}), {len(self.groups[att])} sequences", "",
                      self.attribute_table(att)]
        absent = [a for a, seqs in self.groups.items() if not seqs]
        if absent:
            parts += ["", "No scored sequence carries: " + ", ".join(absent)]
        return "\n".join(parts) + "\n"

    def to_json(self) -> dict[str, Any]:
        """Every number of the report (fractions; NaN as null), per sequence, per attribute and overall."""
        trackers = {}
        for name, rep in self.trackers.items():
            trackers[name] = {
                "overall": {**_scores_json(rep.overall), "fps": rep.overall_fps,
                            "num_sequences": len(rep.sequences),
                            "delta": _clean(self.delta(rep.overall))},
                "attributes": {att: {**_scores_json(s), "num_sequences": len(self.groups[att]),
                                     "delta": _clean(self.delta(s, att))}
                               for att, s in rep.attributes.items()},
                "sequences": {seq: {**_scores_json(s), "fps": rep.fps[seq]} for seq, s in rep.sequences.items()},
            }
        return {
            "dataset": self.dataset,
            "baseline": self.baseline,
            "sequences": self.sequence_names,
            "left_out": self.left_out,
            "attribute_sequences": self.groups,
            "thresholds": {"success": SUCCESS_THRESHOLDS.tolist(), "precision": PRECISION_THRESHOLDS.tolist(),
                           "norm_precision": NORM_PRECISION_THRESHOLDS.tolist()},
            "trackers": trackers,
        }


def _clean(value: Any) -> Any:
    """Replace NaN floats by None, recursively (strict JSON)."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _scores_json(scores: SequenceScores) -> dict[str, Any]:
    return _clean({"auc": scores.auc, "precision": scores.p, "norm_precision": scores.p_norm, "sa": scores.sa,
                   "success_curve": scores.success.tolist(), "precision_curve": scores.precision.tolist(),
                   "norm_precision_curve": scores.norm_precision.tolist()})


def _pct(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100.0 * value:.2f}"


def _num(value: float | None, digits: int) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _delta_cells(delta: dict[str, float] | None, is_baseline: bool, keys: Iterable[str]) -> list[str]:
    if delta is None:
        return []
    if is_baseline:
        return ["-" for _ in keys]
    return ["-" if not math.isfinite(delta[k]) else f"{100.0 * delta[k]:+.2f}" for k in keys]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table with columns padded to equal width."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"

    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, rows)])


def _check_lengths(name: str, predictions: Mapping[str, Prediction], labels: Mapping[str, SequenceLabels]) -> None:
    for seq, pred in predictions.items():
        if seq in labels and len(pred) != len(labels[seq]):
            raise DataError(f"{name}/{seq}: {len(pred)} predicted frames but the sequence has {len(labels[seq])}")


def _common_sequences(sequences: Seq[Any], predictions: Mapping[str, Mapping[str, Prediction]],
                      allow_missing: bool) -> tuple[list[str], dict[str, str]]:
    """Sequences every tracker has results for, and ``{sequence: reason}`` for the others."""
    kept, left_out = [], {}
    for seq in sequences:
        lacking = [name for name, preds in predictions.items() if seq.name not in preds]
        if not lacking:
            kept.append(seq.name)
        elif allow_missing:
            left_out[seq.name] = "no usable result for " + ", ".join(lacking)
        else:
            raise DataError(f"{seq.name}: no result for {', '.join(lacking)} (use --allow-missing to leave it out)")
    if not kept:
        raise DataError("no sequence has results for every tracker")
    return kept, left_out


def evaluate_predictions(sequences: Seq[Any], predictions: Mapping[str, Mapping[str, Prediction]],
                         baseline: str | None = None, attributes: dict[str, dict[str, bool]] | None = None,
                         dataset: str = "", allow_missing: bool = False) -> Report:
    """Score in-memory predictions.

    Args:
        sequences: objects with ``.name``, ``.labels`` (:class:`SequenceLabels`) and ``.num_frames``.
        predictions: ``{tracker: {sequence: Prediction}}``; a tracker's order here is its order in the tables.
        baseline: tracker the deltas are taken against (must be in ``predictions``), or None.
        attributes: ``{sequence: {"TC": bool, ...}}``; None reads ``seq.attributes``.
        dataset: name shown in the report.
        allow_missing: leave out sequences some tracker has no prediction for instead of raising.
    """
    if not predictions:
        raise ConfigError("no tracker to evaluate")
    if baseline is not None and baseline not in predictions:
        raise ConfigError(f"--baseline {baseline!r} is not among the trackers ({', '.join(predictions)})")
    labels = {seq.name: seq.labels for seq in sequences}
    for name, preds in predictions.items():
        _check_lengths(name, preds, labels)
    kept, left_out = _common_sequences(sequences, predictions, allow_missing)
    atts = load_attributes(sequences) if attributes is None else attributes
    groups = {att: [s for s in seqs if s in set(kept)] for att, seqs in attribute_groups(atts).items()}
    trackers = {name: _tracker_report(name, preds, kept, labels, groups) for name, preds in predictions.items()}
    return Report(dataset=dataset, sequence_names=kept, trackers=trackers, baseline=baseline, groups=groups,
                  left_out=left_out, labels={s: labels[s] for s in kept},
                  predictions={n: {s: p[s] for s in kept} for n, p in predictions.items()})


def _tracker_report(name: str, preds: Mapping[str, Prediction], kept: list[str],
                    labels: Mapping[str, SequenceLabels], groups: dict[str, list[str]]) -> TrackerReport:
    per_seq = {s: score_sequence(preds[s].boxes, preds[s].present, labels[s]) for s in kept}
    return TrackerReport(
        name=name,
        sequences=per_seq,
        fps={s: preds[s].fps for s in kept},
        overall=summarize(list(per_seq.values())),
        attributes={att: summarize([per_seq[s] for s in seqs]) for att, seqs in groups.items()},
        overall_fps=_overall_fps(preds[s] for s in kept),
    )


def evaluate_trackers(sequences: Seq[Any], results: Mapping[str, str | Path] | Seq[TrackerSource],
                      baseline: str | None = None, xyxy: bool = False, allow_missing: bool = False,
                      att_dir: str | Path | None = None, dataset: str | None = None) -> Report:
    """Read result folders and score them.

    Args:
        sequences: the dataset, e.g. ``get_dataset("antiuav410_test")``.
        results: ``{name: result folder}`` or a list of :class:`TrackerSource`.
        baseline: name of the tracker the deltas are taken against, or None.
        xyxy: the result files hold corner boxes ``[x1, y1, x2, y2]``.
        allow_missing: leave out sequences whose result file is missing, malformed or of the wrong length
            (for any tracker) instead of raising.
        att_dir: folder of attribute files replacing the dataset's.
        dataset: name shown in the report (default: the first sequence's ``.dataset``).

    Raises:
        DataError: a result problem (naming the file), unless ``allow_missing``.
    """
    sources = [TrackerSource(n, Path(p)) for n, p in results.items()] if isinstance(results, Mapping) \
        else list(results)
    names = [s.name for s in sources]
    if len(set(names)) != len(names):
        raise ConfigError(f"tracker names must be unique, got {', '.join(names)}")
    predictions, reasons = {}, {}
    for source in sources:
        predictions[source.name], bad = load_tracker_results(source, sequences, xyxy, allow_missing)
        for seq, why in bad.items():
            reasons.setdefault(seq, why)
    if sequences and len(reasons) == len(sequences):
        first = next(iter(reasons.values()))
        raise DataError(f"no sequence has results for every tracker ({len(reasons)} left out; the first: {first})")
    attributes = load_attributes(sequences, att_dir) if att_dir is not None else None
    name = dataset if dataset is not None else (getattr(sequences[0], "dataset", "") if sequences else "")
    report = evaluate_predictions(sequences, predictions, baseline, attributes, name, allow_missing)
    report.left_out = {seq: reasons.get(seq, why) for seq, why in report.left_out.items()}
    return report


def write_report(report: Report, report_dir: str | Path, sequence: str | None = None) -> list[Path]:
    """Write ``performance.json``, ``report.md`` and the PNG plots into ``report_dir`` (each file atomically).

    Args:
        report: the scores.
        report_dir: output folder (created).
        sequence: also plot the centre error over time of this sequence.

    Returns:
        The files written.
    """
    if sequence is not None and sequence not in report.sequence_names:
        raise ConfigError(f"--sequence {sequence!r} is not among the scored sequences")
    folder = Path(report_dir)
    written = [folder / "performance.json", folder / "report.md"]
    atomic_write_json(written[0], _clean(report.to_json()), indent=1)
    atomic_write_text(written[1], report.to_markdown())
    return written + write_plots(report, folder, sequence)
