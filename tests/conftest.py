import math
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


def rotation(yaw: float) -> np.ndarray:
    """The 2-D rotation by `yaw`: a frame's x and y axes in the world, as its columns."""
    return np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])


def make_state(ee=(0.4, 0.0, 0.25, 0.0), rod0=(0.5, 0.12, 0.0115, 0.0), rod1=(0.3, 0.15, 0.0115, 0.0),
               width=0.07, drawer=(0.0, 0.0, 0.0)) -> State:
    return State.from_parts(np.array(ee), np.array(rod0), np.array(rod1), width, np.array(drawer))


def write_recipe(tmp_path_factory, text: str):
    """A recipe TOML file in a fresh temporary directory."""
    path = tmp_path_factory.mktemp("recipe") / "tiny.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def job_workers() -> int:
    """Process workers for a test's long stage: 2 when the tests run one at a time, 1 when pytest-xdist
    already runs a test process per core (more would only oversubscribe the cores). Episodes, trials
    and MDEs are the same whatever the count (tests/test_collect.py, docs/results.md)."""
    return 1 if os.environ.get("PYTEST_XDIST_WORKER") else min(2, os.cpu_count() or 1)


@pytest.fixture(scope="session")
def small_reproduction(tmp_path_factory, job_workers):
    """The built-in small recipe reproduced once per session: (recipe, out dir, result)."""
    from pipeline.recipe import load_recipe
    from pipeline.reproduce import reproduce

    out = tmp_path_factory.mktemp("small")
    recipe = load_recipe("small")
    result = reproduce(recipe, out, workers=job_workers)
    return recipe, out, result


# The longest modules first: with pytest-xdist (--dist loadscope) each module runs in one process
# and modules are handed out in collection order, so a long module collected last would run alone
# at the end while the other cores idle.
LONGEST_FIRST = ("test_reproduce.py", "test_rounds.py", "test_world.py", "test_collect.py", "test_cli_errors.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
