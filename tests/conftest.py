import os

import numpy as np
import pytest

from planner.state import State
from planner.tasks import Task


@pytest.fixture
def box_task() -> Task:
    return Task("rod-in-box")


@pytest.fixture
def drawer_task() -> Task:
    return Task("rod-in-drawer")


def make_state(ee=(0.4, 0.0, 0.25, 0.0), rod0=(0.5, 0.12, 0.0115, 0.0), rod1=(0.3, 0.15, 0.0115, 0.0),
               width=0.07, drawer=(0.0, 0.0, 0.0)) -> State:
    return State.from_parts(np.array(ee), np.array(rod0), np.array(rod1), width, np.array(drawer))


def write_recipe(tmp_path_factory, text: str):
    """A recipe TOML file in a fresh temporary directory."""
    path = tmp_path_factory.mktemp("recipe") / "tiny.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def small_reproduction(tmp_path_factory):
    """The built-in small recipe reproduced once per session: (recipe, out dir, result)."""
    from pipeline.recipe import load_recipe
    from pipeline.reproduce import reproduce

    out = tmp_path_factory.mktemp("small")
    recipe = load_recipe("small")
    # episodes and trials are the same whatever the worker count (tests/test_collect.py)
    result = reproduce(recipe, out, workers=min(2, os.cpu_count() or 1))
    return recipe, out, result
