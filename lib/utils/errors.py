"""User-facing errors and the command-line wrapper that turns them into one-line messages.

Every problem caused by the user's input (a bad file, key, argument or checkpoint) raises a subclass of
:class:`CmrError`. Command-line entry points run through :func:`run_cli`, which prints ``error: <message>`` on one
line to stderr and exits with status 2 instead of showing a traceback.
"""
from __future__ import annotations

import logging
import sys
from typing import Callable, NoReturn


class CmrError(Exception):
    """Base class of all errors that are reported to the user as a single line."""


class ConfigError(CmrError):
    """An unknown config key, a value of the wrong type or an unreadable config file."""


class DataError(CmrError):
    """A dataset, sequence, label file or frame that is missing or malformed."""


class CheckpointError(CmrError):
    """A checkpoint or pretrained file that is missing, truncated, unsafe or of another architecture."""


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` on one line to stderr and exit with ``code``."""
    sys.stderr.write(f"error: {' '.join(str(message).split())}\n")
    sys.stderr.flush()
    raise SystemExit(code)


def run_cli(main: Callable[[], int | None]) -> None:
    """Run ``main`` and turn :class:`CmrError` (and OS errors that name a file) into one-line messages and exit code 2.

    KeyboardInterrupt exits with 130 and no traceback.
    """
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        code = main()
    except CmrError as err:
        fail(str(err))
    except OSError as err:
        if err.filename is None:
            raise
        fail(f"{err.filename}: {(err.strerror or type(err).__name__).lower()}")
    except KeyboardInterrupt:
        fail("interrupted", code=130)
    raise SystemExit(code or 0)
