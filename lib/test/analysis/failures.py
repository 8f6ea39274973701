"""Where a tracker loses the target on the synthetic benchmark, and whether a motion cue could have seen it there.

Every frame ``t >= 1`` in which the target exists is put in one *condition*, the first of :data:`CONDITIONS` that
holds (distances in image pixels):

- ``reappeared``: the target was absent in frame ``t - 1`` (occlusion or out of view), so ``D_t`` has no
  previous target to difference against;
- ``outside``: the ground-truth centre lies outside the search region the tracker cropped at ``t`` (centred on
  its box of ``t - 1``, side ``ceil(sqrt(w h) * factor)`` of that box, as OSTrack's ``sample_target``), where
  neither the appearance nor the motion cue sees it;
- ``faint``: the target's contrast is below :data:`lib.synthetic.attributes.TC_LEVEL` grey levels in magnitude
  (crossover), so it is nearly invisible in ``X_t`` and in ``D_t`` alike;
- ``inverted``: its contrast is at most ``-TC_LEVEL`` (a crossover held below zero): a dark blob where the
  appearance model learned a warm one, while ``D_t = |X_t - X_{t-1}|`` shows it as it shows a warm target;
- ``fast``: the target's image centre moved by at least ``fast_px`` since ``t - 1`` (a dash or a camera shake;
  by default the FM attribute's step), so ``D_t`` shows it at two places, where it is and where it was;
- ``still``: it moved by less than ``still_px``, so ``D_t`` shows no target motion;
- ``moving``: the rest, the frames where the motion cue can see the target move inside the search region.

A frame *fails* when the tracker's box has IoU below ``iou_threshold`` with the ground truth; it is *centred* when
the tracker's box centre lies inside the ground-truth box (the peak found the target, whatever the box's size). A
*loss onset* is
the first failed frame of a run of at least ``min_run`` consecutive failed frames in which the target exists (or a
shorter run that reaches the sequence end), after a success or the first frame; it is counted in the condition of
that frame, and its length is the number of failed frames in the run.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lib.synthetic.attributes import FM_SPEED, TC_LEVEL
from lib.synthetic.simulate import Simulation, simulate_sequence
from lib.synthetic.writer import read_config
from lib.test.analysis.metrics import box_iou
from lib.utils.errors import DataError

CONDITIONS = ("reappeared", "outside", "faint", "inverted", "fast", "still", "moving")
FAST_PX = FM_SPEED  # the FM attribute's per-frame displacement
_NAME = re.compile(r"^synth_([a-z]+)_(\d{4})$")


@dataclass(frozen=True)
class FrameConditions:
    """Ground truth of one synthetic sequence of ``N`` frames, in image pixels.

    Attributes:
        exist: (N,) bool, the target is labelled.
        boxes: (N, 4) ``[x, y, w, h]`` labels (zeros where absent).
        contrast: (N,) grey levels the target adds to its background (negative: inverted).
        displacement: (N,) distance the target's image centre moved since the previous frame (0 at frame 0).
    """

    exist: np.ndarray
    boxes: np.ndarray
    contrast: np.ndarray
    displacement: np.ndarray


def conditions_from_simulation(sim: Simulation) -> FrameConditions:
    """The :class:`FrameConditions` of a simulated sequence."""
    centre = sim.image_centre
    step = np.zeros(sim.num_frames)
    step[1:] = np.linalg.norm(np.diff(centre, axis=0), axis=1)
    return FrameConditions(exist=sim.exist.astype(bool), boxes=sim.boxes.astype(np.float64),
                           contrast=sim.target.contrast.astype(np.float64), displacement=step)


def simulate_benchmark_sequence(root: Path, name: str) -> Simulation:
    """Re-simulate sequence ``name`` (``synth_<split>_<index>``) of the benchmark generated into ``root``, from its
    ``synth_config.json``, and check it against the sequence's ``IR_label.json``.

    Raises:
        DataError: ``root`` has no readable config, ``name`` is not a synthetic sequence name, or the labels on
            disk differ from the simulation (another generator version or a modified benchmark).
    """
    config = read_config(root)
    match = _NAME.match(name)
    if match is None:
        raise DataError(f"{name!r}: not a synthetic sequence name (synth_<split>_<index>)")
    split, index = match.group(1), int(match.group(2))
    sim = simulate_sequence(config.seed, split, index, config.frames, config.crossover)
    label_path = root / split / name / "IR_label.json"
    try:
        on_disk = json.loads(label_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DataError(f"{label_path}: cannot read the labels ({err})") from err
    if on_disk != sim.label_json():
        raise DataError(f"{label_path}: labels differ from the simulation of {name} with seed {config.seed}")
    return sim


def search_windows(pred: np.ndarray, factor: float) -> np.ndarray:
    """(N, 4) ``[cx, cy, side, side]`` of the search region cropped at each frame: centred on the previous frame's
    box, side ``ceil(sqrt(w h) * factor)`` of it; row 0 (the initial frame, not searched) is NaN.

    Args:
        pred: (N, 4) tracked ``[x, y, w, h]`` boxes, row 0 the initial box.
        factor: the tracker's search area factor.
    """
    windows = np.full(pred.shape, np.nan)
    prev = pred[:-1]
    side = np.ceil(np.sqrt(np.maximum(prev[:, 2] * prev[:, 3], 0.0)) * factor)
    windows[1:, 0] = prev[:, 0] + 0.5 * prev[:, 2]
    windows[1:, 1] = prev[:, 1] + 0.5 * prev[:, 3]
    windows[1:, 2] = side
    windows[1:, 3] = side
    return windows


def classify_frames(cond: FrameConditions, pred: np.ndarray, factor: float, still_px: float = 1.0,
                    fast_px: float = FAST_PX) -> np.ndarray:
    """(N,) index into :data:`CONDITIONS` of each frame (module docstring); -1 at frame 0 and where the target
    is absent."""
    windows = search_windows(pred, factor)
    centre = cond.boxes[:, :2] + 0.5 * cond.boxes[:, 2:]
    with np.errstate(invalid="ignore"):
        inside = np.all(np.abs(centre - windows[:, :2]) <= 0.5 * windows[:, 2:], axis=1)
    previous = np.concatenate([[True], cond.exist[:-1]])
    rules = np.stack([~previous, ~inside, np.abs(cond.contrast) < TC_LEVEL, cond.contrast <= -TC_LEVEL,
                      cond.displacement >= fast_px, cond.displacement < still_px, np.ones_like(inside)])
    labels = np.where(cond.exist, np.argmax(rules, axis=0), -1).astype(np.int64)
    labels[0] = -1
    return labels


def losses(failed: np.ndarray, exist: np.ndarray, min_run: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """``(onsets, lengths)``, two (K,) int arrays: the frame where each loss begins (module docstring) and its
    number of failed frames, from (N,) bool ``failed`` and ``exist``. Runs are counted over the frames where the
    target exists (an absence does not end one); frame 0 (initialised with the ground truth) never starts one."""
    starts, lengths = [], []
    length = 0
    for t in np.flatnonzero(exist[1:]) + 1:
        if not failed[t]:
            if length >= min_run:
                lengths.append(length)
            elif length:
                starts.pop()
            length = 0
            continue
        if length == 0:
            starts.append(t)
        length += 1
    if length:
        lengths.append(length)
    return np.array(starts, dtype=np.int64), np.array(lengths, dtype=np.int64)


@dataclass
class ConditionCounts:
    """Counts per condition, summed over sequences (and over runs of the same tracker).

    Attributes:
        frames: (C,) frames in each condition.
        failed: (C,) of them failed.
        centred: (C,) of them centred (the predicted centre inside the ground-truth box).
        onsets: (C,) loss onsets in each condition.
        loss_frames: (C,) failed frames of the losses that began in each condition.
    """

    frames: np.ndarray
    failed: np.ndarray
    centred: np.ndarray
    onsets: np.ndarray
    loss_frames: np.ndarray

    @classmethod
    def zeros(cls) -> "ConditionCounts":
        return cls(*(np.zeros(len(CONDITIONS), np.int64) for _ in range(5)))

    def add(self, other: "ConditionCounts") -> None:
        self.frames += other.frames
        self.failed += other.failed
        self.centred += other.centred
        self.onsets += other.onsets
        self.loss_frames += other.loss_frames


def count_conditions(cond: FrameConditions, pred: np.ndarray, factor: float, iou_threshold: float = 0.5,
                     min_run: int = 5, still_px: float = 1.0, fast_px: float = FAST_PX) -> ConditionCounts:
    """:class:`ConditionCounts` of one tracked sequence; ``pred`` is (N, 4) ``xywh`` with row 0 the initial box."""
    if pred.shape != cond.boxes.shape:
        raise DataError(f"{len(pred)} tracked boxes for a sequence of {len(cond.boxes)} frames")
    labels = classify_frames(cond, pred, factor, still_px, fast_px)
    failed = (box_iou(pred, cond.boxes) < iou_threshold) & cond.exist
    offset = np.abs(pred[:, :2] + 0.5 * pred[:, 2:] - cond.boxes[:, :2] - 0.5 * cond.boxes[:, 2:])
    centred = np.all(offset <= 0.5 * cond.boxes[:, 2:], axis=1) & cond.exist
    onsets, lengths = losses(failed, cond.exist, min_run)
    size = len(CONDITIONS)
    scored = labels >= 0
    return ConditionCounts(frames=np.bincount(labels[scored], minlength=size),
                           failed=np.bincount(labels[scored & failed], minlength=size),
                           centred=np.bincount(labels[scored & centred], minlength=size),
                           onsets=np.bincount(labels[onsets], minlength=size),
                           loss_frames=np.bincount(labels[onsets], weights=lengths, minlength=size).astype(np.int64))


def _share(part: float, whole: float) -> str:
    return "-" if whole == 0 else f"{100.0 * part / whole:.1f}"


def _mean(total: float, count: float) -> str:
    return "-" if count == 0 else f"{total / count:.1f}"


def conditions_table(counts: dict[str, ConditionCounts], runs: dict[str, int]) -> str:
    """Markdown table: per tracker and condition, the share of frames, the failure rate, the share of all failed
    frames, the share of its frames that are centred, the loss onsets per run (``runs[name]`` runs summed into
    ``counts[name]``) and the mean length of the losses that began there, in failed frames."""
    lines = ["| tracker | condition | frames % | failed % of its frames | % of all failed frames | "
             "centred % of its frames | loss onsets per run | mean loss length (frames) |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, c in counts.items():
        total_frames, total_failed = int(c.frames.sum()), int(c.failed.sum())
        for k, condition in enumerate(CONDITIONS):
            lines.append(f"| {name} | {condition} | {_share(c.frames[k], total_frames)} | "
                         f"{_share(c.failed[k], c.frames[k])} | {_share(c.failed[k], total_failed)} | "
                         f"{_share(c.centred[k], c.frames[k])} | "
                         f"{c.onsets[k] / runs[name]:.1f} | {_mean(c.loss_frames[k], c.onsets[k])} |")
        lines.append(f"| {name} | all | 100.0 | {_share(total_failed, total_frames)} | 100.0 | "
                     f"{_share(c.centred.sum(), total_frames)} | {c.onsets.sum() / runs[name]:.1f} | "
                     f"{_mean(c.loss_frames.sum(), c.onsets.sum())} |")
    return "\n".join(lines) + "\n"
