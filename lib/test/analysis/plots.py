"""PNG plots of a :class:`~lib.test.analysis.report.Report` (matplotlib, Agg backend, no pyplot state).

Files written into the report folder:

- ``success.png``, ``precision.png``, ``norm_precision.png``: curves of all trackers, scores in the legend;
- ``success_<ATT>.png``, ``precision_<ATT>.png``: the same per attribute (attributes no scored sequence carries
  are not plotted);
- ``radar_auc.png``: per-attribute AUC of every tracker;
- ``auc_diff_<tracker>.png``: per-sequence AUC difference of each tracker to the baseline;
- ``center_error_<seq>.png``: centre error over time on one sequence, frames with an absent target shaded.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from lib.test.analysis.attributes import ATTRIBUTE_NAMES  # noqa: E402
from lib.test.analysis.metrics import (NORM_PRECISION_THRESHOLDS, PRECISION_THRESHOLDS,  # noqa: E402
                                       SUCCESS_THRESHOLDS, SequenceScores, centre_error, curve_boxes)
from lib.utils.io import atomic_write  # noqa: E402

if TYPE_CHECKING:
    from lib.test.analysis.report import Report

_DPI = 100
_STYLES = ("-", "--", "-.", ":")


def safe_name(name: str) -> str:
    """``name`` with every character other than letters, digits, ``_ . -`` replaced by ``_`` (for file names)."""
    return re.sub(r"[^A-Za-z0-9_.\-]+", "_", name)


def save_figure(fig: Figure, path: Path) -> Path:
    """Render ``fig`` as PNG and write it atomically to ``path``."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=_DPI, bbox_inches="tight")
    atomic_write(path, lambda handle: handle.write(buffer.getvalue()))
    return path


def curve_figure(x: np.ndarray, curves: dict[str, tuple[np.ndarray, float]], title: str, xlabel: str,
                 ylabel: str) -> Figure:
    """One curve per tracker, legend ``name [score]`` sorted by score (best first).

    Args:
        x: (T,) thresholds.
        curves: ``{name: ((T,) curve, score)}``.
    """
    fig = Figure(figsize=(6.0, 4.5))
    ax = fig.add_subplot()
    ranked = sorted(curves.items(), key=lambda item: -np.nan_to_num(item[1][1], nan=-1.0))
    for i, (name, (y, score)) in enumerate(ranked):
        ax.plot(x, y, _STYLES[(i // 10) % len(_STYLES)], linewidth=2, label=f"{name} [{score:.3f}]")
    ax.set(xlabel=xlabel, ylabel=ylabel, xlim=(float(x[0]), float(x[-1])), ylim=(0.0, 1.0), title=title)
    ax.grid(True)
    ax.legend(loc="best", fontsize=8)
    return fig


def _curve_set(scores: dict[str, SequenceScores], suffix: str, title_suffix: str, folder: Path,
               with_norm: bool) -> list[Path]:
    specs = [("success", SUCCESS_THRESHOLDS, "success", "auc", "Success plot", "Overlap threshold", "Success rate"),
             ("precision", PRECISION_THRESHOLDS, "precision", "p", "Precision plot",
              "Location error threshold (px)", "Precision")]
    if with_norm:
        specs.append(("norm_precision", NORM_PRECISION_THRESHOLDS, "norm_precision", "p_norm",
                      "Normalised precision plot", "Normalised location error threshold", "Normalised precision"))
    written = []
    for stem, x, curve_attr, score_attr, title, xlabel, ylabel in specs:
        curves = {n: (getattr(s, curve_attr), float(getattr(s, score_attr))) for n, s in scores.items()}
        fig = curve_figure(x, curves, title + title_suffix, xlabel, ylabel)
        written.append(save_figure(fig, folder / f"{stem}{suffix}.png"))
    return written


def radar_figure(report: Report) -> Figure:
    """Per-attribute AUC of every tracker on a polar chart (one closed polygon per tracker).

    Only attributes carried by at least one scored sequence are drawn.
    """
    atts = _carried(report)
    angles = np.linspace(0.0, 2.0 * np.pi, len(atts), endpoint=False)
    fig = Figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot(projection="polar")
    for name, rep in report.trackers.items():
        values = np.array([rep.attributes[a].auc for a in atts])
        ax.plot(np.append(angles, angles[0]), np.append(values, values[0]), linewidth=2, label=name)
    ax.set_ylim(0.0, 1.0)
    ax.set_xticks(angles)
    ax.set_xticklabels([f"{a} ({len(report.groups[a])})" for a in atts])
    ax.set_title("AUC per attribute")
    ax.legend(loc="upper right", bbox_to_anchor=(1.3, 1.1), fontsize=8)
    return fig


def auc_diff_figure(report: Report, name: str) -> Figure:
    """Bars of the per-sequence AUC difference ``name - baseline``, sorted from largest gain to largest loss."""
    diff = report.auc_differences(name)
    order = np.argsort(-diff, kind="stable")
    fig = Figure(figsize=(max(6.0, 0.12 * diff.size), 4.0))
    ax = fig.add_subplot()
    ax.bar(np.arange(diff.size), diff[order], color=np.where(diff[order] >= 0, "tab:green", "tab:red"))
    ax.set_xticks(np.arange(diff.size))
    ax.set_xticklabels([report.sequence_names[i] for i in order], rotation=90, fontsize=5)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set(ylabel="AUC difference", title=f"{name} - {report.baseline}: mean {np.mean(diff):+.3f}")
    return fig


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop)]`` of the runs of True in a (N,) bool array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def center_error_figure(report: Report, sequence: str) -> Figure:
    """Centre error (px) per frame of every tracker on ``sequence`` (first frame replaced by the gt, as in P).

    Gaps where the gt is not all-positive or the prediction is empty; frames with ``exist`` 0 are shaded.
    """
    labels = report.labels[sequence]
    fig = Figure(figsize=(8.0, 3.5))
    ax = fig.add_subplot()
    frames = np.arange(len(labels))
    for start, stop in _runs(~labels.exist):
        ax.axvspan(start - 0.5, stop - 0.5, color="grey", alpha=0.3, linewidth=0)
    for name, preds in report.predictions.items():
        pred = preds[sequence]
        errors = centre_error(curve_boxes(pred.boxes, labels), labels.boxes)
        shown = pred.present.copy()
        shown[0] = True
        errors[(errors < 0) | ~shown] = np.nan
        ax.plot(frames, errors, linewidth=1.2, label=name)
    ax.set(xlabel="Frame", ylabel="Centre error (px)", title=f"{sequence} (grey: target absent)")
    ax.set_xlim(-0.5, len(labels) - 0.5)
    ax.grid(True)
    ax.legend(fontsize=8)
    return fig


def _carried(report: Report) -> list[str]:
    """Attributes carried by at least one scored sequence."""
    return [att for att, seqs in report.groups.items() if seqs]


def write_plots(report: Report, folder: Path, sequence: str | None = None) -> list[Path]:
    """Write every plot of the report into ``folder``; returns the files written."""
    overall = {n: r.overall for n, r in report.trackers.items()}
    written = _curve_set(overall, "", "", folder, with_norm=True)
    for att in _carried(report):
        scores = {n: r.attributes[att] for n, r in report.trackers.items()}
        written += _curve_set(scores, f"_{att}", f" - {ATTRIBUTE_NAMES[att]} ({len(report.groups[att])})", folder,
                              with_norm=False)
    if _carried(report):
        written.append(save_figure(radar_figure(report), folder / "radar_auc.png"))
    for name in report.trackers:
        if report.baseline is not None and name != report.baseline:
            written.append(save_figure(auc_diff_figure(report, name), folder / f"auc_diff_{safe_name(name)}.png"))
    if sequence is not None:
        written.append(save_figure(center_error_figure(report, sequence),
                                   folder / f"center_error_{safe_name(sequence)}.png"))
    return written
