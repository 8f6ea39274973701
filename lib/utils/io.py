"""Atomic file writing: a file is either absent or complete, never half-written."""
from __future__ import annotations

import glob
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, IO

import torch

FILE_MODE = 0o644  # mkstemp creates 0600 files; written results and checkpoints are readable like any other file


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Write ``path`` by calling ``write(fileobj)`` on a temporary file in the same folder, then renaming it.

    The temporary file is fsync'ed before the rename, and removed if ``write`` raises. A process killed mid-write
    (SIGKILL, power loss) leaves its hidden ``.<name>.*.tmp`` behind, never a partial ``path``; such leftovers of
    the same target are removed by the next write of it. One writer per target at a time is assumed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_leftover_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def remove_leftover_temporaries(path: Path) -> None:
    """Delete the hidden temporary files that killed :func:`atomic_write` calls for ``path`` left behind."""
    for leftover in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        leftover.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    atomic_write(path, lambda handle: handle.write(text.encode("utf-8")))


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = None) -> None:
    """Atomically write ``obj`` as JSON to ``path``."""
    atomic_write_text(path, json.dumps(obj, indent=indent))


def atomic_torch_save(path: str | os.PathLike, obj: Any) -> None:
    """Atomically ``torch.save`` ``obj`` (tensors and plain Python values only) to ``path``."""
    atomic_write(path, lambda handle: torch.save(obj, handle))
