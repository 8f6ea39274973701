"""Workspace, data and output paths, as OSTrack's ``lib/train/admin/local.py``.

``python tracking/create_default_local_file.py --workspace_dir . --data_dir ./data --save_dir ./output`` writes
``lib/train/admin/local.py`` (ignored by git). Training and testing both read it; when it was never written, the
defaults below (relative to the repository root) are used, so a fresh clone works as it is.

The environment variable ``CMRTRACK_DATA_DIR``, when set, overrides ``data_dir`` and puts the dataset folders
(``Anti-UAV410``, ``Anti-UAV``, ``synth_ir``) under it; it reaches worker processes (torchrun, DataLoader
workers) that cannot be handed settings directly, e.g. in tests.
"""
from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path

from lib.registry import REPO_ROOT
from lib.utils.errors import ConfigError

DATA_DIR_VARIABLE = "CMRTRACK_DATA_DIR"
DATA_FIELDS = ("data_dir", "antiuav410_dir", "antiuav_dir", "synth_ir_dir")
DATASET_ROOT_FIELDS = {"antiuav410": "antiuav410_dir", "antiuav": "antiuav_dir", "synth_ir": "synth_ir_dir"}
"""Dataset family (the lower-case prefix of a dataset name, e.g. ``synth_ir`` of ``synth_ir_test``) -> the
:class:`EnvSettings` field that holds its split folders."""
SPLITS = ("train", "val", "test")
SPLIT_FAMILIES = ("antiuav410", "synth_ir")
"""The dataset families with all of :data:`SPLITS` (Anti-UAV's ``antiuav`` has a test split only)."""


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

    def dataset_root(self, family: str) -> Path:
        """The folder holding the split folders of a family of :data:`DATASET_ROOT_FIELDS`."""
        return getattr(self, DATASET_ROOT_FIELDS[family])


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


def read_local_paths(path: Path) -> dict[str, str]:
    """The ``PATHS`` dict of a ``local.py`` (keys: :class:`EnvSettings` field names, values: folders).

    Raises:
        ConfigError: naming ``path``, when the file does not run, has no ``PATHS`` dict, or names an unknown key
            or a value that is not a path.
    """
    spec = importlib.util.spec_from_file_location("cmrtrack_local_paths", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        raise ConfigError(f"{path}: does not run ({type(err).__name__}: {err})") from err
    paths = getattr(module, "PATHS", None)
    if not isinstance(paths, dict):
        raise ConfigError(f"{path}: PATHS must be a dict of folder names to paths")
    known = [f.name for f in fields(EnvSettings)]
    unknown = sorted(str(key) for key in paths if key not in known)
    if unknown:
        raise ConfigError(f"{path}: unknown PATHS key(s) {', '.join(unknown)}; known: {', '.join(known)}")
    not_paths = sorted(key for key, value in paths.items() if not isinstance(value, (str, os.PathLike)))
    if not_paths:
        raise ConfigError(f"{path}: PATHS[{not_paths[0]!r}] must be a path string")
    return paths


def env_settings() -> EnvSettings:
    """Paths from ``lib/train/admin/local.py`` if present, else defaults under the repository root; then the
    ``CMRTRACK_DATA_DIR`` override."""
    settings = make_settings(REPO_ROOT, REPO_ROOT / "data", REPO_ROOT / "output")
    local_file = REPO_ROOT / "lib" / "train" / "admin" / "local.py"
    if local_file.is_file():
        paths = read_local_paths(local_file)
        settings = EnvSettings(**{f.name: Path(paths.get(f.name, getattr(settings, f.name)))
                                  for f in fields(EnvSettings)})
    data_dir = os.environ.get(DATA_DIR_VARIABLE)
    if data_dir:
        moved = make_settings(settings.workspace_dir, data_dir, settings.save_dir)
        settings = replace(settings, **{name: getattr(moved, name) for name in DATA_FIELDS})
    return settings
