"""Base class of the training video datasets (pytracking's ``BaseVideoDataset`` interface).

A dataset is a list of sequences. For sequence ``i``, :meth:`BaseVideoDataset.get_sequence_info` returns per-frame
labels and :meth:`BaseVideoDataset.get_frames` reads frames. Boxes are ``[x, y, w, h]`` in image pixels, ``x, y``
the top-left corner; images are (H, W, 3) uint8 RGB arrays.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch


class BaseVideoDataset(ABC):
    """A named collection of labelled video sequences."""

    def __init__(self, name: str, root: Path) -> None:
        self.name = name
        self.root = Path(root)

    def __len__(self) -> int:
        return self.get_num_sequences()

    def get_name(self) -> str:
        """Dataset name, e.g. ``ANTIUAV410_train``."""
        return self.name

    @abstractmethod
    def get_num_sequences(self) -> int:
        """Number of sequences."""

    @abstractmethod
    def get_sequence_name(self, seq_id: int) -> str:
        """Folder name of sequence ``seq_id``."""

    @abstractmethod
    def get_sequence_info(self, seq_id: int) -> dict[str, torch.Tensor]:
        """Labels of sequence ``seq_id``.

        Returns:
            ``bbox``: (N, 4) float32 ``xywh`` pixels (zeros where unlabelled); ``valid``: (N,) bool, a box is
            labelled; ``visible``: (N,) bool, the target exists in the frame.
        """

    @abstractmethod
    def get_frames(self, seq_id: int, frame_ids: list[int],
                   info: dict[str, torch.Tensor] | None = None) -> tuple[list[np.ndarray], dict[str, list]]:
        """Frames ``frame_ids`` of sequence ``seq_id`` as (H, W, 3) uint8 RGB arrays, and their labels.

        Returns:
            (frames, anno) where ``anno[key]`` lists ``info[key][f]`` for each frame id ``f`` (key ``bbox``, ...).
        """
