"""Calibration statistics of a data set in the Anti-UAV410 layout, compared with the real Anti-UAV410 annotations.

Per-frame measures pool all frames of all sequences (see :mod:`lib.synthetic.measures`): size ``sqrt(w h)`` of the
labelled boxes, centre speed and ``|d log s|`` between consecutive labelled frames; absence is ``exist == 0``.
Attribute shares come from the ``att/<seq>.txt`` files where present.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lib.synthetic.measures import absence_runs, box_sides, centre_speeds, log_scale_changes
from lib.utils.antiuav_io import ATTRIBUTES, LABEL_FILE, SequenceLabels, list_sequences, load_sequence, \
    read_attributes
from lib.utils.errors import DataError

ATTRIBUTE_REFERENCE = {"TC": 0.62, "OV": 0.20, "SV": 0.20, "FM": 0.45, "OC": 0.10, "DBC": 0.18, "TS": 0.25,
                       "SS": 0.70, "MS": 0.72, "NS": 0.30}


@dataclass(frozen=True)
class Check:
    """Reference value and tolerance: ``kind`` is ``rel`` (relative), ``abs``, ``range`` (lo..hi) or ``info``."""

    key: str
    label: str
    reference: float
    kind: str = "info"
    tolerance: tuple[float, ...] = ()

    def passes(self, value: float) -> bool | None:
        """True/False against the tolerance, None for an informational row (or a missing value)."""
        if self.kind == "info" or not np.isfinite(value):
            return None
        if self.kind == "rel":
            return abs(value - self.reference) <= self.tolerance[0] * self.reference
        if self.kind == "abs":
            return abs(value - self.reference) <= self.tolerance[0] + 1e-9
        return self.tolerance[0] <= value <= self.tolerance[1]

    def describe(self) -> str:
        if self.kind == "rel":
            return f"+-{self.tolerance[0]:.0%}"
        if self.kind == "abs":
            return f"+-{self.tolerance[0]:.2f}"
        if self.kind == "range":
            return f"{self.tolerance[0]:g}..{self.tolerance[1]:g}"
        return "-"


CHECKS = (
    Check("size_p5", "size sqrt(wh) p5 (px)", 8.0),
    Check("size_p25", "size sqrt(wh) p25 (px)", 15.0, "rel", (0.25,)),
    Check("size_p50", "size sqrt(wh) p50 (px)", 31.0, "rel", (0.25,)),
    Check("size_p75", "size sqrt(wh) p75 (px)", 40.0, "rel", (0.25,)),
    Check("size_p95", "size sqrt(wh) p95 (px)", 57.0),
    Check("speed_p50", "centre speed p50 (px/frame)", 2.6, "rel", (0.40,)),
    Check("speed_p90", "centre speed p90 (px/frame)", 9.5, "rel", (0.50,)),
    Check("speed_p99", "centre speed p99 (px/frame, real 35-45)", 40.0),
    Check("absent_share", "absent frames share", 0.02, "range", (0.01, 0.06)),
    Check("seq_absence_share", "sequences with an absence", 0.30, "range", (0.15, 0.50)),
    Check("absence_run_p50", "absence run p50 (frames)", 15.0),
    Check("dlogs_p50", "|d log scale| p50", 0.011),
    Check("dlogs_p99", "|d log scale| p99", 0.19),
) + tuple(Check(f"att_{name}", f"attribute share {name}", ref, "abs", (0.15,))
          for name, ref in ATTRIBUTE_REFERENCE.items())


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else float("nan")


def compute_statistics(labels: list[SequenceLabels], attributes: list[dict[str, bool]]) -> dict[str, float]:
    """Statistics keyed as :data:`CHECKS` (``nan`` where undefined, e.g. no attribute files)."""
    if not labels:
        raise DataError("no sequences to compute statistics on")
    sides = np.concatenate([box_sides(s.boxes[s.labelled]) for s in labels])
    speeds = np.concatenate([centre_speeds(s.boxes, s.labelled) for s in labels])
    dlogs = np.concatenate([log_scale_changes(s.boxes, s.labelled) for s in labels])
    runs = np.array([r for s in labels for r in absence_runs(s.exist)], dtype=np.float64)
    stats = {f"size_p{q}": _percentile(sides, q) for q in (5, 25, 50, 75, 95)}
    stats.update({f"speed_p{q}": _percentile(speeds, q) for q in (50, 90, 99)})
    stats["absent_share"] = float(np.mean(np.concatenate([~s.exist for s in labels])))
    stats["seq_absence_share"] = float(np.mean([(~s.exist).any() for s in labels]))
    stats["absence_run_p50"] = _percentile(runs, 50)
    stats["dlogs_p50"], stats["dlogs_p99"] = _percentile(dlogs, 50), _percentile(dlogs, 99)
    for name in ATTRIBUTES:
        stats[f"att_{name}"] = float(np.mean([a[name] for a in attributes])) if attributes else float("nan")
    return stats


def _split_dirs(root: Path) -> list[Path]:
    """``root`` itself if it holds sequences, else its sub-folders that do."""
    def holds_sequences(folder: Path) -> bool:
        return any((p / LABEL_FILE).is_file() for p in folder.iterdir() if p.is_dir())
    if not root.is_dir():
        raise DataError(f"{root}: dataset folder not found")
    if holds_sequences(root):
        return [root]
    splits = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".") and holds_sequences(p))
    if not splits:
        raise DataError(f"{root}: no sequences in the Anti-UAV410 layout (<split>/<seq>/{LABEL_FILE})")
    return splits


def read_dataset(root: str | Path) -> tuple[list[SequenceLabels], list[dict[str, bool]]]:
    """Labels of every sequence under ``root`` and, if every sequence has one, their attribute flags."""
    labels, attributes, missing = [], [], False
    for split_dir in _split_dirs(Path(root)):
        for name in list_sequences(split_dir):
            labels.append(load_sequence(split_dir / name)[1])
            att = split_dir / "att" / f"{name}.txt"
            if att.is_file():
                attributes.append(read_attributes(att))
            else:
                missing = True
    return labels, [] if missing else attributes


def format_table(stats: dict[str, float], num_sequences: int) -> str:
    """Text table: statistic, value, reference, tolerance, pass/FAIL (``-`` for informational rows)."""
    rows = [("statistic", "value", "real", "tolerance", "result")]
    for check in CHECKS:
        value = stats[check.key]
        verdict = check.passes(value)
        rows.append((check.label, f"{value:.3g}" if np.isfinite(value) else "n/a", f"{check.reference:g}",
                     check.describe(), "-" if verdict is None else ("pass" if verdict else "FAIL")))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    verdicts = [c.passes(stats[c.key]) for c in CHECKS]
    failed = sum(v is False for v in verdicts)
    lines.append(f"{num_sequences} sequences; {sum(v is True for v in verdicts)} checks pass, {failed} fail")
    return "\n".join(lines)
