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
        ConfigError: the budget is out of range (see :class:`Budget`).
    """
    try:
        return Budget(args.epochs, args.samples_per_epoch, args.eval_every)
    except ConfigError as err:
        raise ConfigError(f"--epochs, --samples_per_epoch and --eval_every: {err}") from err


def parse_budget(text: str) -> Budget:
    """``"24x2048v2"`` (a record's budget suffix without the underscores) -> ``Budget(24, 2048, 2)``.

    Raises:
        ConfigError: ``text`` is not of that form, or the budget is out of range (see :class:`Budget`).
    """
    try:
        epochs, rest = text.split("x")
        samples, every = rest.split("v")
        numbers = int(epochs), int(samples), int(every)
    except ValueError as err:
        raise ConfigError(f"budget {text!r}: expected <epochs>x<samples>v<eval_every>, e.g. 24x2048v2") from err
    return Budget(*numbers)


def add_rules_argument(parser: argparse.ArgumentParser) -> None:
    """``--rules`` for the tools that read a study's scores: ``default`` (the study's own choice) and/or rules of
    :data:`DECODING_RULES`, parsed with :func:`lib.study.records.parse_rules`."""
    parser.add_argument("--rules", default="default",
                        help=f"comma-separated: default (the study's choice) and/or {', '.join(DECODING_RULES)}")
