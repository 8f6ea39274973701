"""Running a tracker over a dataset, sequentially or in worker processes, with resumable results.

Sequences whose results are complete are skipped, so a rerun after an interruption resumes. A sequence that fails
(an unreadable frame, a label problem, a tracker that cannot be built) is logged with a one-line message and left
without result files; the others go on, and :class:`RunSummary` lists the failures.

With ``threads > 0``, ``threads`` worker processes (``spawn`` start method, safe with CUDA) each build their own
tracker once, use one torch thread, and take sequences from a shared queue. On CUDA with ``num_gpus > 1``, worker
``k`` uses ``cuda:<k % num_gpus>``.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import queue
from dataclasses import dataclass, field

import torch

from lib.test.evaluation.datasets import Sequence
from lib.test.evaluation.tracker import Tracker
from lib.test.tracker.basetracker import BaseTracker
from lib.utils.errors import CmrError

logger = logging.getLogger(__name__)

_POLL_SECONDS = 1.0
# Worker processes name themselves in each line.
WORKER_LOG_FORMAT = "%(asctime)s %(levelname)s %(processName)s %(name)s: %(message)s"


@dataclass
class RunSummary:
    """Sequence names by outcome; ``failed`` maps a name to its one-line error."""

    completed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)

    def record(self, name: str, error: str | None) -> None:
        if error is None:
            self.completed.append(name)
        else:
            self.failed[name] = error

    def describe(self) -> str:
        """One line per failure after a count line."""
        lines = [f"{len(self.completed)} sequences tracked, {len(self.skipped)} skipped (complete), "
                 f"{len(self.failed)} failed"]
        lines += [f"failed {name}: {error}" for name, error in sorted(self.failed.items())]
        return "\n".join(lines)


def run_sequence(tracker_def: Tracker, tracker: BaseTracker, seq: Sequence) -> str | None:
    """Track and save one sequence; returns None, or the one-line error that made it fail."""
    try:
        tracker_def.run_sequence(tracker, seq)
    except CmrError as err:
        message = " ".join(str(err).split())
        logger.error("sequence %s failed: %s", seq.name, message)
        return message
    return None


def worker_device(device: str, worker_id: int, num_gpus: int) -> str:
    """``cuda`` spread over ``num_gpus`` devices by worker id; any other device unchanged."""
    if device == "cuda" and num_gpus > 1:
        return f"cuda:{worker_id % num_gpus}"
    return device


def _run_sequential(tracker_def: Tracker, sequences: list[Sequence], summary: RunSummary) -> None:
    tracker = tracker_def.create_tracker()
    for seq in sequences:
        summary.record(seq.name, run_sequence(tracker_def, tracker, seq))


def _worker(worker_id: int, tracker_def: Tracker, num_gpus: int, tasks: mp.Queue, results: mp.Queue) -> None:
    """Worker process: build one tracker, then track sequences from ``tasks`` until a ``None``."""
    logging.basicConfig(level=logging.INFO, format=WORKER_LOG_FORMAT)
    torch.set_num_threads(1)
    build_error: str | None = None
    try:
        tracker = tracker_def.create_tracker(worker_device(tracker_def.params.device, worker_id, num_gpus))
    except CmrError as err:
        build_error = f"cannot build the tracker: {' '.join(str(err).split())}"
        logger.error("%s", build_error)
    for seq in iter(tasks.get, None):
        error = build_error if build_error is not None else run_sequence(tracker_def, tracker, seq)
        results.put((seq.name, error))


def _drain(results: mp.Queue, outcomes: dict[str, str | None]) -> None:
    while True:
        try:
            name, error = results.get_nowait()
        except queue.Empty:
            return
        outcomes[name] = error


def _run_parallel(tracker_def: Tracker, sequences: list[Sequence], threads: int, num_gpus: int,
                  summary: RunSummary) -> None:
    ctx = mp.get_context("spawn")
    tasks, results = ctx.Queue(), ctx.Queue()
    workers = [ctx.Process(target=_worker, args=(k, tracker_def, num_gpus, tasks, results), daemon=True,
                           name=f"tracker-{k}") for k in range(min(threads, len(sequences)))]
    for seq in sequences:
        tasks.put(seq)
    for _ in workers:
        tasks.put(None)
    for worker in workers:
        worker.start()
    outcomes: dict[str, str | None] = {}
    while len(outcomes) < len(sequences):
        try:
            name, error = results.get(timeout=_POLL_SECONDS)
            outcomes[name] = error
        except queue.Empty:
            if not any(worker.is_alive() for worker in workers):
                _drain(results, outcomes)
                break
    for worker in workers:
        worker.join()
    for seq in sequences:
        summary.record(seq.name, outcomes.get(seq.name, "the worker process ended before this sequence was done"))


def run_dataset(sequences: list[Sequence], tracker_def: Tracker, threads: int = 0, num_gpus: int = 1) -> RunSummary:
    """Track every sequence that has no complete results; ``threads == 0`` runs in this process.

    Raises:
        CmrError: the tracker cannot be built (``threads == 0``; in workers this fails each sequence instead).
    """
    summary = RunSummary()
    pending = []
    for seq in sequences:
        if tracker_def.is_complete(seq):
            logger.info("%s: complete results found, skipped", seq.name)
            summary.skipped.append(seq.name)
        else:
            pending.append(seq)
    if pending and threads > 0:
        _run_parallel(tracker_def, pending, threads, num_gpus, summary)
    elif pending:
        _run_sequential(tracker_def, pending, summary)
    return summary
