"""Run lengths on the command line: a number of seconds, or 0 / inf for "until stopped" (SIGINT, SIGTERM).

``--duration`` of the robot process and the launcher takes these. Until stopped is the default, as
a robot started by hand in a terminal runs until Ctrl-C; tests and tools give explicit lengths.
"""

from __future__ import annotations

import argparse
import math

UNTIL_STOPPED = None  # the parsed value of 0 and inf
UNTIL_STOPPED_WORDS = ("0", "inf")


def parse_duration(text: str) -> float | None:
    """Seconds as a positive float, or None for 0 and inf; argparse's error for anything else."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds (0 or inf: until stopped)") from None
    if math.isnan(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: a duration is a positive number of seconds, or 0 or inf to "
                                         "run until stopped")
    return UNTIL_STOPPED if value == 0.0 or math.isinf(value) else value


def add_duration_argument(parser: argparse.ArgumentParser, what: str = "robot time to run, s") -> None:
    """``--duration SECONDS`` (0 or inf, the default: until stopped by Ctrl-C or SIGTERM)."""
    parser.add_argument("--duration", type=parse_duration, default=UNTIL_STOPPED, metavar="SECONDS",
                        help=f"{what}; 0 or inf (the default): until stopped by Ctrl-C or SIGTERM")


def describe(duration_s: float | None) -> str:
    """``10 s`` or ``until stopped``, for start-up lines."""
    return "until stopped (Ctrl-C)" if duration_s is UNTIL_STOPPED else f"{duration_s:g} s"


def as_argument(duration_s: float | None) -> str:
    """The ``--duration`` text that parses back to ``duration_s`` (0 for until stopped)."""
    return UNTIL_STOPPED_WORDS[0] if duration_s is UNTIL_STOPPED else repr(float(duration_s))
