"""The contact-aware deviation, the judge of a prediction, and the recipe keys that name them."""

import math

import numpy as np
import pytest
from cli_helpers import assert_user_error, pipe
from conftest import make_state

from planner import constants as C
from planner.deviation import SUPPORTS, contact_deviation, paper_deviation, supports, wrong

BOX_FLAT = C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2
DRAWER_OPEN = (0.40, -0.02, 0.045)


def _support(state, task, rod=0):
    return SUPPORTS[supports(state.vec, task)[rod]]


def test_supports_of_hand_placed_rods():
    cx, cy = C.BOX_CENTER
    assert _support(make_state(rod0=(cx, cy, BOX_FLAT, math.pi / 2)), "rod-in-box") == "box-floor"
    assert _support(make_state(rod0=(cx + 0.03, cy, 0.08, math.pi / 2)), "rod-in-box") == "box-rim"
    assert _support(make_state(rod0=(0.5, 0.12, 0.0115, 0.0)), "rod-in-box") == "floor"
    held = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    assert _support(held, "rod-in-box") == "hand" and _support(held, "rod-in-box", rod=1) == "floor"
    flat = C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2
    assert _support(make_state(rod0=(0.40, 0.08, flat, math.pi / 2), drawer=DRAWER_OPEN), "rod-in-drawer") == "drawer-bottom"
    assert _support(make_state(rod0=(0.40, 0.30, C.CHEST_HEIGHT + 0.0115, 0.0), drawer=DRAWER_OPEN),
                    "rod-in-drawer") == "chest-top"
    assert _support(make_state(rod0=(0.40, 0.16, 0.085, 0.0), drawer=DRAWER_OPEN), "rod-in-drawer") == "drawer-wall"


def test_a_rod_on_the_rim_is_cheap_for_the_paper_and_wrong_with_contact():
    # predicted: lying on the box floor at the centre; observed: 4 cm over, one end up on the rim
    cx, cy = C.BOX_CENTER
    pred = make_state(ee=(cx, cy, 0.18, 0.0), rod0=(cx, cy, BOX_FLAT, math.pi / 2)).vec
    obs = make_state(ee=(cx, cy, 0.18, 0.0), rod0=(cx + 0.04, cy, 0.08, math.pi / 2)).vec
    rod_err = math.hypot(0.04, 0.08 - BOX_FLAT)
    assert paper_deviation(pred, obs) == pytest.approx(0.5 * rod_err)  # 0.037 m < LiftAndDrop's 0.08
    assert contact_deviation(pred, obs, "rod-in-box") == pytest.approx(0.5 * rod_err + C.CONTACT_PENALTY)
    assert wrong(pred, obs, "rod-in-box", "lift-and-drop")
    # the same miss in xy with the rod on the floor either way: right for both measures
    near = make_state(ee=(cx, cy, 0.18, 0.0), rod0=(cx + 0.01, cy, BOX_FLAT, math.pi / 2)).vec
    assert contact_deviation(pred, near, "rod-in-box") == pytest.approx(0.005)
    assert not wrong(pred, near, "rod-in-box", "lift-and-drop")
    # batches give one value per row
    assert contact_deviation(np.stack([pred, pred]), np.stack([obs, near]), "rod-in-box").shape == (2,)


@pytest.mark.parametrize("section, line, word", [
    ("augment", 'deviation = "euclid"', "euclid"),
    ("train", "dmax_precision = 0.0", "precision"),
    ("train", "dmax_precision = 1.5", "precision"),
    ("train", 'dmax = "guess"', "guess"),
])
def test_bad_deviation_or_precision_in_a_recipe_is_one_line(tmp_path, section, line, word):
    bad = tmp_path / "bad.toml"
    bad.write_text(f"[{section}]\n{line}\n")
    assert_user_error(pipe("reproduce", "--recipe", bad, "--out", tmp_path / "r"), word)
