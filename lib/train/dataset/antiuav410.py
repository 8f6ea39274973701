"""Anti-UAV410 training dataset (also serves the synthetic benchmark, which uses the same layout).

``<root>/<split>/<seq>/000001.jpg ...`` with ``IR_label.json`` per sequence (see :mod:`lib.utils.antiuav_io`).
All labels are read and validated once, when the dataset is built (once per process: DataLoader workers inherit
the built object); frames are read lazily by :meth:`AntiUAV410.get_frames`.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from lib.test.evaluation.datasets import read_frame
from lib.train.dataset.base_video_dataset import BaseVideoDataset
from lib.utils.antiuav_io import list_sequences, load_sequence


def read_rgb_frame(path: Path) -> np.ndarray:
    """Read a frame as (H, W, 3) uint8 RGB; grey, 16-bit and 4-channel images are converted.

    Raises:
        DataError: missing, truncated or corrupt file.
    """
    return cv2.cvtColor(read_frame(path), cv2.COLOR_BGR2RGB)


class AntiUAV410(BaseVideoDataset):
    """One split of an Anti-UAV410-layout dataset.

    Args:
        root: dataset root holding ``train/``, ``val/``, ``test/``.
        split: split folder name.
        name: dataset name used in logs and errors, e.g. ``ANTIUAV410_train``.

    Raises:
        DataError: the split folder is missing or empty, a sequence has no ``IR_label.json``, labels of a length
            other than the frame count, or invalid boxes. Numbered frame files that are missing (fewer files than
            labels) are logged when the sequence is read and skipped by the sampler when drawn, like unreadable
            ones.
    """

    def __init__(self, root: Path, split: str, name: str) -> None:
        super().__init__(name, Path(root))
        self.split_dir = self.root / split
        self._names = list_sequences(self.split_dir)
        self._frames: list[list[Path]] = []
        self._info: list[dict[str, torch.Tensor]] = []
        for seq in self._names:
            frames, labels = load_sequence(self.split_dir / seq)
            self._frames.append(frames)
            self._info.append({
                "bbox": torch.from_numpy(labels.boxes.astype(np.float32)),
                "valid": torch.from_numpy(labels.labelled.copy()),
                "visible": torch.from_numpy(labels.exist.copy()),
            })

    def get_num_sequences(self) -> int:
        return len(self._names)

    def get_sequence_name(self, seq_id: int) -> str:
        return self._names[seq_id]

    def get_sequence_info(self, seq_id: int) -> dict[str, torch.Tensor]:
        return dict(self._info[seq_id])

    def frame_path(self, seq_id: int, frame_id: int) -> Path:
        """Path of frame ``frame_id`` (0-based) of sequence ``seq_id``."""
        return self._frames[seq_id][frame_id]

    def get_frames(self, seq_id: int, frame_ids: list[int],
                   info: dict[str, torch.Tensor] | None = None) -> tuple[list[np.ndarray], dict[str, list]]:
        """Frames as (H, W, 3) uint8 RGB (a repeated frame id is read once) and their labels.

        Returns:
            (frames, anno): ``anno['bbox']`` lists a (4,) float32 ``xywh`` tensor per frame id; ``anno['valid']``
            and ``anno['visible']`` list the flags.

        Raises:
            DataError: a frame is missing, truncated or corrupt (the message names the file).
        """
        info = self.get_sequence_info(seq_id) if info is None else info
        cache: dict[int, np.ndarray] = {}
        for frame_id in frame_ids:
            if frame_id not in cache:
                cache[frame_id] = read_rgb_frame(self.frame_path(seq_id, frame_id))
        anno = {key: [value[f] for f in frame_ids] for key, value in info.items()}
        return [cache[f] for f in frame_ids], anno
