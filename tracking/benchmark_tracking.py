"""Per-frame tracking time of cmrtrack against ostrack, in one run, on the current machine.

    python tracking/benchmark_tracking.py --config vitb_256 --precision fp32 bf16 [--frames 40] [--rounds 3]

Both trackers get the same backbone and head weights (random: speed does not depend on them) and track the same
in-memory synthetic sequence side by side: frame by frame, ostrack's ``track()`` and cmrtrack's, in alternating
order, so a change of machine load hits both alike. Each round restarts both trackers on the sequence. Prints the
median ``track()`` time per frame after ``--warmup`` frames of each round, the ratio of the two medians, and the
median over frames of the ratio of the two trackers' times on the same frame (paired, taken a few milliseconds
apart, so less sensitive to load that changes over seconds), as a markdown table.
"""
from __future__ import annotations

import argparse
import statistics
import time

import _init_paths  # noqa: F401
import numpy as np
import torch

from lib.registry import get_script
from lib.synthetic import FrameRange, iter_sequence
from lib.test.tracker.basetracker import BaseTracker
from lib.utils.errors import run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="vitb_256")
    parser.add_argument("--precision", nargs="+", default=["fp32", "bf16"])
    parser.add_argument("--frames", type=int, default=40, help="frames per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=5, help="frames of each round left out of the timing")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    return parser.parse_args()


def make_trackers(config: str, precision: str) -> dict[str, BaseTracker]:
    """``{script: tracker}`` with shared backbone/head weights."""
    torch.manual_seed(0)
    trackers = {}
    weights = None
    for script in ("ostrack", "cmrtrack"):
        spec = get_script(script)
        params = spec.parameters_fn()(config, checkpoint="unused.pth.tar", device="cpu", precision=precision)
        network = spec.build_model(params.cfg, training=False)
        if weights is None:
            weights = network.state_dict()
        else:
            network.load_state_dict(weights, strict=False)
        trackers[script] = spec.tracker_class()(params, network=network)
    return trackers


def time_round(trackers: dict, frames: list[np.ndarray], init_box: list[float], warmup: int) -> dict[str, list]:
    """Seconds per ``track()`` of each tracker, the trackers taking turns on every frame (who goes first
    alternates from frame to frame, so that neither always runs on a cache the other has just filled)."""
    for tracker in trackers.values():
        tracker.initialize(frames[0], {"init_bbox": init_box})
    times = {name: [] for name in trackers}
    names = list(trackers)
    for index, image in enumerate(frames[1:]):
        for name in names if index % 2 == 0 else names[::-1]:
            tracker = trackers[name]
            start = time.perf_counter()
            tracker.track(image)
            if index >= warmup:
                times[name].append(time.perf_counter() - start)
    return times


def main() -> int:
    args = parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    sequence = list(iter_sequence(0, "test", 0, FrameRange(args.frames + 1, args.frames + 1)))
    frames = [frame for frame, _, _ in sequence]
    init_box = next(rect for _, exist, rect in sequence if exist and rect)
    rows = []
    for precision in args.precision:
        trackers = make_trackers(args.config, precision)
        times = {name: [] for name in trackers}
        for _ in range(args.rounds):
            for name, values in time_round(trackers, frames, init_box, args.warmup).items():
                times[name] += values
        ms = {name: 1000 * statistics.median(t) for name, t in times.items()}
        paired = statistics.median(c / o for c, o in zip(times["cmrtrack"], times["ostrack"]))
        rows.append((precision, ms["ostrack"], ms["cmrtrack"], ms["cmrtrack"] / ms["ostrack"], paired))
    print(f"{args.config}, {torch.get_num_threads()} threads, {args.rounds} x {args.frames} frames per tracker\n")
    print("| precision | ostrack ms/frame | cmrtrack ms/frame | cmrtrack / ostrack | median per-frame ratio |")
    print("|---|---:|---:|---:|---:|")
    for precision, base, cmr, ratio, paired in rows:
        print(f"| {precision} | {base:.1f} | {cmr:.1f} | {ratio:.3f} | {paired:.3f} |")
    return 0


if __name__ == "__main__":
    run_cli(main)
