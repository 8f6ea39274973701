"""The training loop of one epoch: train iterations, optional validation, progress, logs and mixed precision.

Mixed precision (``TRAIN.AMP``): the forward pass runs under ``torch.autocast`` with ``TRAIN.AMP_DTYPE``; losses
are computed in float32 (see :class:`~lib.train.actors.base_actor.BaseActor`). On CPU only bf16 is possible and
only on CPUs with bf16 matrix instructions (AMX or AVX512-BF16), otherwise the run warns and trains in fp32. On
CUDA, bf16 or fp16, the latter with a GradScaler.
"""
from __future__ import annotations

import logging
import time
from contextlib import AbstractContextManager, nullcontext
from typing import Any, Iterable

import torch
import torch.distributed as dist
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from lib.config.core import ConfigNode
from lib.train.actors.base_actor import BaseActor
from lib.train.trainers.base_trainer import BaseTrainer, TrainSettings, distributed
from lib.utils.errors import CmrError, ConfigError

LOGGER = logging.getLogger("lib.train")
AMP_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def cpu_has_bf16() -> bool:
    """True when this CPU has bf16 matrix/dot-product instructions (AMX tiles or AVX512-BF16)."""
    checks = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in checks)


def amp_dtype(cfg: ConfigNode, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of TRAIN.AMP / TRAIN.AMP_DTYPE on ``device``, or None for fp32.

    Raises:
        ConfigError: unknown TRAIN.AMP_DTYPE, or fp16 on CPU.
    """
    if not cfg.TRAIN.AMP:
        return None
    name = cfg.TRAIN.AMP_DTYPE
    if name not in AMP_DTYPES:
        raise ConfigError(f"TRAIN.AMP_DTYPE: unknown dtype {name!r} (expected one of {sorted(AMP_DTYPES)})")
    if device.type == "cpu":
        if name == "fp16":
            raise ConfigError("TRAIN.AMP_DTYPE: fp16 needs CUDA; use bf16 on CPU")
        if not cpu_has_bf16():
            LOGGER.warning("TRAIN.AMP: this CPU has no bf16 matrix instructions, training in fp32")
            return None
    elif name == "bf16" and not torch.cuda.is_bf16_supported():
        LOGGER.warning("TRAIN.AMP: this GPU does not support bf16, training in fp32")
        return None
    return AMP_DTYPES[name]


def make_scaler(dtype: torch.dtype | None, device: torch.device) -> torch.amp.GradScaler:
    """A GradScaler, enabled only for fp16 autocast."""
    return torch.amp.GradScaler(device.type, enabled=dtype == torch.float16)


def to_device(data: dict[str, Any], device: torch.device) -> dict[str, Any]:
    """Tensors of a batch moved to ``device``; other values unchanged."""
    return {k: v.to(device, non_blocking=True) if torch.is_tensor(v) else v for k, v in data.items()}


class StatsMeter:
    """Sample-weighted averages of the per-batch stats, and the count of replaced (skipped) samples."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.samples = 0
        self.skipped = 0

    def update(self, stats: dict[str, float], batch_size: int, skipped: int) -> None:
        for name, value in stats.items():
            self.sums[name] = self.sums.get(name, 0.0) + value * batch_size
        self.samples += batch_size
        self.skipped += skipped

    def averages(self) -> dict[str, float]:
        """Averages over all processes under DDP (a collective call); ``skipped`` is the summed count."""
        names = sorted(self.sums)
        totals = torch.tensor([self.sums[n] for n in names] + [self.samples, self.skipped], dtype=torch.float64)
        if distributed():
            totals = totals.to(_collective_device())
            dist.all_reduce(totals)
            totals = totals.cpu()
        samples = max(float(totals[-2]), 1.0)
        result = {name: float(totals[i]) / samples for i, name in enumerate(names)}
        result["skipped"] = float(totals[-1])
        return result


def _collective_device() -> torch.device:
    return torch.device("cuda", torch.cuda.current_device()) if dist.get_backend() == "nccl" else torch.device("cpu")


class LTRTrainer(BaseTrainer):
    """Trains with ``actor`` on ``train_loader``; validates on ``val_loader`` every TRAIN.VAL_EPOCH_INTERVAL epochs.

    Loaders yield batch dicts (see :class:`~lib.train.actors.ostrack.OSTrackActor`), may carry ``skipped`` (B,)
    counts of replaced corrupt samples, and may have ``set_epoch(epoch)``, called before each epoch.
    """

    def __init__(self, actor: BaseActor, train_loader: Iterable, val_loader: Iterable | None,
                 optimizer: torch.optim.Optimizer, lr_scheduler: torch.optim.lr_scheduler.LRScheduler,
                 settings: TrainSettings, cfg: ConfigNode) -> None:
        self.dtype = amp_dtype(cfg, settings.device)
        super().__init__(actor, optimizer, lr_scheduler, settings, cfg, make_scaler(self.dtype, settings.device))
        self.train_loader = train_loader
        self.val_loader = val_loader

    def train(self) -> None:
        """:meth:`BaseTrainer.train` with the log file attached (rank 0) and logging kept off the progress bars."""
        handler, level = None, LOGGER.level
        if self.settings.is_main:
            self.settings.log_file.parent.mkdir(parents=True, exist_ok=True)
            handler = logging.FileHandler(self.settings.log_file)
            handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
            LOGGER.addHandler(handler)
            LOGGER.setLevel(logging.INFO)
        try:
            with logging_redirect_tqdm([logging.getLogger()]):
                super().train()
        finally:
            if handler is not None:
                LOGGER.removeHandler(handler)
                handler.close()
                LOGGER.setLevel(level)

    def train_epoch(self) -> None:
        """One epoch of training, then validation when due; sets ``self.stats`` and logs the averages."""
        self.stats = {"train": self.cycle_dataset(self.train_loader, training=True)}
        interval = self.cfg.TRAIN.VAL_EPOCH_INTERVAL
        due = interval > 0 and (self.epoch % interval == 0 or self.epoch == self.cfg.TRAIN.EPOCH)
        if self.val_loader is not None and due:
            self.stats["val"] = self.cycle_dataset(self.val_loader, training=False)
        for phase, stats in self.stats.items():
            LOGGER.info("epoch %d %s: %s", self.epoch, phase, format_stats(stats))

    def autocast(self) -> AbstractContextManager:
        if self.dtype is None:
            return nullcontext()
        return torch.autocast(device_type=self.settings.device.type, dtype=self.dtype)

    def cycle_dataset(self, loader: Iterable, training: bool) -> dict[str, float]:
        """Run one pass over ``loader``; return the averaged stats (and ``lr`` of each group when training)."""
        if hasattr(loader, "set_epoch"):
            loader.set_epoch(self.epoch)
        self.actor.train(training)
        meter = StatsMeter()
        phase = "train" if training else "val"
        bar = tqdm(loader, total=_length(loader), desc=f"{phase} {self.epoch}/{self.cfg.TRAIN.EPOCH}",
                   disable=not self.settings.is_main, dynamic_ncols=True, leave=False)
        start = time.perf_counter()
        with torch.set_grad_enabled(training):
            for iteration, data in enumerate(bar, 1):
                stats = self.step(to_device(data, self.settings.device), training, iteration)
                batch = int(data["search_images"].shape[0])
                meter.update(stats, batch, int(data["skipped"].sum()) if "skipped" in data else 0)
                rate = meter.samples * self.settings.world_size / max(time.perf_counter() - start, 1e-9)
                bar.set_postfix({"loss": f"{stats['Loss/total']:.4f}", "samples/s": f"{rate:.1f}"}, refresh=False)
                if training:
                    self.loss_log.append({"epoch": self.epoch, "iter": iteration, **stats})
                if iteration % max(self.cfg.TRAIN.PRINT_INTERVAL, 1) == 0:
                    LOGGER.info("[%s: %d, %d/%s] samples/s %.1f, %s", phase, self.epoch, iteration,
                                _length(loader), rate, format_stats(stats))
        bar.close()
        averages = meter.averages()
        if training:
            averages.update({f"lr/{g.get('name', i)}": g["lr"] for i, g in enumerate(self.optimizer.param_groups)})
        return averages

    def step(self, data: dict[str, Any], training: bool, iteration: int) -> dict[str, float]:
        """Forward (under autocast), and when ``training`` backward, gradient clipping and the optimiser step."""
        with self.autocast():
            loss, stats = self.actor(data)
        if not torch.isfinite(loss):
            raise CmrError(f"non-finite loss ({float(loss)}) at epoch {self.epoch} iteration {iteration}; "
                           "lower TRAIN.LR or turn TRAIN.AMP off")
        if training:
            self.optimizer.zero_grad(set_to_none=True)
            self.scaler.scale(loss).backward()
            if self.cfg.TRAIN.GRAD_CLIP_NORM > 0:
                self.scaler.unscale_(self.optimizer)
                torch.nn.utils.clip_grad_norm_(self.actor.net.parameters(), self.cfg.TRAIN.GRAD_CLIP_NORM)
            self.scaler.step(self.optimizer)
            self.scaler.update()
        return stats


def format_stats(stats: dict[str, float]) -> str:
    """``"name: value, ..."`` with 5 significant digits, for the log."""
    return ", ".join(f"{name}: {value:.5g}" for name, value in stats.items())


def _length(loader: Iterable) -> int | None:
    try:
        return len(loader)  # type: ignore[arg-type]
    except TypeError:
        return None
