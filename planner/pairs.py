"""The name of a (skill, model) pair, `<skill>__<model>`: its table file, MDE directory and JSON key."""

from __future__ import annotations

from planner.constants import MODELS, SKILLS


def pair_name(skill: str, model: str) -> str:
    return f"{skill}__{model}"


def split_pair_name(name: str) -> tuple[str, str]:
    skill, sep, model = name.partition("__")
    if not sep or skill not in SKILLS or model not in MODELS:
        raise ValueError(f"not a <skill>__<model> pair name: {name!r}")
    return skill, model
