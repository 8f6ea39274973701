"""Turning image crops into network inputs."""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch


class Preprocessor:
    """BGR uint8 crop (S, S, 3) -> normalised RGB tensor (1, 3, S, S) on ``device`` in ``dtype``.

    As OSTrack's ``Preprocessor``: ``(rgb / 255 - mean) / std`` with the ImageNet statistics of ``DATA.MEAN`` and
    ``DATA.STD`` (RGB order). Normalisation runs in float32; the result is cast to ``dtype`` last.
    """

    def __init__(self, mean: Sequence[float], std: Sequence[float], device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32) -> None:
        self.device = torch.device(device)
        self.dtype = dtype
        self.mean = torch.tensor(list(mean), dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        self.std = torch.tensor(list(std), dtype=torch.float32, device=self.device).view(1, 3, 1, 1)

    def process(self, crop_bgr: np.ndarray) -> torch.Tensor:
        """(S, S, 3) uint8 BGR -> (1, 3, S, S) ``dtype`` tensor on ``device``, contiguous (NCHW).

        The planes are made contiguous before the float conversion: elementwise results do not depend on the
        memory layout, and the patch embedding is faster on NCHW than on a channels-last view.
        """
        if crop_bgr.ndim != 3 or crop_bgr.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) crop, got shape {crop_bgr.shape}")
        planes = np.ascontiguousarray(crop_bgr[:, :, ::-1].transpose(2, 0, 1))  # (3, S, S) RGB, contiguous
        tensor = torch.from_numpy(planes).to(self.device).unsqueeze(0).float()
        return ((tensor / 255.0 - self.mean) / self.std).to(self.dtype)
