"""Test parameters of the ``cmrtrack`` script."""
from __future__ import annotations

from pathlib import Path

from lib.test.parameter import TrackerParams, build_parameters


def parameters(config_name: str, cfg_options: list[str] | None = None, checkpoint: str | Path | None = None,
               device: str | None = None, precision: str = "fp32",
               save_dir: str | Path | None = None) -> TrackerParams:
    """See :func:`lib.test.parameter.build_parameters`."""
    return build_parameters("cmrtrack", config_name, cfg_options, checkpoint, device, precision, save_dir)
