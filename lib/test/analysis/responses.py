"""Intermediate responses of CMRTrack, as in the paper's intermediate-response figure.

For chosen frames of one sequence, a panel row: the search crop ``X_t``, the difference map ``D_t``, the motion
map ``M_t``, the appearance score map ``S_t`` and the fused map ``S_final``. Markers, in search-crop pixels:
the ground-truth centre (white circle), the peak cell of ``S_t`` (cyan plus), the peak cell of ``S_final`` (red
cross, where cmrtrack decodes its box) and, with a baseline tracker, the centre of the baseline's box (green
square). The trackers run
causally from the first labelled frame, exactly as in testing; frame numbers are 1-based, as the file names.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure
from torch.utils.hooks import RemovableHandle

from lib.test.analysis.plots import safe_name, save_figure
from lib.test.evaluation.datasets import Sequence
from lib.test.evaluation.tracker import first_labelled_frame
from lib.test.tracker.basetracker import BaseTracker
from lib.utils.crop import CropWindow
from lib.utils.errors import ConfigError

MAPS = (("diff_map", "D_t (difference)"), ("motion_map", "M_t (motion)"), ("score_map_app", "S_t (appearance)"),
        ("score_map", "S_final (fused)"))


@dataclass
class FrameResponses:
    """What one tracked frame showed: the search crop (S, S) grey, the maps, and centres in crop pixels."""

    frame: int
    crop: np.ndarray
    maps: dict[str, np.ndarray]
    window: CropWindow
    gt_centre: np.ndarray | None
    baseline_centre: np.ndarray | None


def _capture(tracker: BaseTracker) -> tuple[dict[str, Any], RemovableHandle]:
    """Attach a hook that keeps the last forward's search input ``(1, 3, S, S)`` and output dict of
    ``tracker.network``, whether ``search`` is passed by position (second) or by keyword; -> (store, handle)."""
    seen: dict[str, Any] = {}

    def hook(module: torch.nn.Module, args: tuple, kwargs: dict, out: dict[str, torch.Tensor]) -> None:
        seen["search"] = kwargs["search"] if "search" in kwargs else args[1]
        seen["out"] = out

    return seen, tracker.network.register_forward_hook(hook, with_kwargs=True)


def _check_maps(out: dict[str, torch.Tensor], tracker: BaseTracker) -> None:
    missing = [key for key, _ in MAPS if key not in out]
    if missing:
        raise ConfigError(f"{type(tracker).__name__}: its network returns no {', '.join(missing)}; the response "
                          f"panels need a script with a motion branch (cmrtrack)")


def _centre(box: list[float]) -> np.ndarray | None:
    return None if not box else np.array([box[0] + 0.5 * box[2], box[1] + 0.5 * box[3]])


def _to_crop(window: CropWindow, point: np.ndarray | None) -> np.ndarray | None:
    return None if point is None else window.box_to_crop(np.array([*point, 0.0, 0.0]))[:2]


def _grey_crop(search: torch.Tensor, mean: list[float], std: list[float]) -> np.ndarray:
    pixels = search[0].float().cpu() * torch.tensor(std).view(3, 1, 1) + torch.tensor(mean).view(3, 1, 1)
    return pixels.mean(dim=0).clamp(0, 1).numpy()


def collect_responses(sequence: Sequence, tracker: BaseTracker, frames: list[int],
                      baseline: BaseTracker | None = None) -> list[FrameResponses]:
    """Track ``sequence`` causally up to the last of ``frames`` (1-based) and keep their responses.

    Raises:
        ConfigError: a frame number outside the sequence, or at or before the initialisation frame; a tracker
            whose network does not return every map of :data:`MAPS` (the baseline's).
    """
    start = first_labelled_frame(sequence.labels, sequence.name)
    bad = [f for f in frames if not start + 1 < f <= sequence.num_frames]
    if bad:
        raise ConfigError(f"--frames {bad}: {sequence.name} is tracked from frame {start + 2} to "
                          f"{sequence.num_frames} (frame {start + 1} initialises the tracker)")
    seen, handle = _capture(tracker)
    try:
        return _track_and_keep(sequence, tracker, start, set(frames), baseline, seen)
    finally:
        handle.remove()


def _track_and_keep(sequence: Sequence, tracker: BaseTracker, start: int, wanted: set[int],
                    baseline: BaseTracker | None, seen: dict[str, Any]) -> list[FrameResponses]:
    """The loop of :func:`collect_responses`, with ``seen`` filled by the hook of :func:`_capture`."""
    cfg = tracker.params.cfg
    collected = []
    for index, image in enumerate(sequence.iter_frames()):
        number = index + 1
        if index < start:
            continue
        if index == start:
            info = {"init_bbox": sequence.labels.boxes[index].tolist()}
            tracker.initialize(image, info)
            if baseline is not None:
                baseline.initialize(image, info)
            continue
        window = tracker.search_window()
        tracker.track(image)
        _check_maps(seen["out"], tracker)
        baseline_box = baseline.track(image)["target_bbox"] if baseline is not None else []
        if number in wanted:
            out = seen["out"]
            gt = sequence.labels.boxes[index].tolist() if sequence.labels.labelled[index] else []
            collected.append(FrameResponses(
                frame=number, crop=_grey_crop(seen["search"], cfg.DATA.MEAN, cfg.DATA.STD),
                maps={key: out[key][0, 0].float().cpu().numpy() for key, _ in MAPS}, window=window,
                gt_centre=_to_crop(window, _centre(gt)),
                baseline_centre=_to_crop(window, _centre(baseline_box))))
        if number >= max(wanted):
            break
    return collected


def _peak(grid: np.ndarray, size: int) -> np.ndarray:
    """Crop-pixel point of the cell holding the maximum of ``grid``: cell ``(i, j)`` of the score grid stands for
    the point ``(j, i) * size / W`` (the Gaussian target's rounded-centre convention, docs/cmr.md)."""
    row, col = np.unravel_index(int(np.argmax(grid)), grid.shape)
    return np.array([col * size / grid.shape[1], row * size / grid.shape[0]])


def _extent(grid: np.ndarray, size: int) -> tuple[float, float, float, float]:
    """``imshow`` extent that puts each cell of ``grid`` (H, W) around its point in a (size, size) crop; a map at
    the crop's resolution covers the crop."""
    half_x, half_y = (0.0, 0.0) if grid.shape == (size, size) else (size / grid.shape[1] / 2,
                                                                      size / grid.shape[0] / 2)
    return (-half_x, size - half_x, size - half_y, -half_y)


def response_figure(responses: FrameResponses, title: str) -> Figure:
    """One row of five panels for one frame."""
    size = responses.crop.shape[0]
    fig = Figure(figsize=(15, 3.4))
    axes = fig.subplots(1, 1 + len(MAPS))
    axes[0].imshow(responses.crop, cmap="gray", vmin=0, vmax=1, extent=(0, size, size, 0))
    axes[0].set_title(f"X_t, frame {responses.frame}")
    for ax, (key, label) in zip(axes[1:], MAPS):
        ax.imshow(responses.maps[key], cmap="inferno", extent=_extent(responses.maps[key], size))
        ax.set_title(label)
    marks = [(responses.gt_centre, "o", "white", "ground truth"),
             (_peak(responses.maps["score_map_app"], size), "+", "cyan", "peak of S_t"),
             (_peak(responses.maps["score_map"], size), "x", "red", "peak of S_final"),
             (responses.baseline_centre, "s", "lime", "baseline")]
    for ax in axes:
        for point, marker, colour, label in marks:
            if point is not None:
                ax.plot(point[0], point[1], marker, color=colour, markersize=9, markerfacecolor="none",
                        markeredgewidth=2, label=label)
        ax.set_xlim(0, size)
        ax.set_ylim(size, 0)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].legend(loc="lower left", fontsize=7, framealpha=0.6)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def write_responses(responses: list[FrameResponses], folder: Path, sequence: str, title: str) -> list[Path]:
    """One PNG per frame: ``<folder>/<sequence>_<frame:06d>.png``."""
    return [save_figure(response_figure(r, f"{title}: {sequence}"), folder / f"{safe_name(sequence)}_{r.frame:06d}.png")
            for r in responses]
