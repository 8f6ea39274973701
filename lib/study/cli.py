"""Command-line options shared by the study's entry points (tracking/reproduce.py, study_bootstrap.py,
study_bar.py): the training budget and the decoding rules."""
from __future__ import annotations

import argparse

from lib.study.records import DECODING_RULES, Budget
from lib.utils.errors import ConfigError


def add_budget_arguments(parser: argparse.ArgumentParser) -> None:
    """``--epochs``, ``--samples_per_epoch`` and ``--eval_every``, defaulting to the study's :class:`Budget`."""
    defaults = Budget()
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--samples_per_epoch", type=int, default=defaults.samples_per_epoch)
    parser.add_argument("--eval_every", type=int, default=defaults.eval_every)


def budget_from_args(args: argparse.Namespace) -> Budget:
    """The :class:`Budget` of the options of :func:`add_budget_arguments`.

    Raises:
        ConfigError: a number is below 1.
    """
    if min(args.epochs, args.samples_per_epoch, args.eval_every) < 1:
        raise ConfigError(f"--epochs, --samples_per_epoch and --eval_every must be >= 1, got {args.epochs}, "
                          f"{args.samples_per_epoch} and {args.eval_every}")
    return Budget(args.epochs, args.samples_per_epoch, args.eval_every)


def parse_budget(text: str) -> Budget:
    """``"24x2048v2"`` (a record's budget suffix without the underscores) -> ``Budget(24, 2048, 2)``.

    Raises:
        ConfigError: ``text`` is not of that form or a number is below 1.
    """
    try:
        epochs, rest = text.split("x")
        samples, every = rest.split("v")
        budget = Budget(int(epochs), int(samples), int(every))
    except ValueError as err:
        raise ConfigError(f"budget {text!r}: expected <epochs>x<samples>v<eval_every>, e.g. 24x2048v2") from err
    if min(budget.epochs, budget.samples_per_epoch, budget.eval_every) < 1:
        raise ConfigError(f"budget {text!r}: epochs, samples and eval_every must be >= 1")
    return budget


def add_rules_argument(parser: argparse.ArgumentParser) -> None:
    """``--rules`` for the tools that read a study's scores: ``default`` (the study's own choice) and/or rules of
    :data:`DECODING_RULES`, parsed with :func:`lib.study.records.parse_rules`."""
    parser.add_argument("--rules", default="default",
                        help=f"comma-separated: default (the study's choice) and/or {', '.join(DECODING_RULES)}")
