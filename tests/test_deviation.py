"""The contact-aware deviation, the judge of a prediction, and dmax chosen from data."""

import math

import numpy as np
import pytest
from cli_helpers import assert_user_error, pipe
from conftest import make_state

from planner import constants as C
from planner.deviation import SUPPORTS, contact_deviation, paper_deviation, supports, wrong
from pipeline.train.dmax import choose_dmax, dmax_per_task, min_rows_above_tolerance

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


def test_dmax_reaches_its_precision_target_on_a_constructed_dataset():
    rng = np.random.default_rng(0)
    # an MDE that ranks well but is biased low: predictions 0.5 x true deviation, plus noise
    true = rng.uniform(0.0, 0.1, 400)
    pred = 0.5 * true + rng.normal(0, 0.002, 400)
    tol = 0.03
    d = choose_dmax(pred, true, tol, 0.95)
    accepted = pred < d
    assert accepted.sum() > 50
    assert np.mean(true[accepted] < tol) >= 0.95
    # the paper's rule (dmax = tolerance) on this biased MDE trusts rows up to 6 cm: far below target
    paper = pred < tol
    assert np.mean(true[paper] < tol) < 0.7
    # as large as it can be: one more accepted row would break the target
    order = np.argsort(pred)
    k = int(accepted.sum())
    assert np.mean(true[order[:k + 1]] < tol) < 0.95


def test_dmax_edge_cases():
    # every row right: no reason to be stricter than the tolerance, none to be looser
    assert choose_dmax(np.array([0.01, 0.02]), np.array([0.0, 0.01]), 0.05, 0.95) == 0.05
    assert choose_dmax(np.array([0.01, 0.14]), np.array([0.0, 0.06]), 0.08, 0.95) == 0.08
    # a wrong row above right ones brackets the threshold: halfway, above the tolerance if need be
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.0, 0.2]), 0.05, 0.95) == pytest.approx(0.02)
    assert choose_dmax(np.array([0.036, 0.042, 0.045, 0.108, 0.115]), np.array([0.007, 0.012, 0.015, 0.088, 0.012]),
                       0.03, 0.95) == pytest.approx((0.045 + 0.108) / 2)
    # the lowest-predicted row already wrong: trust nothing that was seen, nor beyond the tolerance
    assert choose_dmax(np.array([0.01, 0.02]), np.array([0.2, 0.0]), 0.05, 0.95) == 0.01
    assert choose_dmax(np.array([0.28]), np.array([0.3]), 0.05, 0.95) == 0.05
    # a task without validation rows falls back on Table 5, and says so
    dmax, source = dmax_per_task("pick", np.array(["rod-in-box"]), np.array([0.0]), np.array([0.0]), "data", 0.95)
    assert dmax["rod-in-drawer"] == C.DMAX["rod-in-drawer"]["pick"] and "no validation rows" in source["rod-in-drawer"]
    paper, _ = dmax_per_task("pick", np.array(["rod-in-box"]), np.array([0.5]), np.array([0.5]), "paper", 0.95)
    assert paper == {t: C.DMAX[t]["pick"] for t in C.TASKS}


def test_capped_dmax_exceeds_the_tolerance_only_on_enough_accepted_rows():
    # round 2 of the paper recipe in rounds: two right rows, then a wrong one; data puts dmax halfway
    pred, dev = np.array([0.013, 0.077, 0.126]), np.array([0.01, 0.02, 0.2])
    assert choose_dmax(pred, dev, 0.08, 0.95) == pytest.approx((0.077 + 0.126) / 2)
    assert choose_dmax(pred, dev, 0.08, 0.95, capped=True) == 0.08
    # below the tolerance the cap changes nothing
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.0, 0.2]), 0.05, 0.95, capped=True) == pytest.approx(0.02)
    # n right rows, then wrong ones: 18 accepted (18/19 < 95 %) is capped, 20 (19 right + 1 wrong) is not
    for n, expect_cap in ((18, True), (19, False)):
        p = np.concatenate([np.linspace(0.04, 0.09, n), np.linspace(0.12, 0.16, 5)])
        d = np.concatenate([np.full(n, 0.01), np.full(5, 0.2)])
        data = choose_dmax(p, d, 0.03, 0.95)
        assert data == pytest.approx((0.09 + 0.12) / 2 if n == 18 else (0.12 + 0.13) / 2)
        assert choose_dmax(p, d, 0.03, 0.95, capped=True) == (0.03 if expect_cap else data)
    assert min_rows_above_tolerance(0.95) == 20 and min_rows_above_tolerance(0.9) == 10
    assert min_rows_above_tolerance(1.0) == math.inf
    dmax, source = dmax_per_task("lift-and-drop", np.array(["rod-in-box"] * 3), pred, dev, "capped", 0.95)
    assert dmax["rod-in-box"] == 0.08 and ">= 20 accepted" in source["rod-in-box"]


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
