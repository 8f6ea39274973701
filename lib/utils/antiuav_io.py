"""Reading the Anti-UAV410 on-disk layout: sequence folders, frame lists, ``IR_label.json`` and attribute files.

Layout (also written by the synthetic generator)::

    <root>/<split>/<seq>/000001.jpg, 000002.jpg, ...
    <root>/<split>/<seq>/IR_label.json   {"exist": [0/1 per frame], "gt_rect": [[x, y, w, h] or [] per frame]}
    <root>/<split>/att/<seq>.txt         10 comma-separated 0/1 flags (ATTRIBUTES order)

Boxes are ``[x, y, w, h]`` in pixels, ``x, y`` the top-left corner, 0-based. A frame is *labelled* when
``exist == 1`` and its box has positive width and height; ``exist == 1`` with ``[]`` or ``[0, 0, 0, 0]`` occurs in
the real data and is kept as an unlabelled frame (training skips it, the toolkit skips it in SA). A box with a NaN,
a negative or zero width/height (other than all zeros), where the target is said to exist, is an error.
"""
from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lib.utils.errors import DataError

LOGGER = logging.getLogger(__name__)
LABEL_FILE = "IR_label.json"
INCOMPLETE_MARKER = ".generating"
"""Written beside the split folders by the synthetic generator while it writes a benchmark (lib.synthetic.writer)."""
ATTRIBUTES = ("TC", "OV", "SV", "FM", "OC", "DBC", "TS", "SS", "MS", "NS")
FRAME_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")


@dataclass(frozen=True)
class SequenceLabels:
    """Labels of one sequence.

    Attributes:
        exist: (N,) bool, the target is in view.
        boxes: (N, 4) float64 ``[x, y, w, h]``; zeros where no box was given.
        labelled: (N,) bool, ``exist`` and a box with ``w > 0`` and ``h > 0``.
    """

    exist: np.ndarray
    boxes: np.ndarray
    labelled: np.ndarray

    def __len__(self) -> int:
        return int(self.exist.shape[0])


def check_sequence_name(name: str, source: str = "sequence") -> str:
    """Return ``name`` if it is a plain folder name; path separators, ``..`` or odd characters raise DataError."""
    if not isinstance(name, str) or not _SAFE_NAME.match(name) or ".." in name:
        raise DataError(f"{source}: invalid sequence name {name!r} (must be a plain folder name)")
    return name


def _parse_box(entry: Any, source: str, index: int, exists: bool) -> tuple[list[float], bool]:
    """Return (box, labelled) for one ``gt_rect`` entry."""
    if entry is None or (isinstance(entry, (list, tuple)) and len(entry) == 0):
        return [0.0, 0.0, 0.0, 0.0], False
    if not isinstance(entry, (list, tuple)) or len(entry) != 4:
        raise DataError(f"{source}: gt_rect[{index}] must be [x, y, w, h] or [], got {entry!r}")
    try:
        box = [float(v) for v in entry]
    except (TypeError, ValueError) as err:
        raise DataError(f"{source}: gt_rect[{index}] holds a non-number: {entry!r}") from err
    if all(v == 0 for v in box):
        return box, False
    if not exists:
        return box, False
    if not all(math.isfinite(v) for v in box):
        raise DataError(f"{source}: gt_rect[{index}] is not finite: {entry!r}")
    if box[2] <= 0 or box[3] <= 0:
        raise DataError(f"{source}: gt_rect[{index}] has non-positive size where exist is 1: {entry!r}")
    return box, True


def parse_labels(data: Any, source: str, num_frames: int | None = None) -> SequenceLabels:
    """Validate a decoded label mapping (``exist``, ``gt_rect``) and return :class:`SequenceLabels`.

    Args:
        data: the decoded JSON object.
        source: file name used in error messages.
        num_frames: if given, both lists must have exactly this length.
    """
    if not isinstance(data, dict):
        raise DataError(f"{source}: expected a JSON object with 'exist' and 'gt_rect'")
    for key in ("exist", "gt_rect"):
        if key not in data:
            raise DataError(f"{source}: missing key {key!r}")
        if not isinstance(data[key], list):
            raise DataError(f"{source}: {key!r} must be a list")
    exist_raw, rects = data["exist"], data["gt_rect"]
    if len(exist_raw) != len(rects):
        raise DataError(f"{source}: 'exist' has {len(exist_raw)} entries but 'gt_rect' has {len(rects)}")
    if num_frames is not None and len(exist_raw) != num_frames:
        raise DataError(f"{source}: labels cover {len(exist_raw)} frames but the sequence has {num_frames}")
    if len(exist_raw) == 0:
        raise DataError(f"{source}: no frames labelled")
    exist = np.zeros(len(exist_raw), dtype=bool)
    boxes = np.zeros((len(exist_raw), 4), dtype=np.float64)
    labelled = np.zeros(len(exist_raw), dtype=bool)
    for i, (flag, rect) in enumerate(zip(exist_raw, rects)):
        if flag not in (0, 1, True, False):
            raise DataError(f"{source}: exist[{i}] must be 0 or 1, got {flag!r}")
        exist[i] = bool(flag)
        box, ok = _parse_box(rect, source, i, exist[i])
        boxes[i] = box
        labelled[i] = ok
    return SequenceLabels(exist=exist, boxes=boxes, labelled=labelled)


def read_label_file(path: str | Path, num_frames: int | None = None) -> SequenceLabels:
    """Read and validate an ``IR_label.json`` (or the older ``infrared.json``) file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: label file not found")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: malformed JSON ({err})") from err
    return parse_labels(data, str(path), num_frames)


def frame_files(seq_dir: str | Path) -> list[Path]:
    """Image files of a sequence folder in frame order: by number where every name is a number (``2.jpg`` before
    ``10.jpg``, ``000001.jpg`` first), else by name."""
    seq_dir = Path(seq_dir)
    files = [p for p in seq_dir.iterdir() if p.suffix.lower() in FRAME_SUFFIXES and p.is_file()]
    if all(p.stem.isdigit() for p in files):
        return sorted(files, key=lambda p: (int(p.stem), p.name))
    return sorted(files)


def expected_frame_files(seq_dir: str | Path, num_frames: int) -> list[Path]:
    """The ``num_frames`` frame paths of a sequence whose labels cover ``num_frames`` frames.

    When the folder holds exactly that many images they are returned. When it holds fewer and the names are
    zero-padded numbers (``000001.jpg`` ...), the full numbered list is returned, missing files included, so that a
    lost frame is met (and skipped or reported) where it is read rather than shifting every later frame. A series
    holding ``0`` is numbered from 0; any other is numbered from 1 (Anti-UAV410's ``000001``), so a series numbered
    from 0 whose first file is lost cannot be told from one numbered from 1 whose last file is lost, and is read as
    the latter.

    Raises:
        DataError: no frames, more frames than labels, or fewer frames with names that are not a numbered series.
    """
    seq_dir = Path(seq_dir)
    found = frame_files(seq_dir)
    if not found:
        raise DataError(f"{seq_dir}: sequence holds no frames")
    if len(found) == num_frames:
        return found
    mismatch = DataError(f"{seq_dir / LABEL_FILE}: labels cover {num_frames} frames but the sequence has {len(found)}")
    stems = [p.stem for p in found]
    suffixes = {p.suffix for p in found}
    widths = {len(stem) for stem in stems}
    if len(found) > num_frames or not all(stem.isdigit() for stem in stems) or len(suffixes) > 1 or len(widths) > 1:
        raise mismatch
    first = min(1, min(int(stem) for stem in stems))
    width, suffix = widths.pop(), suffixes.pop()
    expected = [seq_dir / f"{first + i:0{width}d}{suffix}" for i in range(num_frames)]
    missing = sorted(set(expected) - set(found))
    if len(missing) != num_frames - len(found):
        raise mismatch
    LOGGER.warning("%s: %d of %d frame files missing (first: %s); training skips them, tracking stops at the first",
                   seq_dir, len(missing), num_frames, missing[0].name)
    return expected


def list_sequences(split_dir: str | Path) -> list[str]:
    """Sorted names of the sequence folders in ``split_dir`` (``att/`` and hidden folders excluded).

    Raises:
        DataError: no such folder, no sequence in it, or its benchmark is being generated (or its generation was
            interrupted): :data:`INCOMPLETE_MARKER` beside the split folder.
    """
    split_dir = Path(split_dir)
    if (split_dir.parent / INCOMPLETE_MARKER).exists():
        raise DataError(f"{split_dir.parent}: its generation has not completed ({INCOMPLETE_MARKER} is there); rerun "
                        "make_synthetic.py with the same arguments")
    if not split_dir.is_dir():
        raise DataError(f"{split_dir}: dataset folder not found")
    names = sorted(p.name for p in split_dir.iterdir() if p.is_dir() and p.name != "att" and not p.name.startswith("."))
    if not names:
        raise DataError(f"{split_dir}: dataset folder holds no sequences")
    return names


def load_sequence(seq_dir: str | Path) -> tuple[list[Path], SequenceLabels]:
    """Frame paths and validated labels of one sequence folder (see :func:`expected_frame_files`).

    Raises:
        DataError: missing or invalid labels, or frames that do not match them.
    """
    seq_dir = Path(seq_dir)
    check_sequence_name(seq_dir.name, str(seq_dir))
    labels = read_label_file(seq_dir / LABEL_FILE)
    return expected_frame_files(seq_dir, len(labels)), labels


def format_attributes(flags: Sequence[int]) -> str:
    """One attribute line, ``"1,0,0,1,0,0,0,1,0,0"``, in :data:`ATTRIBUTES` order."""
    if len(flags) != len(ATTRIBUTES):
        raise ValueError(f"expected {len(ATTRIBUTES)} attribute flags, got {len(flags)}")
    return ",".join(str(int(bool(f))) for f in flags)


def read_attributes(path: str | Path) -> dict[str, bool]:
    """Read one attribute file (10 comma- or space-separated 0/1 flags) into ``{"TC": True, ...}``."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: attribute file not found")
    tokens = [t for t in re.split(r"[,\s]+", path.read_text().strip()) if t]
    if len(tokens) != len(ATTRIBUTES) or any(t not in ("0", "1") for t in tokens):
        raise DataError(f"{path}: expected {len(ATTRIBUTES)} comma-separated 0/1 flags, got {path.read_text()!r}")
    return {name: t == "1" for name, t in zip(ATTRIBUTES, tokens)}
