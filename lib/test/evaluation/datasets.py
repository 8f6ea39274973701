"""Test-time datasets: named sequence lists with labels, attributes and frame access.

Names (OSTrack/pytracking style ``get_dataset(name)``):

- ``antiuav410_{train,val,test}``: ``<antiuav410_dir>/<split>/<seq>/*.jpg`` + ``IR_label.json``
- ``synth_ir_{train,val,test}``: the synthetic generator's output, same layout, under ``<synth_ir_dir>``
- ``antiuav_test``: the older Anti-UAV layout ``<antiuav_dir>/test/<seq>/infrared.mp4`` + ``infrared.json``

Roots come from :func:`lib.train.admin.environment.env_settings`; ``root`` overrides them (tests, ad hoc folders).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from lib.train.admin.environment import SPLIT_FAMILIES, SPLITS, env_settings
from lib.utils.antiuav_io import (SequenceLabels, check_sequence_name, list_sequences, load_sequence, read_attributes,
                                  read_label_file)
from lib.utils.errors import DataError

VIDEO_FILE = "infrared.mp4"
VIDEO_LABEL_FILE = "infrared.json"


@dataclass
class Sequence:
    """One test sequence.

    Attributes:
        name: folder name.
        dataset: dataset name it belongs to.
        labels: validated labels, one entry per frame.
        frames: frame image paths (Anti-UAV410 layout) or empty for a video sequence.
        video: path of ``infrared.mp4`` for the older Anti-UAV layout, else None.
        attributes: ``{"TC": bool, ...}`` from ``<split>/att/<seq>.txt`` when present, else None.
    """

    name: str
    dataset: str
    labels: SequenceLabels
    frames: list[Path] = field(default_factory=list)
    video: Path | None = None
    attributes: dict[str, bool] | None = None

    @property
    def num_frames(self) -> int:
        return len(self.labels)

    def iter_frames(self) -> Iterator[np.ndarray]:
        """Yield the frames in order as (H, W, 3) uint8 BGR arrays; an unreadable frame raises DataError."""
        if self.video is not None:
            yield from _iter_video(self.video, self.num_frames)
            return
        for path in self.frames:
            yield read_frame(path)


JPEG_END = b"\xff\xd9"
JPEG_TAIL_BYTES = 512  # some encoders pad after the end-of-image marker
JPEG_SUFFIXES = (".jpg", ".jpeg")


def read_frame(path: Path) -> np.ndarray:
    """Read a frame as (H, W, 3) uint8 BGR; grey, 16-bit and 4-channel images are converted.

    Thermal-infrared frames are single-band, stored as grey JPEGs (Anti-UAV410 writes them with 3 equal channels):
    JPEGs are decoded as grey and the band is replicated to 3 channels, which halves the decoding time; a colour
    JPEG therefore comes out grey. A missing file, one OpenCV cannot decode, or a JPEG without its end-of-image
    marker (truncated: OpenCV would decode it partly, the missing rows grey) raises DataError.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DataError(f"{path}: cannot read image ({err.strerror or err})") from err
    is_jpeg = path.suffix.lower() in JPEG_SUFFIXES
    if is_jpeg and JPEG_END not in raw[-JPEG_TAIL_BYTES:]:
        raise DataError(f"{path}: truncated JPEG (no end-of-image marker)")
    flags = cv2.IMREAD_GRAYSCALE if is_jpeg else cv2.IMREAD_UNCHANGED
    image = cv2.imdecode(np.frombuffer(raw, dtype=np.uint8), flags)
    if image is None:
        raise DataError(f"{path}: unreadable or corrupt image")
    if image.dtype == np.uint16:
        image = (image.astype(np.float32) / 257.0).round().astype(np.uint8)
    elif image.dtype != np.uint8:
        raise DataError(f"{path}: unsupported image type {image.dtype}")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


def _iter_video(path: Path, expected: int) -> Iterator[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DataError(f"{path}: cannot open video")
    try:
        for index in range(expected):
            ok, frame = capture.read()
            if not ok:
                raise DataError(f"{path}: video ends at frame {index}, labels cover {expected}")
            yield frame
    finally:
        capture.release()


def _split_of(name: str) -> tuple[str, str]:
    prefix, _, split = name.rpartition("_")
    if prefix in SPLIT_FAMILIES and split in SPLITS:
        return prefix, split
    if name == "antiuav_test":
        return "antiuav", "test"
    raise DataError(f"unknown dataset {name!r} (antiuav410_{{train,val,test}}, synth_ir_{{train,val,test}}, "
                    "antiuav_test)")


def dataset_split_dir(name: str, root: str | Path | None = None) -> Path:
    """The split folder of dataset ``name``, e.g. ``<antiuav410_dir>/test``."""
    family, split = _split_of(name)
    if root is None:
        root = env_settings().dataset_root(family)
    return Path(root) / split


def _attributes(split_dir: Path, seq: str) -> dict[str, bool] | None:
    path = split_dir / "att" / f"{seq}.txt"
    return read_attributes(path) if path.is_file() else None


def _load_one(split_dir: Path, dataset: str, seq: str) -> Sequence:
    seq_dir = split_dir / check_sequence_name(seq, str(split_dir))
    if not seq_dir.is_dir():
        raise DataError(f"{seq_dir}: sequence not found")
    attributes = _attributes(split_dir, seq)
    if (seq_dir / VIDEO_FILE).is_file():
        labels = read_label_file(seq_dir / VIDEO_LABEL_FILE)
        return Sequence(seq, dataset, labels, video=seq_dir / VIDEO_FILE, attributes=attributes)
    frames, labels = load_sequence(seq_dir)
    return Sequence(seq, dataset, labels, frames=frames, attributes=attributes)


def get_dataset(name: str, root: str | Path | None = None, sequences: list[str] | None = None) -> list[Sequence]:
    """Load dataset ``name`` (optionally only the named ``sequences``), sorted by sequence name.

    Raises:
        DataError: unknown name, missing root, a sequence without labels or with labels of the wrong length.
    """
    split_dir = dataset_split_dir(name, root)
    names = list_sequences(split_dir)
    if sequences:
        unknown = sorted(set(sequences) - set(names))
        if unknown:
            raise DataError(f"{split_dir}: no sequence named {', '.join(unknown)}")
        names = [n for n in names if n in set(sequences)]
    return [_load_one(split_dir, name, seq) for seq in names]
