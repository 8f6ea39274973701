"""Reading tracker result files and locating result folders.

A result folder holds, per sequence, ``<seq>.txt`` and optionally ``<seq>_time.txt``:

- ``<seq>.txt`` is JSON ``{"res": [[x, y, w, h] or [] per frame]}`` (what our trackers write), or plain text with one
  frame per line, values separated by commas, spaces or tabs (what the official toolkit also reads). An empty entry
  (``[]``, a single number, or an empty text line, trailing ones included) is an empty prediction: the tracker says
  the target is absent.
- ``<seq>_time.txt`` (or ``times/<seq>_time.txt``, the official toolkit's place) holds one per-frame time in seconds
  per line; fps = frames / total time.

Trackers are named ``script:config`` (folder ``<results_dir>/<script>/<config>/<dataset>/``) or ``NAME=DIR``.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, DataError

_SPLIT = re.compile(r"[,\s]+")
_SAFE = re.compile(r"^[A-Za-z0-9_.\-]+$")


@dataclass(frozen=True)
class Prediction:
    """One tracker's output on one sequence.

    Attributes:
        boxes: (N, 4) float64 ``[x, y, w, h]``; zeros where the prediction is empty.
        present: (N,) bool, the frame's prediction holds four numbers.
        times: per-frame times in seconds, or None when no time file exists.
    """

    boxes: np.ndarray
    present: np.ndarray
    times: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.present.shape[0])

    @property
    def fps(self) -> float | None:
        """Frames per second (frames / total time), None without a usable time file."""
        if self.times is None or self.times.size == 0 or float(np.sum(self.times)) <= 0:
            return None
        return float(self.times.size / np.sum(self.times))


@dataclass(frozen=True)
class TrackerSource:
    """Where one tracker's results live: display ``name`` and folder ``path``."""

    name: str
    path: Path


def _entries_from_json(data: Any, source: Path) -> list[Any]:
    if not isinstance(data, dict) or not isinstance(data.get("res"), list):
        raise DataError(f"{source}: expected a JSON object with a list 'res'")
    return data["res"]


def _entries_from_text(text: str) -> list[list[str]]:
    """One entry per line, empty lines included (an empty prediction), trailing ones too."""
    return [[t for t in _SPLIT.split(line.strip()) if t] for line in text.splitlines()]


def _entries(path: Path) -> list[Any]:
    try:
        text = path.read_text()
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not a text file ({err})") from err
    if text.lstrip().startswith("{"):
        try:
            return _entries_from_json(json.loads(text), path)
        except json.JSONDecodeError as err:
            raise DataError(f"{path}: malformed JSON ({err})") from err
    return _entries_from_text(text)


def _as_numbers(entry: Any) -> np.ndarray | None:
    """``entry`` (a list of numbers or number strings) as a 1-D float array, or None where a value of it is not a
    finite number (a string that is none, NaN, infinity, a nested list)."""
    try:
        values = np.asarray(entry, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return values if values.ndim == 1 and np.isfinite(values).all() else None


def entries_to_arrays(entries: list[Any], source: str) -> tuple[np.ndarray, np.ndarray]:
    """Turn per-frame entries (4 numbers, or none or one number for an empty prediction) into ``(boxes, present)``.

    Raises:
        DataError: an entry of 2, 3 or more than 4 values, or a value that is not a finite number; the message names
            ``source`` and the first such frame.
    """
    lengths = np.fromiter((len(e) if isinstance(e, (list, tuple)) else -1 for e in entries), dtype=np.int64,
                          count=len(entries))
    bad = np.flatnonzero((lengths < 0) | (lengths == 2) | (lengths == 3) | (lengths > 4))
    if bad.size:
        raise DataError(f"{source}: frame {bad[0]} must be [x, y, w, h] or empty, got {entries[bad[0]]!r}")
    present = lengths == 4
    boxes = np.zeros((len(entries), 4), dtype=np.float64)
    valued = np.flatnonzero(lengths > 0)
    flat = _as_numbers([value for frame in valued for value in entries[frame]])
    if flat is None or flat.size != int(lengths[valued].sum()):
        frame = next(int(f) for f in valued if _as_numbers(entries[f]) is None)
        raise DataError(f"{source}: frame {frame} holds a value that is not a finite number (NaN, infinity, text): "
                        f"{entries[frame]!r}")
    boxes[present] = flat[np.repeat(lengths[valued] == 4, lengths[valued])].reshape(-1, 4)
    return boxes, present


def xyxy_to_xywh(boxes: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(N, 4) corner boxes ``[x1, y1, x2, y2]`` to (N, 4) ``[x, y, w, h]`` with the toolkit's inclusive rule
    ``w = x2 - x1 + 1``; ``present`` (N,) bool. Empty rows (``present`` False) stay zeros.
    """
    out = boxes.copy()
    out[present, 2:] = boxes[present, 2:] - boxes[present, :2] + 1.0
    return out


def read_times(path: Path) -> np.ndarray:
    """Per-frame times (seconds) from a ``<seq>_time.txt`` file; an undecodable file, a non-number, a negative or
    non-finite value raise DataError."""
    try:
        text = path.read_text()
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not a text file ({err})") from err
    tokens = [t for t in _SPLIT.split(text.strip()) if t]
    try:
        times = np.array(tokens, dtype=np.float64)
    except ValueError as err:
        raise DataError(f"{path}: expected one time in seconds per line ({err})") from err
    if not np.all(np.isfinite(times)) or np.any(times < 0):
        raise DataError(f"{path}: times must be finite and non-negative")
    return times


def read_result_file(path: str | Path, num_frames: int | None = None, xyxy: bool = False) -> Prediction:
    """Read ``<seq>.txt`` (and its per-frame times where :func:`time_files` finds them).

    Args:
        path: the result file.
        num_frames: if given, the file must hold exactly this many frames.
        xyxy: boxes are corners ``[x1, y1, x2, y2]`` and are converted to ``xywh``.

    Raises:
        DataError: missing file, malformed content, NaN, a length other than ``num_frames``, or a time file whose
            length differs from the result file's.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: result file not found")
    boxes, present = entries_to_arrays(_entries(path), str(path))
    if num_frames is not None and len(present) != num_frames:
        raise DataError(f"{path}: holds {len(present)} frames but the sequence has {num_frames}")
    if xyxy:
        boxes = xyxy_to_xywh(boxes, present)
    time_file = next((f for f in time_files(path) if f.is_file()), None)
    times = None if time_file is None else read_times(time_file)
    if times is not None and len(times) != len(present):
        raise DataError(f"{time_file}: holds {len(times)} times but {path.name} has {len(present)} frames")
    return Prediction(boxes=boxes, present=present, times=times)


def time_files(path: Path) -> tuple[Path, Path]:
    """Where the per-frame times of the result file ``path`` (``<seq>.txt``) may be, in the order looked at:
    ``<seq>_time.txt`` beside it (as our trackers and pytracking write), then ``times/<seq>_time.txt`` (the official
    Anti-UAV410 toolkit's layout)."""
    name = f"{path.stem}_time.txt"
    return path.with_name(name), path.parent / "times" / name


def tracker_dir(script: str, config: str, dataset: str, save_dir: str | Path | None = None,
                run_id: int | None = None) -> Path:
    """``<save_dir>/test/tracking_results/<script>/<config>/<dataset>`` (``save_dir`` from env_settings() by
    default), where tracking/test.py writes; with ``run_id`` k the config folder is ``<config>_<k:03d>`` (as
    pytracking)."""
    results = env_settings().results_dir if save_dir is None else Path(save_dir) / "test" / "tracking_results"
    return results / script / (config if run_id is None else f"{config}_{run_id:03d}") / dataset


def parse_tracker(spec: str, dataset: str, save_dir: str | Path | None = None) -> TrackerSource:
    """``script:config`` -> the standard results folder of that tracker on ``dataset``; the config may be nested
    (``cmrtrack:ablations/no_counterfactual``)."""
    script, sep, config = spec.partition(":")
    parts = config.split("/")
    if not sep or not _SAFE.match(script) or not all(_SAFE.match(p) for p in parts) or ".." in spec:
        raise ConfigError(f"--trackers: {spec!r} must be script:config, e.g. ostrack:vitb_256")
    return TrackerSource(spec, tracker_dir(script, config, dataset, save_dir))


def parse_results(spec: str) -> TrackerSource:
    """``NAME=DIR`` -> a tracker named NAME whose result files are in DIR."""
    name, sep, folder = spec.partition("=")
    if not sep or not name.strip() or not folder:
        raise ConfigError(f"--results: {spec!r} must be NAME=DIR")
    return TrackerSource(name.strip(), Path(folder))


def load_tracker_results(source: TrackerSource, sequences: Iterable[Any], xyxy: bool = False,
                         allow_missing: bool = False) -> tuple[dict[str, Prediction], dict[str, str]]:
    """Read one tracker's results for ``sequences`` (objects with ``.name`` and ``.num_frames``).

    Returns:
        ``(predictions by sequence name, {sequence: reason} of the files left out)``; the second is empty unless
        ``allow_missing``.

    Raises:
        DataError: the folder is missing, or (without ``allow_missing``) a file is missing, malformed or of the
            wrong length.
    """
    if not source.path.is_dir():
        raise DataError(f"{source.path}: results folder of {source.name} not found")
    predictions: dict[str, Prediction] = {}
    left_out: dict[str, str] = {}
    for seq in sequences:
        try:
            predictions[seq.name] = read_result_file(source.path / f"{seq.name}.txt", seq.num_frames, xyxy)
        except DataError as err:
            if not allow_missing:
                raise
            left_out[seq.name] = str(err)
    return predictions, left_out
