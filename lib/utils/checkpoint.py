"""Safe checkpoint reading: ``torch.load(..., weights_only=True)`` with one-line errors."""
from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from lib.utils.errors import CheckpointError


def safe_load(path: str | Path) -> Any:
    """Load a checkpoint holding only tensors and plain Python values, on the CPU.

    Raises:
        CheckpointError: the file is missing, truncated or corrupt, or needs arbitrary unpickling.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else "unsupported content"
        raise CheckpointError(
            f"{path}: refused, the checkpoint needs arbitrary unpickling (weights_only=True): {first}"
        ) from err
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path}: truncated or corrupt checkpoint ({first})") from err
