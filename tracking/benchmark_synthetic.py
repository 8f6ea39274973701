"""Single-threaded speed of the synthetic generator: rendering + JPEG encoding + writing, in frames per second.

    python tracking/benchmark_synthetic.py --sequences 4 --frames 150
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import _init_paths  # noqa: F401
import cv2

from lib.synthetic.plan import FrameRange
from lib.synthetic.simulate import simulate_sequence
from lib.synthetic.writer import write_sequence
from lib.utils.errors import CmrError, run_cli


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sequences", type=int, default=4)
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.sequences < 1 or args.frames < 2:
        raise CmrError("--sequences must be >= 1 and --frames >= 2")
    cv2.setNumThreads(1)
    frames = FrameRange(args.frames, args.frames)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        for index in range(args.sequences):
            sim = simulate_sequence(args.seed, "bench", index, frames)
            write_sequence(Path(folder) / "bench", sim, args.seed, "bench", index)
        elapsed = time.perf_counter() - start
    total = args.sequences * args.frames
    print(f"synthetic generator, 1 thread: {total} frames in {elapsed:.2f} s = {total / elapsed:.1f} frames/s "
          f"(simulation, rendering, JPEG encoding and writing)")
    return 0


if __name__ == "__main__":
    run_cli(main)
