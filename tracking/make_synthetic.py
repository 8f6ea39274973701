"""Generate the synthetic thermal-infrared UAV benchmark, or print calibration statistics of any data set.

    python tracking/make_synthetic.py --out data/synth_ir --seed 0 --splits train=40,val=8,test=20 --frames 150
    python tracking/make_synthetic.py --out data/synth_ir_holdout_invert --seed 1 --splits test=60 --crossover invert
    python tracking/make_synthetic.py --stats data/synth_ir        # or a real Anti-UAV410 folder / split folder
    python tracking/make_synthetic.py --montage docs/images/synth_montage.png
"""
from __future__ import annotations

import argparse

import _init_paths  # noqa: F401

from lib.synthetic.montage import make_montage
from lib.synthetic.stats import compute_statistics, format_table, read_dataset
from lib.synthetic.target import CROSSOVER_TROUGHS, DEFAULT_CROSSOVER
from lib.synthetic.writer import generate_dataset, parse_frames, parse_splits
from lib.train.admin.environment import env_settings
from lib.utils.errors import CmrError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=None, help="output root (default: synth_ir_dir from env_settings())")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--splits", default="train=40,val=8,test=20", help="NAME=COUNT[,NAME=COUNT...]")
    parser.add_argument("--frames", default="150", help="frames per sequence: N or LO:HI (inclusive)")
    parser.add_argument("--crossover", default=DEFAULT_CROSSOVER, choices=sorted(CROSSOVER_TROUGHS),
                        help="crossover model: fade (default; a third held near zero) or invert (the diagnostic "
                             "benchmark of docs/synthetic.md: every trough an inversion)")
    parser.add_argument("--stats", metavar="DIR", default=None,
                        help="print calibration statistics of DIR (all splits under it, or one split folder)")
    parser.add_argument("--montage", metavar="PNG", default=None, help="write the docs montage of --seed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    if args.seed < 0:
        raise CmrError(f"--seed: must be non-negative, got {args.seed}")
    if args.stats:
        labels, attributes = read_dataset(args.stats)
        print(format_table(compute_statistics(labels, attributes), len(labels)))
        return 0
    if args.montage:
        print(make_montage(args.montage, seed=args.seed))
        return 0
    splits, frames = parse_splits(args.splits), parse_frames(args.frames)
    out = args.out or str(env_settings().synth_ir_dir)
    counts = generate_dataset(out, args.seed, splits, frames, progress=not args.no_progress,
                              crossover=args.crossover)
    others = f", {counts['others']} more of an earlier run left in place" if counts["others"] else ""
    print(f"{out}: {counts['written']} sequences written, {counts['kept']} kept{others}")
    return 0


if __name__ == "__main__":
    run_cli(main)
