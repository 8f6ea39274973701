"""Optimiser and learning-rate schedule of the trainers (OSTrack's ``get_optimizer_scheduler``).

AdamW with two named parameter groups: ``backbone`` (parameters under ``backbone``, learning rate
``TRAIN.LR * TRAIN.BACKBONE_MULTIPLIER``) and ``others`` (``TRAIN.LR``); parameters that do not require gradients
are left out. The schedule multiplies each group's rate by a factor of ``k``, the number of completed epochs
(the scheduler is stepped once after each epoch, so epoch ``k + 1`` trains with factor(k)):

- ``step``: ``DECAY_RATE ** (k // LR_DROP_EPOCH)``;
- ``cosine``: ``MIN_LR_RATIO + (1 - MIN_LR_RATIO) * (1 + cos(pi * k / EPOCH)) / 2``;
- with ``WARMUP_EPOCHS = W > 0``, the factor is further multiplied by ``(k + 1) / (W + 1)`` for ``k < W``.
"""
from __future__ import annotations

import math
from typing import Callable

import torch
from torch import nn
from torch.optim.lr_scheduler import LambdaLR

from lib.config.core import ConfigNode
from lib.utils.errors import ConfigError

SCHEDULES = ("step", "cosine")


def parameter_groups(net: nn.Module, cfg: ConfigNode) -> list[dict]:
    """The ``others`` and ``backbone`` groups (named by their ``name`` key) of the trainable parameters."""
    backbone, others = [], []
    for name, param in net.named_parameters():
        if param.requires_grad:
            (backbone if name.startswith("backbone") else others).append(param)
    groups = [{"name": "others", "params": others, "lr": cfg.TRAIN.LR},
              {"name": "backbone", "params": backbone, "lr": cfg.TRAIN.LR * cfg.TRAIN.BACKBONE_MULTIPLIER}]
    return [group for group in groups if group["params"]]


def lr_factor(cfg: ConfigNode) -> Callable[[int], float]:
    """The schedule's factor as a function of the number of completed epochs (see the module docstring)."""
    sched = cfg.TRAIN.SCHEDULER
    if sched.TYPE not in SCHEDULES:
        raise ConfigError(f"TRAIN.SCHEDULER.TYPE: unknown schedule {sched.TYPE!r} (expected one of {SCHEDULES})")
    if sched.TYPE == "step" and cfg.TRAIN.LR_DROP_EPOCH < 1:
        raise ConfigError(f"TRAIN.LR_DROP_EPOCH must be >= 1, got {cfg.TRAIN.LR_DROP_EPOCH}")
    epochs, warmup = max(cfg.TRAIN.EPOCH, 1), sched.WARMUP_EPOCHS

    def factor(done: int) -> float:
        if sched.TYPE == "step":
            value = sched.DECAY_RATE ** (done // cfg.TRAIN.LR_DROP_EPOCH)
        else:
            value = sched.MIN_LR_RATIO + (1 - sched.MIN_LR_RATIO) * (1 + math.cos(math.pi * done / epochs)) / 2
        return value * (done + 1) / (warmup + 1) if done < warmup else value

    return factor


def get_optimizer_scheduler(net: nn.Module, cfg: ConfigNode) -> tuple[torch.optim.Optimizer, LambdaLR]:
    """AdamW over :func:`parameter_groups` of ``net`` (unwrapped from DDP) and the per-epoch schedule.

    Raises:
        ConfigError: unknown TRAIN.OPTIMIZER or TRAIN.SCHEDULER.TYPE.
    """
    if cfg.TRAIN.OPTIMIZER.upper() != "ADAMW":
        raise ConfigError(f"TRAIN.OPTIMIZER: unknown optimizer {cfg.TRAIN.OPTIMIZER!r} (expected ADAMW)")
    factor = lr_factor(cfg)
    optimizer = torch.optim.AdamW(parameter_groups(net, cfg), lr=cfg.TRAIN.LR, weight_decay=cfg.TRAIN.WEIGHT_DECAY)
    return optimizer, LambdaLR(optimizer, factor)
