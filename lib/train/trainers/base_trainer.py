"""Epoch loop, checkpoints and automatic resume, shared by the trainers.

Layout under ``save_dir`` (OSTrack's): checkpoints in ``checkpoints/train/<script>/<config>/<Prefix>_ep%04d.pth.tar``,
the log in ``logs/<script>-<config>.log`` and the per-iteration losses in ``logs/<script>-<config>.losses.jsonl``.

A checkpoint holds only tensors and plain Python values (it loads with ``torch.load(..., weights_only=True)``):
``net`` (state dict, unwrapped from DDP), ``optimizer``, ``scheduler``, ``scaler`` (the fp16 GradScaler's state, or
None), ``epoch``, ``net_type``, ``script``, ``config_name``, ``seed``, ``cfg`` (plain dict), ``rng`` (rank 0's torch,
CUDA, numpy and Python random states), ``rng_ranks`` (every rank's states under DDP, else None) and ``stats`` (the
epoch's averaged train/val stats). Files are written atomically on rank 0, after the epoch's validation and scheduler
step, so restoring one reproduces exactly the state an uninterrupted run had when it began the next epoch.

Resuming picks the newest checkpoint that loads; a truncated or corrupt file is skipped with a warning, and a run
whose checkpoints all fail to load stops instead of training over them. A checkpoint saved with another seed or
other settings (except the keys of :data:`RESUME_FREE_KEYS`) is refused rather than resumed.
"""
from __future__ import annotations

import json
import logging
import random
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from lib.config.core import ConfigNode, flatten
from lib.train.actors.base_actor import BaseActor
from lib.utils.checkpoint import safe_load
from lib.utils.errors import CheckpointError, DataError
from lib.utils.io import atomic_torch_save, atomic_write_text

LOGGER = logging.getLogger("lib.train")
CHECKPOINT_KEYS = ("net", "optimizer", "scheduler", "epoch", "rng")
# keys that may change between a run and its resumption: they do not change what is trained (a checkpoint replaces
# the pretrained weights)
RESUME_FREE_KEYS = frozenset({"TRAIN.NUM_WORKER", "TRAIN.PRINT_INTERVAL", "TRAIN.SAVE_INTERVAL",
                              "TRAIN.VAL_EPOCH_INTERVAL", "MODEL.PRETRAIN_FILE"})
RESEED_STRIDE = 100_003  # seed offset per epoch where the ranks' random streams cannot be restored


@dataclass(frozen=True)
class TrainSettings:
    """Where a run writes and which process this is.

    Attributes:
        script: script name (``ostrack``).
        config_name: experiment name (``vit_tiny_synth``), or a yaml path whose stem is then used.
        save_dir: output root.
        checkpoint_prefix: checkpoint file prefix (``OSTrack``).
        seed: base seed; process ``rank`` seeds with ``seed + rank``.
        rank: global rank under DDP, else 0.
        world_size: number of processes.
        device: device of the network and batches.
    """

    script: str
    config_name: str
    save_dir: Path
    checkpoint_prefix: str
    seed: int = 42
    rank: int = 0
    world_size: int = 1
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def config_label(self) -> str:
        """The config name as used in paths (``ablations/x`` -> ``ablations/x``, ``a/b.yaml`` -> ``b``)."""
        name = Path(self.config_name)
        return name.stem if name.suffix in (".yaml", ".yml") else self.config_name

    @property
    def checkpoint_dir(self) -> Path:
        return Path(self.save_dir) / "checkpoints" / "train" / self.script / self.config_label

    @property
    def log_stem(self) -> Path:
        return Path(self.save_dir) / "logs" / f"{self.script}-{self.config_label.replace('/', '-')}"

    @property
    def log_file(self) -> Path:
        return self.log_stem.with_name(self.log_stem.name + ".log")

    @property
    def loss_file(self) -> Path:
        return self.log_stem.with_name(self.log_stem.name + ".losses.jsonl")

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def checkpoint_path(self, epoch: int) -> Path:
        return self.checkpoint_dir / f"{self.checkpoint_prefix}_ep{epoch:04d}.pth.tar"


def capture_rng_state() -> dict[str, Any]:
    """This process's random states as tensors and plain values: torch CPU, CUDA (list), numpy and Python."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    version, state, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": [kind, [int(k) for k in keys], int(pos), int(has_gauss), float(cached)],
        "python": [version, list(state), gauss_next],
    }


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's and torch's (CPU and CUDA) global generators."""
    random.seed(seed)
    np.random.seed(seed % 2 ** 32)
    torch.manual_seed(seed)


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])
    kind, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    version, values, gauss_next = state["python"]
    random.setstate((version, tuple(values), gauss_next))


def unwrap(net: nn.Module) -> nn.Module:
    """The module inside a DistributedDataParallel wrapper, or ``net``."""
    return net.module if isinstance(net, nn.parallel.DistributedDataParallel) else net


def distributed() -> bool:
    return dist.is_available() and dist.is_initialized()


def state_dict_mismatch(net: nn.Module, state: dict[str, torch.Tensor]) -> list[str]:
    """Why ``state`` cannot be loaded strictly into ``net``: missing, unexpected and mis-shaped keys."""
    targets = net.state_dict()
    problems = [f"missing {name}" for name in targets if name not in state]
    problems += [f"unexpected {name}" for name in state if name not in targets]
    problems += [f"{name}: checkpoint {tuple(value.shape)} vs network {tuple(targets[name].shape)}"
                 for name, value in state.items() if name in targets and value.shape != targets[name].shape]
    return problems


def _parse_loss_lines(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """(line, record) pairs of a loss log, in order; a partial last line (a run killed while appending) is left
    out.

    Raises:
        DataError: naming ``path`` and the line, for a malformed line before the last or a record without an
            integer ``epoch``.
    """
    lines = path.read_text().splitlines() if path.is_file() else []
    pairs = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as err:
            if number == len(lines):
                break
            raise DataError(f"{path}:{number}: not a JSON record ({err.msg})") from err
        if not isinstance(record, dict) or not isinstance(record.get("epoch"), int):
            raise DataError(f"{path}:{number}: a loss record needs an integer 'epoch'")
        pairs.append((line, record))
    return pairs


class LossLog:
    """Per-iteration stats as JSON lines ``{"epoch", "iter", "Loss/total", ...}``, written by rank 0."""

    def __init__(self, path: Path, enabled: bool) -> None:
        self.path = path
        self.enabled = enabled

    def keep_until(self, epoch: int) -> None:
        """Drop the records of epochs after ``epoch`` (an interrupted epoch), and a partial last line."""
        if not self.enabled:
            return
        kept = [line for line, record in _parse_loss_lines(self.path) if record["epoch"] <= epoch]
        atomic_write_text(self.path, "".join(f"{line}\n" for line in kept))

    def append(self, record: dict[str, Any]) -> None:
        """Append one record as a JSON line (a kill mid-write leaves a partial last line, which readers skip)."""
        if self.enabled:
            with self.path.open("a") as handle:
                handle.write(json.dumps(record) + "\n")


def read_loss_log(path: str | Path) -> list[dict[str, Any]]:
    """The records of a loss log written by :class:`LossLog`, in order (see :func:`_parse_loss_lines`)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no loss log there")
    return [record for _, record in _parse_loss_lines(path)]


class BaseTrainer:
    """Runs epochs ``start..TRAIN.EPOCH``, where ``start`` follows the newest complete checkpoint.

    Subclasses implement :meth:`train_epoch`, which sets ``self.stats`` (plain ``{phase: {name: float}}``).
    """

    def __init__(self, actor: BaseActor, optimizer: torch.optim.Optimizer,
                 lr_scheduler: torch.optim.lr_scheduler.LRScheduler, settings: TrainSettings, cfg: ConfigNode,
                 scaler: torch.amp.GradScaler | None = None) -> None:
        self.actor = actor
        self.optimizer = optimizer
        self.lr_scheduler = lr_scheduler
        self.settings = settings
        self.cfg = cfg
        self.scaler = scaler
        self.epoch = 0
        self.stats: dict[str, dict[str, float]] = {}
        self.loss_log = LossLog(settings.loss_file, settings.is_main)

    def train(self) -> None:
        """Resume if possible, then train the remaining epochs, checkpointing every TRAIN.SAVE_INTERVAL epochs
        and after the last."""
        last = self.cfg.TRAIN.EPOCH
        self.epoch = self.load_latest_checkpoint()
        self.loss_log.keep_until(self.epoch)
        if self.epoch >= last:
            LOGGER.info("already trained for %d epochs (TRAIN.EPOCH %d): nothing to do", self.epoch, last)
        for epoch in range(self.epoch + 1, last + 1):
            self.epoch = epoch
            self.train_epoch()
            self.lr_scheduler.step()
            if epoch % self.cfg.TRAIN.SAVE_INTERVAL == 0 or epoch == last:
                self.save_checkpoint()

    def train_epoch(self) -> None:
        raise NotImplementedError

    @property
    def net(self) -> nn.Module:
        """The network, unwrapped from DDP."""
        return unwrap(self.actor.net)

    def checkpoint_state(self) -> dict[str, Any]:
        """The checkpoint of the current epoch (see the module docstring); collective under DDP."""
        rng = capture_rng_state()
        rng_ranks = None
        if distributed():
            rng_ranks = [None] * self.settings.world_size
            dist.all_gather_object(rng_ranks, rng)
        return {
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.lr_scheduler.state_dict(),
            "scaler": self.scaler.state_dict() if self.scaler is not None and self.scaler.is_enabled() else None,
            "epoch": self.epoch,
            "net_type": type(self.net).__name__,
            "script": self.settings.script,
            "config_name": self.settings.config_name,
            "seed": self.settings.seed,
            "cfg": self.cfg.to_dict(),
            "rng": rng,
            "rng_ranks": rng_ranks,
            "stats": self.stats,
        }

    def save_checkpoint(self) -> Path:
        """Write the current epoch's checkpoint atomically (rank 0; every rank takes part in gathering RNG)."""
        state = self.checkpoint_state()
        path = self.settings.checkpoint_path(self.epoch)
        if self.settings.is_main:
            atomic_torch_save(path, state)
            LOGGER.info("saved checkpoint %s", path)
        return path

    def checkpoint_candidates(self) -> list[tuple[int, Path]]:
        """``(epoch, path)`` of the checkpoint files of this run, newest first."""
        pattern = re.compile(rf"^{re.escape(self.settings.checkpoint_prefix)}_ep(\d+)\.pth\.tar$")
        folder = self.settings.checkpoint_dir
        found = [(int(m.group(1)), p) for p in folder.glob("*.pth.tar") if (m := pattern.match(p.name))]
        return sorted(found, reverse=True)

    def load_latest_checkpoint(self) -> int:
        """Restore the newest complete checkpoint; return its epoch (0 when there is none).

        Raises:
            CheckpointError: the newest complete checkpoint does not fit the network (another architecture) or was
                made by another run (:meth:`check_same_run`); checkpoint files exist and none of them loads (the
                run would otherwise start again over them).
        """
        candidates = self.checkpoint_candidates()
        for epoch, path in candidates:
            try:
                state = safe_load(path)
                missing = [key for key in CHECKPOINT_KEYS if key not in state]
                if missing:
                    raise CheckpointError(f"{path}: not a training checkpoint (missing {', '.join(missing)})")
            except CheckpointError as err:
                LOGGER.warning("skipping checkpoint: %s", err)
                continue
            self.restore(state, path)
            LOGGER.info("resumed from %s (epoch %d)", path, epoch)
            return int(state["epoch"])
        if candidates:
            raise CheckpointError(f"{candidates[0][1]}: none of the {len(candidates)} checkpoints of this run loads; "
                                  "move them away to train from the start")
        return 0

    def check_same_run(self, state: dict[str, Any], path: Path) -> None:
        """CheckpointError naming ``path`` unless ``state`` was saved by a run with this seed and config: the
        checkpoint's keys that this config has too must hold the same values, except the keys of
        :data:`RESUME_FREE_KEYS`, which do not change what is trained."""
        if "seed" in state and state["seed"] != self.settings.seed:
            raise CheckpointError(f"{path}: saved by a run with seed {state['seed']}, not {self.settings.seed}; "
                                  "use another --save_dir or the same seed")
        saved = flatten(state.get("cfg") or {})
        current = flatten(self.cfg.to_dict())
        changed = sorted(key for key in saved.keys() & current.keys()
                         if key not in RESUME_FREE_KEYS and saved[key] != current[key])
        if changed:
            first = changed[0]
            raise CheckpointError(f"{path}: saved with other settings ({len(changed)} key"
                                  f"{'s differ' if len(changed) > 1 else ' differs'}, first {first}: "
                                  f"{saved[first]!r}, now {current[first]!r}); use another --save_dir or the "
                                  "same settings")

    def restore(self, state: dict[str, Any], path: Path) -> None:
        """Load network, optimiser, scheduler, scaler, stats and this rank's RNG states from ``state`` (a checkpoint
        that fits the network and passes :meth:`check_same_run`). Where the checkpoint was saved with another number
        of processes than this run's and more than one runs now, every rank seeds its generators from the seed, its
        rank and the epoch instead."""
        problems = state_dict_mismatch(self.net, state["net"])
        if problems:
            raise CheckpointError(f"{path}: checkpoint does not fit the network {type(self.net).__name__} "
                                  f"({len(problems)} problems, first: {'; '.join(problems[:3])}); "
                                  "use another --save_dir for another architecture")
        self.check_same_run(state, path)
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr_scheduler.load_state_dict(state["scheduler"])
        if self.scaler is not None and state.get("scaler"):
            self.scaler.load_state_dict(state["scaler"])
        self.stats = state.get("stats") or {}
        ranks = state.get("rng_ranks")
        if ranks is not None and len(ranks) == self.settings.world_size:
            restore_rng_state(ranks[self.settings.rank])
        elif self.settings.world_size == 1:
            restore_rng_state(state["rng"])
        else:
            LOGGER.warning("%s was saved by %s process(es), this run has %d: random streams seeded afresh", path,
                           len(ranks) if ranks is not None else 1, self.settings.world_size)
            seed_everything(self.settings.seed + self.settings.rank + RESEED_STRIDE * int(state["epoch"]))
