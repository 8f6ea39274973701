"""Running one test tracker over one sequence, and where its results go (pytracking's ``Tracker``).

Initialisation: the tracker starts at the **first labelled frame** (``exist == 1`` with a box of positive size),
with that frame's ground-truth box. Frames before it get an empty prediction ``[]`` and time 0; the first labelled
frame's prediction is its ground-truth box, and its time is the initialisation time. (The toolkit then replaces the
first prediction by the first ground truth, as the official Anti-UAV410 toolkit does.) A sequence without any
labelled frame cannot be tracked and fails.

Result files, per sequence, under ``<save_dir>/test/tracking_results/<script>/<config>/<dataset>/``:

- ``<seq>.txt``: JSON ``{"res": [[x, y, w, h] or [] per frame]}`` (the official Anti-UAV410 toolkit format),
  values rounded to :data:`DECIMALS` decimals;
- ``<seq>_time.txt``: per-frame seconds, one per line.

Both are written atomically, and only once the whole sequence is tracked; a sequence whose two files hold one
entry per frame is complete.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lib.registry import get_script
from lib.test.analysis.results_io import tracker_dir
from lib.test.evaluation.datasets import Sequence
from lib.test.parameter import TrackerParams, config_label
from lib.test.tracker.basetracker import BaseTracker
from lib.utils.antiuav_io import SequenceLabels, check_sequence_name
from lib.utils.errors import DataError
from lib.utils.io import atomic_write_json, atomic_write_text

logger = logging.getLogger(__name__)

DECIMALS = 2


@dataclass(frozen=True)
class SequenceResult:
    """A tracker's output on one sequence: per frame a box ``[x, y, w, h]`` (image pixels) or ``[]``, and seconds."""

    boxes: list[list[float]]
    times: list[float]

    def __len__(self) -> int:
        return len(self.boxes)


def first_labelled_frame(labels: SequenceLabels, source: str) -> int:
    """Index of the first frame whose target exists with a box of positive size; none raises DataError."""
    indices = np.flatnonzero(labels.labelled)
    if indices.size == 0:
        raise DataError(f"{source}: no frame with a labelled target, the tracker cannot be initialised")
    return int(indices[0])


def track_sequence(tracker: BaseTracker, seq: Sequence) -> SequenceResult:
    """Run ``tracker`` over ``seq`` from its first labelled frame (see the module docstring).

    Raises:
        DataError: an unreadable frame, fewer frames than labels, or no labelled frame.
    """
    first = first_labelled_frame(seq.labels, seq.name)
    boxes: list[list[float]] = []
    times: list[float] = []
    for index, image in enumerate(seq.iter_frames()):
        if index < first:
            boxes.append([])
            times.append(0.0)
            continue
        start = time.perf_counter()
        if index == first:
            out = tracker.initialize(image, {"init_bbox": seq.labels.boxes[first].tolist()})
        else:
            out = tracker.track(image)
        times.append(time.perf_counter() - start)
        boxes.append([float(v) for v in out["target_bbox"]])
    if len(boxes) != seq.num_frames:
        raise DataError(f"{seq.name}: {len(boxes)} frames read, labels cover {seq.num_frames}")
    return SequenceResult(boxes, times)


def results_json(result: SequenceResult) -> dict:
    """``{"res": [...]}`` with every value rounded to :data:`DECIMALS` decimals."""
    return {"res": [[round(v, DECIMALS) for v in box] for box in result.boxes]}


def times_text(result: SequenceResult) -> str:
    """One time in seconds per line."""
    return "".join(f"{t:.6f}\n" for t in result.times)


class Tracker:
    """One tracker configuration on one dataset: builds test trackers, tracks sequences, owns the result folder.

    Args:
        params: test parameters (script, config, checkpoint, device, precision).
        dataset_name: dataset name, the last folder of the results path.
        save_dir: root of ``test/tracking_results``; default ``env_settings().save_dir``.
        run_id: as pytracking, results of run ``k`` go to ``<config>_<k:03d>`` (e.g. one folder per
            ``--cfg-options`` setting of a sweep); None: ``<config>``.
    """

    def __init__(self, params: TrackerParams, dataset_name: str, save_dir: str | Path | None = None,
                 run_id: int | None = None) -> None:
        self.params = params
        self.dataset_name = dataset_name
        self.results_dir = tracker_dir(params.script, config_label(params.config_name),
                                       check_sequence_name(dataset_name, "--dataset"), save_dir, run_id).resolve()

    def create_tracker(self, device: str | None = None) -> BaseTracker:
        """A fresh test tracker of the script, on ``device`` (default ``params.device``)."""
        params = self.params if device is None else replace(self.params, device=device)
        return get_script(params.script).tracker_class()(params)

    def result_paths(self, seq_name: str) -> tuple[Path, Path]:
        """(``<seq>.txt``, ``<seq>_time.txt``) in :attr:`results_dir`; unsafe names raise DataError."""
        name = check_sequence_name(seq_name, str(self.results_dir))
        return self.results_dir / f"{name}.txt", self.results_dir / f"{name}_time.txt"

    def is_complete(self, seq: Sequence) -> bool:
        """Both result files exist, parse, and hold one entry per frame of ``seq``."""
        boxes_path, times_path = self.result_paths(seq.name)
        try:
            res = json.loads(boxes_path.read_text())["res"]
            times = times_path.read_text().split()
        except (OSError, ValueError, KeyError, TypeError):
            return False
        return isinstance(res, list) and len(res) == seq.num_frames and len(times) == seq.num_frames

    def save(self, seq_name: str, result: SequenceResult) -> None:
        """Write both result files atomically (times first: the box file marks the sequence as done)."""
        boxes_path, times_path = self.result_paths(seq_name)
        atomic_write_text(times_path, times_text(result))
        atomic_write_json(boxes_path, results_json(result))

    def run_sequence(self, tracker: BaseTracker, seq: Sequence) -> SequenceResult:
        """Track ``seq`` with ``tracker`` and save the results; returns them."""
        result = track_sequence(tracker, seq)
        self.save(seq.name, result)
        total = sum(result.times)
        logger.info("%s: %d frames, %.1f fps", seq.name, len(result), len(result) / total if total > 0 else 0.0)
        return result
