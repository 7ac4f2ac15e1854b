"""Argument types shared by the benchmark scripts, checked where the arguments enter.

A bad value stops argparse with its one-line usage error and exit code 2, as `pipe` does, instead of
a traceback from deep inside a run (`--seeds 0` would otherwise divide by zero in a median).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from planner.schema import is_count, is_number


def count(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= minimum."""
    def integer(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if not is_count(value, minimum):
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value
    return integer


def seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not is_number(value, 0.0) or value == 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text}")
    return value
