"""Nested configuration with attribute access, strict yaml merging and ``KEY=VALUE`` overrides.

A script's defaults (``lib/config/<script>/config.py``) define every key that exists and the type of its value.
Experiment yaml files and ``--cfg-options`` may only change existing keys, to values of the same type; anything
else is a :class:`~lib.utils.errors.ConfigError` naming the key and the file.
"""
from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from lib.utils.errors import ConfigError


class ConfigNode(dict):
    """A dict whose keys can also be read and written as attributes (``cfg.MODEL.BACKBONE.TYPE``)."""

    def __init__(self, mapping: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        for key, value in (mapping or {}).items():
            self[key] = ConfigNode(value) if isinstance(value, Mapping) else value

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError as err:
            raise AttributeError(f"config has no key {name!r}") from err

    def __setattr__(self, name: str, value: Any) -> None:
        self[name] = ConfigNode(value) if isinstance(value, Mapping) and not isinstance(value, ConfigNode) else value

    def __deepcopy__(self, memo: dict) -> "ConfigNode":
        return ConfigNode(copy.deepcopy(dict(self), memo))

    def clone(self) -> "ConfigNode":
        """Return a deep copy."""
        return copy.deepcopy(self)

    def to_dict(self) -> dict:
        """Return a plain nested dict (for yaml dumps and checkpoints)."""
        return {k: v.to_dict() if isinstance(v, ConfigNode) else copy.deepcopy(v) for k, v in self.items()}

    def get_path(self, dotted: str) -> Any:
        """Return the value at a dotted key such as ``"MODEL.BACKBONE.TYPE"``."""
        node: Any = self
        for part in dotted.split("."):
            if not isinstance(node, ConfigNode) or part not in node:
                raise ConfigError(f"unknown config key {dotted!r}")
            node = node[part]
        return node

    def choice(self, dotted: str, allowed: tuple[str, ...]) -> str:
        """The value at ``dotted``, which must be one of ``allowed`` (ConfigError naming the key otherwise)."""
        value = self.get_path(dotted)
        if value not in allowed:
            raise ConfigError(f"{dotted} must be one of {', '.join(allowed)}, got {value!r}")
        return value


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config dict as dotted keys: ``{"TRAIN": {"LR": 1e-4}}`` -> ``{"TRAIN.LR": 1e-4}``."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _coerce(key: str, default: Any, value: Any, source: str) -> Any:
    """Check that ``value`` may replace ``default`` at ``key``; return it (ints widen to floats)."""
    if default is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and _FLOAT.match(value.strip()):  # PyYAML reads "1e-3" as a string
            return float(value)
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, (list, tuple)):
        if isinstance(value, (list, tuple)):
            return _coerce_items(key, default, list(value), source)
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
    elif isinstance(value, type(default)):
        return value
    raise ConfigError(
        f"{source}: config key {key} expects {type(default).__name__}, got {type(value).__name__} {value!r}"
    )


def _coerce_items(key: str, default: list | tuple, value: list, source: str) -> list:
    """``value`` with each item checked against the type of the items of ``default`` (where all of them have one
    type; an empty default accepts any list). Numbers replace numbers: an int default's items may be floats
    (``DATASETS_RATIO: [0.7, 0.3]`` for the default ``[1]``)."""
    kinds = {type(item) for item in default}
    if len(kinds) != 1:
        return value
    template = float(default[0]) if kinds == {int} else default[0]
    return [item if kinds == {int} and isinstance(item, int) and not isinstance(item, bool)
            else _coerce(f"{key}[{index}]", template, item, source) for index, item in enumerate(value)]


def merge_into(cfg: ConfigNode, updates: Mapping[str, Any], source: str, prefix: str = "") -> None:
    """Merge ``updates`` into ``cfg`` in place; unknown keys and mistyped values raise ConfigError."""
    for key, value in updates.items():
        full = f"{prefix}{key}"
        if key not in cfg:
            raise ConfigError(f"{source}: unknown config key {full}")
        current = cfg[key]
        if isinstance(current, ConfigNode):
            if not isinstance(value, Mapping):
                raise ConfigError(f"{source}: config key {full} is a section, got {type(value).__name__} {value!r}")
            merge_into(current, value, source, prefix=f"{full}.")
        else:
            if isinstance(value, Mapping):
                raise ConfigError(f"{source}: config key {full} is a value, got a section")
            cfg[key] = _coerce(full, current, value, source)


def load_yaml(path: str | Path) -> dict:
    """Read a yaml mapping from ``path``; a missing, unparsable or non-mapping file raises ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: invalid yaml ({' '.join(str(err).split())})") from err
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping of config sections, got {type(data).__name__}")
    return dict(data)


BASE_KEY = "_BASE_"


def merge_experiment_file(cfg: ConfigNode, path: str | Path, _seen: tuple[Path, ...] = ()) -> ConfigNode:
    """Merge an experiment yaml into ``cfg`` in place and return it.

    A file may start from another one with ``_BASE_: <path relative to this file>`` (used by the ablation configs,
    which list only what they change); the base is merged first. Cycles raise ConfigError.
    """
    path = Path(path).resolve()
    if path in _seen:
        raise ConfigError(f"{path}: {BASE_KEY} chain loops back to this file")
    data = load_yaml(path)
    base = data.pop(BASE_KEY, None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{path}: {BASE_KEY} must be a file path, got {base!r}")
        merge_experiment_file(cfg, path.parent / base, _seen + (path,))
    merge_into(cfg, data, source=str(path))
    return cfg


def parse_cfg_options(options: Iterable[str] | None) -> dict:
    """Turn ``["TRAIN.LR=1e-3", "MODEL.CMR.ALPHA=0"]`` into a nested dict; values are parsed as yaml, and an empty
    value (``MODEL.PRETRAIN_FILE=``) is the empty string."""
    nested: dict = {}
    for option in options or []:
        if "=" not in option:
            raise ConfigError(f"--cfg-options: expected KEY=VALUE, got {option!r}")
        key, raw = option.split("=", 1)
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as err:
            raise ConfigError(f"--cfg-options: cannot parse value of {key}: {raw!r}") from err
        node = nested
        parts = key.strip().split(".")
        for depth, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--cfg-options: {key} needs {'.'.join(parts[:depth + 1])} to be a section, but "
                                  "another option gives it a value")
        if isinstance(node.get(parts[-1]), dict):
            raise ConfigError(f"--cfg-options: {key} gives a value to a section that other options set keys of")
        node[parts[-1]] = value
    return nested


def apply_cfg_options(cfg: ConfigNode, options: Iterable[str] | None) -> ConfigNode:
    """Apply ``--cfg-options`` overrides to ``cfg`` in place and return it."""
    merge_into(cfg, parse_cfg_options(options), source="--cfg-options")
    return cfg
