"""Workspace, data and output paths, as OSTrack's ``lib/train/admin/local.py``.

``python tracking/create_default_local_file.py --workspace_dir . --data_dir ./data --save_dir ./output`` writes
``lib/train/admin/local.py`` (ignored by git). Training and testing both read it; when it was never written, the
defaults below (relative to the repository root) are used, so a fresh clone works as it is.

The environment variable ``CMRTRACK_DATA_DIR``, when set, overrides ``data_dir`` and puts the dataset folders
(``Anti-UAV410``, ``Anti-UAV``, ``synth_ir``) under it; it reaches worker processes (torchrun, DataLoader
workers) that cannot be handed settings directly, e.g. in tests.
"""
from __future__ import annotations

import importlib
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path

from lib.registry import REPO_ROOT

DATA_DIR_VARIABLE = "CMRTRACK_DATA_DIR"
DATA_FIELDS = ("data_dir", "antiuav410_dir", "antiuav_dir", "synth_ir_dir")


@dataclass(frozen=True)
class EnvSettings:
    """Absolute paths. ``save_dir`` holds ``checkpoints/``, ``logs/`` and ``test/`` as in OSTrack."""

    workspace_dir: Path
    save_dir: Path
    data_dir: Path
    pretrained_dir: Path
    antiuav410_dir: Path
    antiuav_dir: Path
    synth_ir_dir: Path

    @property
    def results_dir(self) -> Path:
        """``<save_dir>/test/tracking_results``."""
        return self.save_dir / "test" / "tracking_results"

    @property
    def checkpoints_dir(self) -> Path:
        """``<save_dir>/checkpoints/train``."""
        return self.save_dir / "checkpoints" / "train"


def make_settings(workspace_dir: str | Path, data_dir: str | Path, save_dir: str | Path) -> EnvSettings:
    """Settings with the standard dataset folders under ``data_dir``."""
    data = Path(data_dir).resolve()
    return EnvSettings(
        workspace_dir=Path(workspace_dir).resolve(),
        save_dir=Path(save_dir).resolve(),
        data_dir=data,
        pretrained_dir=Path(workspace_dir).resolve() / "pretrained_models",
        antiuav410_dir=data / "Anti-UAV410",
        antiuav_dir=data / "Anti-UAV",
        synth_ir_dir=data / "synth_ir",
    )


def render_local_file(settings: EnvSettings) -> str:
    """Python source of ``local.py`` for ``settings``."""
    lines = ['"""Local paths, written by tracking/create_default_local_file.py. Edit freely."""', "", "PATHS = {"]
    lines += [f"    {f.name!r}: {str(getattr(settings, f.name))!r}," for f in fields(settings)]
    return "\n".join(lines + ["}", ""])


def env_settings() -> EnvSettings:
    """Paths from ``lib/train/admin/local.py`` if present, else defaults under the repository root; then the
    ``CMRTRACK_DATA_DIR`` override."""
    settings = make_settings(REPO_ROOT, REPO_ROOT / "data", REPO_ROOT / "output")
    if (REPO_ROOT / "lib" / "train" / "admin" / "local.py").is_file():
        paths = getattr(importlib.import_module("lib.train.admin.local"), "PATHS", {})
        settings = EnvSettings(**{f.name: Path(paths.get(f.name, getattr(settings, f.name)))
                                  for f in fields(EnvSettings)})
    data_dir = os.environ.get(DATA_DIR_VARIABLE)
    if data_dir:
        moved = make_settings(settings.workspace_dir, data_dir, settings.save_dir)
        settings = replace(settings, **{name: getattr(moved, name) for name in DATA_FIELDS})
    return settings
