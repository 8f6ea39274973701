"""Entry point of one training process: ``python -m lib.train.run_training --script S --config C ...``.

``tracking/train.py`` calls :func:`main` in-process for ``--mode single`` and launches this module under
``torch.distributed.run`` for ``--mode multiple``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lib.train.train_script import TrainRequest, run
from lib.utils.errors import run_cli


def add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments shared by ``tracking/train.py`` and the worker processes."""
    parser.add_argument("--script", required=True, help="training script name, e.g. ostrack")
    parser.add_argument("--config", required=True, help="experiment name under experiments/<script>/")
    parser.add_argument("--save_dir", default="output", help="root of checkpoints/ and logs/")
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--cfg-options", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides")
    parser.add_argument("--find-unused-parameters", action="store_true",
                        help="DDP: allow parameters without gradient in a step")


def request_from_args(args: argparse.Namespace) -> TrainRequest:
    """The :class:`TrainRequest` of parsed :func:`add_training_arguments` options (``save_dir`` made absolute)."""
    return TrainRequest(script=args.script, config=args.config, save_dir=Path(args.save_dir).resolve(),
                        seed=args.seed, cfg_options=tuple(args.cfg_options),
                        find_unused_parameters=args.find_unused_parameters)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="one training process (see tracking/train.py)")
    add_training_arguments(parser)
    run(request_from_args(parser.parse_args(sys.argv[1:] if argv is None else argv)))
    return 0


if __name__ == "__main__":
    run_cli(main)
