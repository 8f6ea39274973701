"""Data loaders whose samples depend only on ``(seed, epoch, index)``.

:class:`EpochSampler` yields ``(epoch, index)`` keys for :class:`~lib.train.data.sampler.TrackingSampler`; the epoch
travels with each key, so worker processes (persistent or not) need no state from the main process. With
``world_size > 1`` the epoch's indices are split over ranks by a ``DistributedSampler`` (rank ``r`` gets
``r, r + W, ...``), which ``set_epoch`` also updates.
"""
from __future__ import annotations

from typing import Iterator

import cv2
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler


class EpochSampler(Sampler):
    """Yields ``(epoch, index)`` for this rank's share of ``range(num_samples)``.

    Args:
        num_samples: samples per epoch over all ranks.
        rank, world_size: this process and the number of processes.
        fixed_epoch: if given, ``set_epoch`` leaves the sampled epoch at this value (validation).
    """

    def __init__(self, num_samples: int, rank: int = 0, world_size: int = 1, fixed_epoch: int | None = None) -> None:
        self.num_samples = int(num_samples)
        self.fixed_epoch = fixed_epoch
        self.epoch = 0 if fixed_epoch is None else fixed_epoch
        self.distributed = (DistributedSampler(range(self.num_samples), num_replicas=world_size, rank=rank,
                                               shuffle=False, drop_last=True) if world_size > 1 else None)

    def set_epoch(self, epoch: int) -> None:
        """Draw the samples of ``epoch`` from now on (unless the epoch is fixed)."""
        if self.fixed_epoch is None:
            self.epoch = int(epoch)
        if self.distributed is not None:
            self.distributed.set_epoch(int(epoch))

    def indices(self) -> Iterator[int]:
        """This rank's sample indices."""
        return iter(self.distributed) if self.distributed is not None else iter(range(self.num_samples))

    def __iter__(self) -> Iterator[tuple[int, int]]:
        epoch = self.epoch
        return ((epoch, index) for index in self.indices())

    def __len__(self) -> int:
        return len(self.distributed) if self.distributed is not None else self.num_samples


WORKER_START = "spawn"
"""Workers start as fresh interpreters: a forked worker inherits the thread pools of OpenCV and OpenMP in whatever
state the parent left them, and hangs in its first call into them once the parent has run multithreaded work
(tracking, then training again in one process, as the study does)."""


def init_worker(worker_id: int) -> None:
    """Keep each DataLoader worker on one thread (torch and OpenCV); the data do not depend on it."""
    del worker_id
    torch.set_num_threads(1)
    cv2.setNumThreads(1)


class LTRLoader(DataLoader):
    """OSTrack's ``LTRLoader``: a DataLoader with a name, a ``training`` flag and ``set_epoch``.

    Batches are dicts of stacked tensors (default collate); incomplete last batches are dropped.

    Args:
        name: ``"train"`` or ``"val"``.
        dataset: the sampler dataset, indexed by ``(epoch, index)``.
        sampler: yields this rank's keys.
        training: whether this loader feeds training steps.
        batch_size: samples per batch and process.
        num_workers: worker processes (0: load in the main process).
        seed: seeds the loader's own torch generator, so iterating never consumes the global torch RNG.
    """

    def __init__(self, name: str, dataset: Dataset, sampler: EpochSampler, training: bool, batch_size: int,
                 num_workers: int, seed: int) -> None:
        super().__init__(dataset, batch_size=batch_size, sampler=sampler, num_workers=num_workers,
                         drop_last=True, pin_memory=torch.cuda.is_available(), worker_init_fn=init_worker,
                         persistent_workers=num_workers > 0, generator=torch.Generator().manual_seed(seed),
                         multiprocessing_context=WORKER_START if num_workers > 0 else None)
        self.name = name
        self.training = training

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch whose samples the next iteration yields."""
        self.sampler.set_epoch(epoch)
