"""What each rod rests on (planner.deviation.supports), by hand at the edges of every support: rods
placed just inside and just outside each rectangle and height band the geometry defines, in both
tasks, from the constants' dimensions (a rod's centre is h/2 above what it lies on)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.deviation import SUPPORTS, _in_rect, contact_deviation, contact_mismatches, paper_deviation, supports

FAR_EE = (0.0, 0.6, 0.4, 0.0)  # the hand well away from every rod
OPEN = 0.07
MM = 0.001
FLAT = C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL  # the highest centre of a rod lying on a surface at z = 0: 0.0315 m


def support(task: str, rod, *, ee=FAR_EE, width=OPEN, drawer=(0.0, 0.0, 0.0), rod1=(0.0, -0.3, 0.0115, 0.0)) -> str:
    s = make_state(ee=ee, rod0=rod, rod1=rod1, width=width, drawer=drawer)
    return SUPPORTS[supports(s.vec, "rod-in-box" if task == "box" else "rod-in-drawer")[0]]


def test_rectangles_include_their_edges():
    x, y = np.array([1.5, 1.5, 0.5, 1.5001]), np.array([0.25, -0.25, 0.0, 0.0])
    assert _in_rect(x, y, 1.0, 0.0, 0.5, 0.25).tolist() == [True, True, True, False]


# --------------------------------------------------------------------------- RodInBox

BX, BY = C.BOX_CENTER
HX, HY = C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2  # 0.105, 0.086
BOX_FLAT = C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL  # 0.0375 (summed as the code sums it: exact)


@pytest.mark.parametrize("z, want", [(0.0115, "floor"), (FLAT, "floor"), (FLAT - MM, "floor"),
                                     (FLAT + MM, "box-rim"), (0.06, "box-rim")])
def test_box_floor_band_outside_the_box(z, want):
    assert support("box", (0.2, 0.2, z, 0.0)) == want  # far outside the box: floor, or raised (leaning)


@pytest.mark.parametrize("dx, dy, z, want", [
    (0.0, 0.0, 0.0175, "box-floor"), (0.0, 0.0, BOX_FLAT, "box-floor"), (0.0, 0.0, BOX_FLAT + MM, "box-rim"),
    (HX - MM, 0.0, 0.0175, "box-floor"), (-(HX - MM), 0.0, 0.0175, "box-floor"),
    (0.0, HY - MM, 0.0175, "box-floor"), (0.0, -(HY - MM), 0.0175, "box-floor"),
    (HX + MM, 0.0, 0.0115, "floor"), (0.0, HY + MM, 0.0115, "floor"), (0.0, -(HY + MM), 0.0115, "floor"),
    (HX + MM, 0.0, 0.06, "box-rim"),  # over the wall, raised: on the rim
])
def test_box_inner_rectangle_and_floor_band(dx, dy, z, want):
    assert support("box", (BX + dx, BY + dy, z, 0.0)) == want


# --------------------------------------------------------------------------- the hand


def test_a_closed_hand_holds_the_nearest_rod_within_half_a_rod_length():
    at = (0.5, 0.2, 0.1)
    rod = (*at, 0.0)
    assert support("box", rod, ee=(*at, 0.0), width=C.ROD_WIDTH) == "hand"
    assert support("box", rod, ee=(*at, 0.0), width=C.W_OPEN) != "hand"  # open at W_OPEN exactly
    assert support("box", rod, ee=(*at, 0.0), width=C.W_OPEN - MM) == "hand"
    L = C.ROD_LENGTH
    for d, held in ((0.4 * L, True), (0.6 * L, False), (L / 2, False), (L / 2 - MM, True)):
        s = support("box", (0.0 + d, 0.0, 0.1, 0.0), ee=(0.0, 0.0, 0.1, 0.0), width=C.ROD_WIDTH)
        assert (s == "hand") == held, d


def test_only_the_nearer_of_two_rods_in_reach_is_held_in_every_row_of_a_batch():
    rows = []
    for near in (0, 1, 0):  # the nearer rod alternates along the batch
        r_near, r_far = (0.50, 0.20, 0.1, 0.0), (0.53, 0.20, 0.1, 0.0)
        rod0, rod1 = (r_near, r_far) if near == 0 else (r_far, r_near)
        rows.append(make_state(ee=(0.50, 0.20, 0.1, 0.0), rod0=rod0, rod1=rod1, width=C.ROD_WIDTH).vec)
    got = supports(np.stack(rows), "rod-in-box")
    hand = SUPPORTS.index("hand")
    assert [(int(a == hand), int(b == hand)) for a, b in got] == [(1, 0), (0, 1), (1, 0)]


# --------------------------------------------------------------------------- RodInDrawer

FX, FY = 0.40, -0.01  # the drawer's front, opened 12 cm
Y0, Y1 = FY + C.DRAWER_WALL / 2, FY + C.DRAWER_LENGTH - C.DRAWER_WALL / 2  # inside from -0.005 to 0.365
DX = C.DRAWER_INNER_X / 2  # 0.115
DRAWER_FLAT = C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL  # 0.0465
TOP = C.CHEST_HEIGHT + C.ROD_HEIGHT / 2  # a rod lying on the chest
CHEST_HX = C.DRAWER_INNER_X / 2 + C.DRAWER_WALL + C.CHEST_WALL + 0.005  # 0.14
OPENED = (FX, FY, 0.045)


@pytest.mark.parametrize("x, y, z, want", [
    (FX, 0.05, C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2, "drawer-bottom"),
    (FX, 0.05, DRAWER_FLAT, "drawer-bottom"), (FX, 0.05, DRAWER_FLAT + MM, "drawer-wall"),
    (FX + DX - MM, 0.05, 0.03, "drawer-bottom"), (FX - (DX - MM), 0.05, 0.03, "drawer-bottom"),
    (FX, Y0 + MM, 0.03, "drawer-bottom"), (FX, Y1 - MM, 0.03, "drawer-bottom"), (FX, Y1 + MM, 0.03, "floor"),
    (FX + DX + MM, 0.05, 0.0115, "floor"), (FX, Y0 - MM, 0.0115, "floor"),
    (FX + DX + MM, 0.05, 0.06, "drawer-wall"),  # over the drawer's side wall, raised
])
def test_drawer_inner_rectangle_and_bottom_band(x, y, z, want):
    assert support("drawer", (x, y, z, 0.0), drawer=OPENED) == want


@pytest.mark.parametrize("x, y, z, want", [
    (FX, 0.30, TOP, "chest-top"), (FX, 0.30, TOP + C.FLAT_Z_TOL - MM, "chest-top"),
    (FX, 0.30, TOP - C.FLAT_Z_TOL + MM, "chest-top"), (FX, 0.30, TOP + C.FLAT_Z_TOL + MM, "drawer-wall"),
    (C.CHEST_CENTER_X + CHEST_HX - MM, 0.50, TOP, "chest-top"), (C.CHEST_CENTER_X - CHEST_HX + MM, 0.50, TOP, "chest-top"),
    (C.CHEST_CENTER_X + CHEST_HX + MM, 0.50, TOP, "drawer-wall"),
    (FX, C.CHEST_FRONT_Y + MM, TOP, "chest-top"), (FX, C.CHEST_FRONT_Y + C.CHEST_DEPTH - MM, TOP, "chest-top"),
    (FX, C.CHEST_FRONT_Y + C.CHEST_DEPTH + MM, TOP, "drawer-wall"), (FX + 0.2, C.CHEST_FRONT_Y - MM, TOP, "drawer-wall"),
])
def test_chest_top_rectangle_and_height_band(x, y, z, want):
    assert support("drawer", (x, y, z, 0.0), drawer=OPENED) == want



# --------------------------------------------------------------------------- the contact deviation


def test_contact_deviation_adds_the_penalty_per_rod_on_another_support():
    obs = make_state(ee=FAR_EE, rod0=(BX, BY, 0.0175, 0.0), rod1=(0.2, 0.2, 0.0115, 0.0), width=OPEN)
    rim = make_state(ee=FAR_EE, rod0=(BX, BY, 0.06, 0.0), rod1=(0.2, 0.2, 0.0115, 0.0), width=OPEN)
    both = make_state(ee=FAR_EE, rod0=(BX, BY, 0.06, 0.0), rod1=(0.2, 0.2, 0.06, 0.0), width=OPEN)
    assert contact_mismatches(obs.vec, obs.vec, "rod-in-box") == 0
    assert contact_mismatches(rim.vec, obs.vec, "rod-in-box") == 1
    assert contact_mismatches(both.vec, obs.vec, "rod-in-box") == 2
    # paper: half of the rod's 4.25 cm (or each rod's) rise; contact: plus 0.10 per rod
    assert float(paper_deviation(rim.vec, obs.vec)) == pytest.approx(0.5 * 0.0425)
    assert float(contact_deviation(rim.vec, obs.vec, "rod-in-box")) == pytest.approx(0.5 * 0.0425 + C.CONTACT_PENALTY)
    assert float(contact_deviation(both.vec, obs.vec, "rod-in-box")) == pytest.approx(
        0.5 * (0.0425 + 0.0485) + 2 * C.CONTACT_PENALTY)


def test_a_prediction_exactly_at_the_tolerance_is_wrong():
    from planner.deviation import wrong

    obs = make_state(ee=(0.0, 0.0, 0.25, 0.0), rod0=(0.2, 0.2, 0.0115, 0.0), width=OPEN)
    tol = C.DMAX["rod-in-box"]["pick"]  # 3 cm; the hand moved from x = 0 by exactly that
    for dx, want in ((tol, True), (tol - MM, False), (tol + MM, True)):
        pred = make_state(ee=(dx, 0.0, 0.25, 0.0), rod0=(0.2, 0.2, 0.0115, 0.0), width=OPEN)
        assert bool(wrong(pred.vec, obs.vec, "rod-in-box", "pick")) == want, dx
