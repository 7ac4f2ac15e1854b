"""Argument types shared by the benchmark scripts, checked where the arguments enter.

A bad value stops argparse with its one-line usage error and exit code 2, as `pipe` does, instead of
a traceback from deep inside a run (`--seeds 0` would otherwise divide by zero in a median).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path


def count(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= minimum."""
    def integer(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value
    return integer


def seed_list(text: str) -> tuple[int, ...]:
    """An argparse type: comma-separated seeds (integers >= 0) or ranges A-B (A <= B), none twice."""
    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        try:
            low, high = int(first), int(last if dash else first)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part!r} is not a seed or a range A-B of seeds") from None
        if low > high:
            raise argparse.ArgumentTypeError(f"range {part!r} runs backwards")
        seeds += range(low, high + 1)
    if len(set(seeds)) < len(seeds):
        raise argparse.ArgumentTypeError(f"a seed is given twice in {text!r}")
    return tuple(seeds)


def seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text}")
    return value


def json_file(text: str) -> dict:
    """An argparse type: a readable JSON file holding an object; the object itself."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text} is not a file")
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as e:
        raise argparse.ArgumentTypeError(f"{text} is not valid JSON ({type(e).__name__})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"{text} holds no JSON object")
    return value


def new_file(text: str) -> str:
    """An argparse type: a file path that may be written (its folder exists, it is not a folder)."""
    path = Path(text)
    if path.is_dir() or not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text} cannot be written: a folder, or in no existing folder")
    return text


def out_folder(text: str) -> Path:
    """An argparse type: a folder to write into (existing, or new under an existing folder)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    if not path.exists() and not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text} lies in no existing folder")
    return path


def recipe(text: str) -> str:
    """An argparse type: a built-in recipe's name or a recipe file, loaded and checked."""
    from pipeline.recipe import load_recipe
    from planner.errors import UserError

    try:
        load_recipe(text)
    except UserError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def indices(text: str) -> set[int]:
    """An argparse type: comma-separated integers >= 0."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts or not all(p.isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"must be comma-separated integers >= 0, got {text!r}")
    return {int(p) for p in parts}
