"""Command-line options shared by the study's entry points (tracking/reproduce.py, study_bootstrap.py,
study_bar.py): the training budget and the decoding rules."""
from __future__ import annotations

import argparse

from lib.study.reproduce import DECODING_RULES, Budget


def add_budget_arguments(parser: argparse.ArgumentParser) -> None:
    """``--epochs``, ``--samples_per_epoch`` and ``--eval_every``, defaulting to the study's :class:`Budget`."""
    defaults = Budget()
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--samples_per_epoch", type=int, default=defaults.samples_per_epoch)
    parser.add_argument("--eval_every", type=int, default=defaults.eval_every)


def budget_from_args(args: argparse.Namespace) -> Budget:
    return Budget(args.epochs, args.samples_per_epoch, args.eval_every)


def add_rules_argument(parser: argparse.ArgumentParser) -> None:
    """``--rules`` for the tools that read a study's scores: ``default`` (the study's own choice) and/or rules of
    :data:`DECODING_RULES`, parsed with :func:`lib.study.reproduce.parse_rules`."""
    parser.add_argument("--rules", default="default",
                        help=f"comma-separated: default (the study's choice) and/or {', '.join(DECODING_RULES)}")
