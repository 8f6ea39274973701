"""Scripts (``ostrack``, ``cmrtrack``, ...) are found by name.

A script registers itself by defining ``SCRIPT = ScriptSpec(...)`` in ``lib/config/<name>/__init__.py``; nothing
else lists the scripts, so adding one never edits another. The spec names, as ``"module:attribute"`` strings that
are imported on first use, the model builder, the training actor, the test tracker and the test parameters.
"""
from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from lib.config.core import ConfigNode, apply_cfg_options, merge_experiment_file
from lib.utils.errors import ConfigError

if TYPE_CHECKING:
    from torch import nn

    from lib.test.parameter import TrackerParams

REPO_ROOT = Path(__file__).resolve().parents[1]
_NAME = re.compile(r"^[A-Za-z0-9_]+$")


def _resolve(target: str) -> Any:
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class ScriptSpec:
    """Where the parts of one tracking script live.

    Attributes:
        name: script name, equal to the folder names under ``lib/config`` and ``experiments``.
        config: module with ``default_config() -> ConfigNode``.
        model: ``build_<name>(cfg, training) -> nn.Module``.
        actor: training actor class ``Actor(net, cfg)``.
        tracker: test tracker class ``Tracker(params)``.
        parameters: ``parameters(config_name, ...) -> TrackerParams``.
        checkpoint_prefix: file prefix of checkpoints, ``<prefix>_ep0030.pth.tar`` as in OSTrack.
    """

    name: str
    config: str
    model: str
    actor: str
    tracker: str
    parameters: str
    checkpoint_prefix: str

    def default_config(self) -> ConfigNode:
        """Fresh defaults of this script."""
        return importlib.import_module(self.config).default_config()

    def experiment_file(self, config_name: str) -> Path:
        """``experiments/<script>/<config_name>.yaml``; ``config_name`` may be a path to a yaml file instead."""
        candidate = Path(config_name)
        if candidate.suffix in (".yaml", ".yml"):
            return candidate
        if not _NAME.match(config_name.replace("/", "_")) or ".." in config_name:
            raise ConfigError(f"invalid config name {config_name!r}")
        return REPO_ROOT / "experiments" / self.name / f"{config_name}.yaml"

    def load_config(self, config_name: str, options: list[str] | None = None) -> ConfigNode:
        """Defaults, merged with the experiment yaml, then ``--cfg-options`` overrides."""
        cfg = merge_experiment_file(self.default_config(), self.experiment_file(config_name))
        return apply_cfg_options(cfg, options)

    def build_model(self, cfg: ConfigNode, training: bool) -> nn.Module:
        """The script's ``nn.Module`` for ``cfg``; with ``training``, drop path on and MODEL.PRETRAIN_FILE loaded."""
        return _resolve(self.model)(cfg, training)

    def actor_class(self) -> type:
        """The actor (losses) class of the script."""
        return _resolve(self.actor)

    def tracker_class(self) -> type:
        """The test-time tracker class of the script."""
        return _resolve(self.tracker)

    def parameters_fn(self) -> Callable[..., TrackerParams]:
        """The script's test-parameter function (lib/test/parameter/<script>.py)."""
        return _resolve(self.parameters)


def get_script(name: str) -> ScriptSpec:
    """Return the spec registered in ``lib/config/<name>/__init__.py``; an unknown name raises ConfigError."""
    if not _NAME.match(name) or not (REPO_ROOT / "lib" / "config" / name / "__init__.py").is_file():
        available = sorted(p.parent.name for p in (REPO_ROOT / "lib" / "config").glob("*/__init__.py"))
        raise ConfigError(f"unknown script {name!r} (available: {', '.join(available)})")
    spec = getattr(importlib.import_module(f"lib.config.{name}"), "SCRIPT", None)
    if not isinstance(spec, ScriptSpec):
        raise ConfigError(f"lib/config/{name}/__init__.py does not define SCRIPT = ScriptSpec(...)")
    return spec
