"""Run a script's test tracker over a dataset and write per-sequence results (OSTrack's ``tracking/test.py``).

    python tracking/test.py ostrack vitb_256 --dataset antiuav410_test [--threads N] [--num_gpus G]
        [--sequence S] [--checkpoint PATH] [--precision fp32|bf16|fp16] [--device cpu|cuda]
        [--cfg-options KEY=VALUE ...] [--save_dir DIR] [--dataset_root DIR] [--run_id K]

Results go to ``<save_dir>/test/tracking_results/<script>/<config>[_<K:03d>]/<dataset>/`` (see
:mod:`lib.test.evaluation.tracker`); sequences with complete results are skipped, so a rerun resumes (give each
``--cfg-options`` setting of a sweep its own ``--run_id``). The tracker starts at each sequence's first labelled
frame; earlier frames are written as ``[]``. The exit status is 1 when a sequence failed, 2 on a bad argument,
config, dataset or checkpoint.
"""
import argparse
import logging
import os
from pathlib import Path

import _init_paths  # noqa: F401

import torch

from lib.registry import get_script
from lib.test.evaluation.datasets import get_dataset
from lib.test.evaluation.running import run_dataset
from lib.test.evaluation.tracker import Tracker
from lib.test.parameter import PRECISIONS
from lib.test.tracker.basetracker import load_network
from lib.utils.antiuav_io import check_sequence_name
from lib.utils.errors import CheckpointError, ConfigError, run_cli

logger = logging.getLogger("tracking.test")


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Run a tracker over a test dataset.")
    parser.add_argument("script", help="tracking script, e.g. ostrack or cmrtrack")
    parser.add_argument("config", help="experiment name under experiments/<script>/ (or a yaml path)")
    parser.add_argument("--dataset", default="antiuav410_test", help="dataset name, e.g. antiuav410_test")
    parser.add_argument("--dataset_root", default=None, help="dataset family folder (default: from local.py)")
    parser.add_argument("--sequence", default=None, help="track only this sequence")
    parser.add_argument("--threads", type=int, default=0, help="worker processes (0: run in this process)")
    parser.add_argument("--num_gpus", type=int, default=max(torch.cuda.device_count(), 1),
                        help="GPUs the workers are spread over")
    parser.add_argument("--checkpoint", default=None, help="network weights (default: the trainer's TEST.EPOCH file)")
    parser.add_argument("--precision", default="fp32", choices=sorted(PRECISIONS))
    parser.add_argument("--device", default=None, choices=["cpu", "cuda"], help="default: cuda when available")
    parser.add_argument("--cfg-options", nargs="+", default=None, metavar="KEY=VALUE", help="config overrides")
    parser.add_argument("--save_dir", default=None, help="output root (default: from local.py)")
    parser.add_argument("--run_id", type=int, default=None, help="results folder <config>_<run_id:03d>")
    return parser.parse_args()


def check_writable(folder: Path) -> None:
    """Create ``folder``; a folder that cannot be written raises ConfigError."""
    folder.mkdir(parents=True, exist_ok=True)
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"{folder}: results folder is not writable")


def main() -> int:
    args = parse_args()
    if args.threads < 0 or args.num_gpus < 1 or (args.run_id is not None and args.run_id < 0):
        raise ConfigError("--threads and --run_id must be >= 0, --num_gpus >= 1")
    params = get_script(args.script).parameters_fn()(args.config, cfg_options=args.cfg_options,
                                                     checkpoint=args.checkpoint, device=args.device,
                                                     precision=args.precision, save_dir=args.save_dir)
    if not params.checkpoint.is_file():
        raise CheckpointError(f"{params.checkpoint}: checkpoint file not found (train first or pass --checkpoint)")
    if args.sequence is not None:
        check_sequence_name(args.sequence, "--sequence")
    sequences = get_dataset(args.dataset, root=args.dataset_root, sequences=[args.sequence] if args.sequence else None)
    load_network(params)  # a bad checkpoint is refused before anything is written
    tracker_def = Tracker(params, args.dataset, save_dir=args.save_dir, run_id=args.run_id)
    check_writable(tracker_def.results_dir)
    logger.info("%s %s on %s (%d sequences, %s, %s) -> %s", params.script, params.config_name, args.dataset,
                len(sequences), params.device, params.precision, tracker_def.results_dir)
    summary = run_dataset(sequences, tracker_def, threads=args.threads, num_gpus=args.num_gpus)
    for line in summary.describe().splitlines():
        (logger.error if line.startswith("failed") else logger.info)("%s", line)
    return 1 if summary.failed else 0


if __name__ == "__main__":
    run_cli(main)
