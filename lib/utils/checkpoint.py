"""Safe checkpoint reading: ``torch.load(..., weights_only=True)`` with one-line errors."""
from __future__ import annotations

import logging
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from lib.utils.errors import CheckpointError

LOGGER = logging.getLogger(__name__)


class OpaqueObject:
    """Stands in for an object of a class that a checkpoint names but this code does not allow (OSTrack's trainer
    ``settings`` and ``stats``, MAE's and DropMAE's ``args`` namespace, numpy values). Built without importing that
    class or running any of its code; it keeps nothing of the object."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        del args, kwargs

    def __setstate__(self, state: Any) -> None:
        del state


def _first_line(err: BaseException, default: str) -> str:
    """The line of ``err`` that names an unsupported global, else its first line (``default`` when empty)."""
    lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    named = [line for line in lines if "Unsupported global" in line]
    return (named or lines or [default])[0]


def _foreign_globals(path: Path) -> list[str]:
    """Names of the classes and functions in ``path`` that ``weights_only`` does not allow (none if unknown)."""
    try:
        return list(torch.serialization.get_unsafe_globals_in_checkpoint(path))
    except (RuntimeError, ValueError, OSError, pickle.UnpicklingError, zipfile.BadZipFile):
        return []


def _load(path: Path) -> Any:
    return torch.load(path, map_location="cpu", weights_only=True)


def safe_load(path: str | Path, opaque_objects: bool = False) -> Any:
    """Load a checkpoint holding only tensors and plain Python values, on the CPU.

    Args:
        path: the file.
        opaque_objects: read objects of classes that ``weights_only`` does not allow as :class:`OpaqueObject`
            (for pretrained files, whose weights are plain tensors beside such objects) instead of refusing the
            file. Still ``weights_only=True``: no class of the file is imported and none of its code runs.

    Raises:
        CheckpointError: the file is missing, truncated or corrupt, or (without ``opaque_objects``) holds objects
            that need arbitrary unpickling.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        try:
            return _load(path)
        except pickle.UnpicklingError:
            foreign = _foreign_globals(path) if opaque_objects else []
            if not foreign:
                raise
            LOGGER.info("%s: read as placeholders (no weights): %s", path, ", ".join(foreign))
            with torch.serialization.safe_globals([(OpaqueObject, name) for name in foreign]):
                return _load(path)
    except pickle.UnpicklingError as err:
        raise CheckpointError(f"{path}: refused, the checkpoint needs arbitrary unpickling (weights_only=True): "
                              f"{_first_line(err, 'unsupported content')}") from err
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as err:
        reason = _first_line(err, type(err).__name__)
        raise CheckpointError(f"{path}: truncated or corrupt checkpoint ({reason})") from err
