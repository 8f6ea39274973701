"""One training process: config, model, actor, loaders, optimiser and trainer (OSTrack's ``train_script.py``).

Under torchrun (``WORLD_SIZE`` > 1 in the environment) the process joins the process group (gloo on CPU, nccl on
CUDA, one GPU per ``LOCAL_RANK``), wraps the network in DistributedDataParallel and reads its share of each epoch's
samples; only rank 0 writes checkpoints and logs.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from lib.registry import get_script
from lib.train.base_functions import build_dataloaders
from lib.train.optimization import get_optimizer_scheduler
from lib.train.actors.base_actor import BaseActor
from lib.train.admin.environment import env_settings
from lib.train.trainers import LTRTrainer, TrainSettings
from lib.train.trainers.base_trainer import seed_everything
from lib.train.trainers.ltr_trainer import to_device

LOGGER = logging.getLogger("lib.train")


@dataclass(frozen=True)
class TrainRequest:
    """What ``tracking/train.py`` asks for.

    Attributes:
        script: registered script name.
        config: experiment name under ``experiments/<script>/`` (or a yaml path).
        save_dir: output root (checkpoints, logs).
        seed: base seed.
        cfg_options: ``KEY=VALUE`` overrides.
        find_unused_parameters: force DistributedDataParallel's ``find_unused_parameters``; without it, the flag
            is set only when a probe step finds trainable parameters without gradient (OSTrack's unused
            ``backbone.cls_token`` and ``backbone.pos_embed``).
        synth_ir_dir: root of the ``SYNTH_IR_*`` datasets instead of ``env_settings().synth_ir_dir`` (the demo's
            and the study's ``--data``).
    """

    script: str
    config: str
    save_dir: Path
    seed: int = 42
    cfg_options: tuple[str, ...] = ()
    find_unused_parameters: bool = False
    synth_ir_dir: Path | None = None


@dataclass(frozen=True)
class ProcessInfo:
    """This process under torchrun (or the single process): ranks and device."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device


def init_process() -> ProcessInfo:
    """Join the process group when launched by torchrun with several processes; pick the device."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    cuda = torch.cuda.is_available()
    device = torch.device("cuda", local_rank) if cuda else torch.device("cpu")
    if cuda:
        torch.cuda.set_device(device)
    if world_size > 1:
        dist.init_process_group(backend="nccl" if cuda else "gloo", init_method="env://")
    return ProcessInfo(rank, world_size, local_rank, device)


def unused_parameters(actor: BaseActor, loader: Iterable, device: torch.device) -> list[str]:
    """Names of trainable parameters that get no gradient in one step on the loader's first batch.

    The probe leaves the global torch RNG, the gradients, the parameters and the buffers (BatchNorm statistics)
    as they were.
    """
    net = actor.net
    buffers = {name: value.clone() for name, value in net.named_buffers()}
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
        loss, _ = actor(to_device(next(iter(loader)), device))
        loss.backward()
    unused = [name for name, param in net.named_parameters() if param.requires_grad and param.grad is None]
    net.zero_grad(set_to_none=True)
    with torch.no_grad():
        for name, value in net.named_buffers():
            value.copy_(buffers[name])
    if unused:
        LOGGER.info("parameters without gradient (DDP find_unused_parameters on): %s", ", ".join(unused))
    return unused


def run(request: TrainRequest) -> None:
    """Train ``request.script`` with ``request.config``, resuming from its newest complete checkpoint."""
    spec = get_script(request.script)
    cfg = spec.load_config(request.config, list(request.cfg_options))
    proc = init_process()
    try:
        if proc.rank != 0:
            logging.getLogger().setLevel(logging.WARNING)
        seed_everything(request.seed + proc.rank)
        settings = TrainSettings(script=request.script, config_name=request.config, save_dir=request.save_dir,
                                 checkpoint_prefix=spec.checkpoint_prefix, seed=request.seed, rank=proc.rank,
                                 world_size=proc.world_size, device=proc.device)
        net = spec.build_model(cfg, training=True).to(proc.device)
        optimizer, scheduler = get_optimizer_scheduler(net, cfg)
        paths = env_settings()
        if request.synth_ir_dir is not None:
            paths = replace(paths, synth_ir_dir=Path(request.synth_ir_dir).resolve())
        train_loader, val_loader = build_dataloaders(cfg, request.seed, proc.rank, proc.world_size, paths)
        actor = spec.actor_class()(net, cfg)
        if proc.world_size > 1:
            unused = request.find_unused_parameters or bool(unused_parameters(actor, train_loader, proc.device))
            net = DistributedDataParallel(net, device_ids=[proc.local_rank] if proc.device.type == "cuda" else None,
                                          find_unused_parameters=unused)
            actor = spec.actor_class()(net, cfg)
        LOGGER.info("training %s/%s on %s x%d, %d iterations per epoch, saving to %s", request.script,
                    request.config, proc.device, proc.world_size, len(train_loader), settings.checkpoint_dir)
        LTRTrainer(actor, train_loader, val_loader, optimizer, scheduler, settings, cfg).train()
        if proc.world_size > 1:
            dist.barrier()  # no rank leaves the group while another still has collectives (or a checkpoint) going
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()
