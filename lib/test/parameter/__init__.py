"""Test-time parameters of a tracking script, shared by every script's ``parameters`` function.

``build_parameters(script, config_name, ...)`` does the work; ``lib/test/parameter/<script>.py`` only names its
script, so a new script's parameters module is one call.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from lib.config.core import ConfigNode
from lib.registry import get_script
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError

PRECISIONS: dict[str, torch.dtype] = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


@dataclass(frozen=True)
class TrackerParams:
    """Everything a test tracker needs; plain values only, so it pickles into worker processes.

    Attributes:
        script: script name (``ostrack``, ``cmrtrack``).
        config_name: experiment name as given (``vitb_256``, or a yaml path).
        cfg: the merged configuration.
        template_factor, template_size: template crop side = ``ceil(sqrt(w * h) * factor)``, resized to size.
        search_factor, search_size: the same for the search crop.
        checkpoint: network weights (key ``net``).
        device: ``cpu``, ``cuda`` or ``cuda:<i>``.
        precision: ``fp32``, ``bf16`` or ``fp16`` (network and inputs are cast to it).
    """

    script: str
    config_name: str
    cfg: ConfigNode
    template_factor: float
    template_size: int
    search_factor: float
    search_size: int
    checkpoint: Path
    device: str
    precision: str

    @property
    def dtype(self) -> torch.dtype:
        return PRECISIONS[self.precision]


def config_label(config_name: str) -> str:
    """Folder name of an experiment: the name itself, or the stem of a yaml path."""
    path = Path(config_name)
    return path.stem if path.suffix in (".yaml", ".yml") else config_name


def resolve_device(device: str | None) -> str:
    """``None`` -> ``cuda`` when available, else ``cpu``; a CUDA device without CUDA raises ConfigError."""
    if device is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"--device {device}: CUDA is not available on this machine")
    if device != "cpu" and not device.startswith("cuda"):
        raise ConfigError(f"--device {device!r}: expected cpu or cuda")
    return device


def check_precision(precision: str, device: str) -> str:
    """Return ``precision`` if it is known and usable on ``device`` (fp16 needs CUDA)."""
    if precision not in PRECISIONS:
        raise ConfigError(f"--precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
    if precision == "fp16" and not device.startswith("cuda"):
        raise ConfigError("--precision fp16 needs --device cuda (use bf16 on the CPU)")
    return precision


def default_checkpoint(script: str, config_name: str, epoch: int, save_dir: str | Path | None = None) -> Path:
    """``<save_dir>/checkpoints/train/<script>/<config>/<Prefix>_ep<epoch:04d>.pth.tar``, as the trainer writes.

    ``save_dir`` defaults to ``env_settings().save_dir``.
    """
    root = env_settings().checkpoints_dir if save_dir is None else Path(save_dir) / "checkpoints" / "train"
    prefix = get_script(script).checkpoint_prefix
    return root / script / config_label(config_name) / f"{prefix}_ep{epoch:04d}.pth.tar"


def build_parameters(script: str, config_name: str, cfg_options: list[str] | None = None,
                     checkpoint: str | Path | None = None, device: str | None = None, precision: str = "fp32",
                     save_dir: str | Path | None = None) -> TrackerParams:
    """Test parameters of ``script`` with experiment ``config_name`` (plus ``--cfg-options`` overrides).

    The checkpoint defaults to :func:`default_checkpoint` at ``TEST.EPOCH``; it is not opened here.

    Raises:
        ConfigError: ``TEST.TEMPLATE_SIZE`` or ``TEST.SEARCH_SIZE`` differs from the ``DATA`` size the network was
            built for (its position embeddings and score map have that size), or a bad device or precision.
    """
    cfg = get_script(script).load_config(config_name, cfg_options)
    for crop in ("TEMPLATE", "SEARCH"):
        tested, trained = int(cfg.TEST[f"{crop}_SIZE"]), int(cfg.DATA[crop].SIZE)
        if tested != trained:
            raise ConfigError(f"{config_name}: TEST.{crop}_SIZE is {tested} but DATA.{crop}.SIZE, the size the network "
                              f"is built for, is {trained}")
    device = resolve_device(device)
    return TrackerParams(
        script=script,
        config_name=config_name,
        cfg=cfg,
        template_factor=float(cfg.TEST.TEMPLATE_FACTOR),
        template_size=int(cfg.TEST.TEMPLATE_SIZE),
        search_factor=float(cfg.TEST.SEARCH_FACTOR),
        search_size=int(cfg.TEST.SEARCH_SIZE),
        checkpoint=Path(checkpoint) if checkpoint else default_checkpoint(script, config_name, cfg.TEST.EPOCH,
                                                                          save_dir),
        device=device,
        precision=check_precision(precision, device),
    )
