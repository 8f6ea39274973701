"""Load benchmarks: resident memory over a long tracked sequence, and the training loader against the step.

    python tracking/benchmark_load.py memory [--frames 10000] [--script cmrtrack] [--config vit_tiny_synth]
    python tracking/benchmark_load.py loader [--script cmrtrack] [--config vit_tiny_synth] [--workers 2]

``memory`` writes one synthetic sequence of ``--frames`` frames (kept for reruns) under ``--out``, tracks it from
disk with the script's test tracker (random weights: memory does not depend on them) and prints the resident set
size every ``--every`` frames, from ``/proc/self/status`` (Linux).

``loader`` times, on the synthetic train split, (a) the train loader alone with ``--workers`` processes, (b) the
training step alone on one batch held in memory, and (c) the two together as in training, where the time the step
waits for its next batch is the loader's stall. Rates are samples per second after ``--warmup`` batches.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import _init_paths  # noqa: F401
import numpy as np
import torch

from lib.registry import REPO_ROOT, get_script
from lib.synthetic import FrameRange, generate_dataset
from lib.test.evaluation.datasets import get_dataset
from lib.test.evaluation.tracker import track_sequence
from lib.train.base_functions import build_dataloaders
from lib.train.optimization import get_optimizer_scheduler
from lib.train.trainers import LTRTrainer, TrainSettings
from lib.utils.errors import ConfigError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("memory", "loader"))
    parser.add_argument("--script", default="cmrtrack")
    parser.add_argument("--config", default="vit_tiny_synth")
    parser.add_argument("--frames", type=int, default=10000, help="memory: length of the tracked sequence")
    parser.add_argument("--every", type=int, default=1000, help="memory: frames between two readings")
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "bench_long"), help="memory: sequence folder")
    parser.add_argument("--workers", type=int, default=2, help="loader: DataLoader worker processes")
    parser.add_argument("--batches", type=int, default=40, help="loader: timed batches of each measurement")
    parser.add_argument("--warmup", type=int, default=3, help="loader: batches left out of each timing")
    return parser.parse_args()


def rss_mib() -> float:
    """Resident set size of this process in MiB (``VmRSS`` of ``/proc/self/status``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise ConfigError("/proc/self/status: no VmRSS line (the memory benchmark needs Linux)")


class RssProbe:
    """Wraps a test tracker and reads the resident set size after every ``every``-th ``track()``."""

    def __init__(self, tracker: Any, every: int) -> None:
        self.tracker, self.every, self.calls = tracker, every, 0
        self.readings: list[tuple[int, float]] = []

    def initialize(self, image: np.ndarray, info: dict) -> dict:
        out = self.tracker.initialize(image, info)
        self.readings.append((0, rss_mib()))
        return out

    def track(self, image: np.ndarray) -> dict:
        out = self.tracker.track(image)
        self.calls += 1
        if self.calls % self.every == 0:
            self.readings.append((self.calls, rss_mib()))
        return out


def memory(args: argparse.Namespace) -> None:
    if args.frames < 2 or args.every < 1:
        raise ConfigError("--frames must be at least 2 and --every at least 1")
    out = Path(args.out) / f"frames{args.frames}"
    generate_dataset(out, seed=0, splits=[("test", 1)], frames=FrameRange(args.frames, args.frames))
    sequence = get_dataset("synth_ir_test", root=out)[0]
    spec = get_script(args.script)
    torch.manual_seed(0)
    params = spec.parameters_fn()(args.config, checkpoint="unused.pth.tar", device="cpu")
    probe = RssProbe(spec.tracker_class()(params, network=spec.build_model(params.cfg, training=False)), args.every)
    start = time.perf_counter()
    result = track_sequence(probe, sequence)
    seconds = time.perf_counter() - start
    if probe.readings[-1][0] != probe.calls:
        probe.readings.append((probe.calls, rss_mib()))
    print(f"{args.script} {args.config}: {len(result)} frames of {sequence.name} in {seconds:.0f} s "
          f"({len(result) / seconds:.1f} fps, reading JPEGs from disk)\n")
    print("| frames tracked | RSS MiB |\n|---:|---:|")
    for frames, mib in probe.readings:
        print(f"| {frames} | {mib:.1f} |")
    warm = probe.readings[min(1, len(probe.readings) - 1)]  # after the first --every frames (warm-up)
    print(f"\nchange from frame {warm[0]} to frame {probe.calls}: {probe.readings[-1][1] - warm[1]:+.1f} MiB")


def _rate(samples: int, seconds: float) -> float:
    return samples / max(seconds, 1e-9)


def _loader_rate(loader: Any, batches: int, warmup: int, batch: int) -> float:
    """Samples per second of ``loader`` alone, after ``warmup`` batches."""
    loader.set_epoch(1)
    stamps = []
    for _ in loader:
        stamps.append(time.perf_counter())
        if len(stamps) == warmup + batches + 1:
            break
    return _rate(batches * batch, stamps[-1] - stamps[warmup])


def _step_rate(trainer: LTRTrainer, held: dict, batches: int, warmup: int, batch: int) -> float:
    """Samples per second of the training step alone, on one batch held in memory."""
    for i in range(warmup):
        trainer.step(held, True, i + 1)
    start = time.perf_counter()
    for i in range(batches):
        trainer.step(held, True, i + 1)
    return _rate(batches * batch, time.perf_counter() - start)


def _training_rate(trainer: LTRTrainer, loader: Any, batches: int, warmup: int, batch: int) -> tuple[float, float]:
    """Samples per second of steps fed by ``loader``, and the share of that time spent waiting for batches."""
    loader.set_epoch(2)
    waited, begun, ready = 0.0, 0.0, time.perf_counter()
    for i, data in enumerate(loader):
        arrived = time.perf_counter()
        if i == warmup:
            begun = arrived
        if i > warmup:
            waited += arrived - ready
        if i == warmup + batches:
            break
        trainer.step(data, True, i + 1)
        ready = time.perf_counter()
    together = time.perf_counter() - begun
    return _rate(batches * batch, together), waited / together


def loader(args: argparse.Namespace) -> None:
    if args.workers < 0 or args.batches < 1 or args.warmup < 0:
        raise ConfigError("--workers must be >= 0, --batches >= 1, --warmup >= 0")
    spec = get_script(args.script)
    cfg = spec.load_config(args.config, [f"TRAIN.NUM_WORKER={args.workers}"])
    batch = int(cfg.TRAIN.BATCH_SIZE)
    cfg.DATA.TRAIN.SAMPLE_PER_EPOCH = (args.warmup + args.batches + 1) * batch
    with tempfile.TemporaryDirectory() as scratch:
        train_loader, _ = build_dataloaders(cfg, seed=0)
        torch.manual_seed(0)
        net = spec.build_model(cfg, training=True)
        optimizer, scheduler = get_optimizer_scheduler(net, cfg)
        trainer = LTRTrainer(spec.actor_class()(net, cfg), train_loader, None, optimizer, scheduler,
                             TrainSettings(script=args.script, config_name=args.config, save_dir=Path(scratch),
                                           checkpoint_prefix=spec.checkpoint_prefix, seed=0), cfg)
        trainer.actor.train(True)
        loader_rate = _loader_rate(train_loader, args.batches, args.warmup, batch)
        step_rate = _step_rate(trainer, next(iter(train_loader)), args.batches, args.warmup, batch)
        together, waiting = _training_rate(trainer, train_loader, args.batches, args.warmup, batch)
    print(f"{args.script} {args.config}, batch {batch}, {args.workers} loader workers, "
          f"{torch.get_num_threads()} torch threads in the training process, {args.batches} batches each\n")
    print("| measurement | samples/s |\n|---|---:|")
    print(f"| loader alone | {loader_rate:.1f} |")
    print(f"| training step alone (batch in memory) | {step_rate:.1f} |")
    print(f"| training with the loader | {together:.1f} |")
    print(f"\nloader / step: {loader_rate / step_rate:.2f}; the step waited for data {100 * waiting:.1f} % "
          "of the time when training with the loader")


def main() -> int:
    args = parse_args()
    (memory if args.mode == "memory" else loader)(args)
    return 0


if __name__ == "__main__":
    run_cli(main)
