"""Planar geometry against independent constructions: rotation matrices for frames, and exact segment
intersection for the separating-axis overlap test."""

import math

import numpy as np
import pytest
from conftest import rotation

from planner import constants as C
from planner.geometry import FINGER_FOOTPRINT, Rect, finger_rects, inside, overlap, rod_rect


def _local(r: Rect, p) -> np.ndarray:
    """A world point in the rectangle's own frame."""
    return rotation(r.yaw).T @ (np.asarray(p, dtype=float) - [r.cx, r.cy])


def test_corners_and_axes_by_hand():
    r = Rect(1.0, 2.0, 0.5, 0.25, 0.0)
    assert np.allclose(r.corners(), [[1.5, 2.25], [0.5, 2.25], [0.5, 1.75], [1.5, 1.75]])
    q = Rect(0.0, 0.0, 0.5, 0.25, math.pi / 2)  # its local x along the world y
    assert np.allclose(q.corners(), [[-0.25, 0.5], [-0.25, -0.5], [0.25, -0.5], [0.25, 0.5]])
    for yaw in (0.0, 0.4, 2.0, -1.1):
        ux, uy = Rect(0, 0, 1, 1, yaw).axes()
        assert np.allclose(np.column_stack([ux, uy]), rotation(yaw))


def test_a_rectangle_contains_what_lies_within_its_half_sizes_in_its_own_frame():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        r = Rect(*rng.uniform(-1, 1, 2), *rng.uniform(0.05, 0.5, 2), rng.uniform(-math.pi, math.pi))
        p = rng.uniform(-1.5, 1.5, 2)
        u = _local(r, p)
        assert r.contains(*p) == bool(abs(u[0]) <= r.hx and abs(u[1]) <= r.hy), (r, p)
    edge = Rect(0.0, 0.0, 0.5, 0.25, 0.0)
    assert edge.contains(0.5, 0.25) and edge.contains(-0.5, -0.25)  # its boundary is inside
    assert not edge.contains(0.5 + 1e-9, 0.0) and not edge.contains(0.0, -0.25 - 1e-9)


def _segments_cross(p, q, a, b) -> bool:
    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    d1, d2, d3, d4 = orient(a, b, p), orient(a, b, q), orient(p, q, a), orient(p, q, b)
    return (d1 * d2 <= 0) and (d3 * d4 <= 0)


def _overlap_by_edges(a: Rect, b: Rect) -> bool:
    """Two convex polygons meet iff an edge of one crosses an edge of the other or one holds the
    other's corner."""
    ca, cb = a.corners(), b.corners()
    if any(b.contains(*p) for p in ca) or any(a.contains(*p) for p in cb):
        return True
    return any(_segments_cross(ca[i], ca[(i + 1) % 4], cb[j], cb[(j + 1) % 4]) for i in range(4) for j in range(4))


def test_overlap_agrees_with_edge_crossings_on_random_rectangles():
    rng = np.random.default_rng(1)
    verdicts = []
    for _ in range(3000):
        a = Rect(*rng.uniform(-0.5, 0.5, 2), *rng.uniform(0.02, 0.3, 2), rng.uniform(-math.pi, math.pi))
        b = Rect(*rng.uniform(-0.5, 0.5, 2), *rng.uniform(0.02, 0.3, 2), rng.uniform(-math.pi, math.pi))
        verdicts.append(overlap(a, b))
        assert verdicts[-1] == _overlap_by_edges(a, b) == overlap(b, a), (a, b)
    assert 0.2 < np.mean(verdicts) < 0.8


def test_rectangles_that_touch_overlap_and_a_gap_separates_them():
    a = Rect(0.0, 0.0, 0.5, 0.5, 0.0)
    assert overlap(a, Rect(1.0, 0.0, 0.5, 0.5, 0.0))  # sharing the edge x = 0.5
    assert overlap(a, Rect(0.0, -1.0, 0.5, 0.5, 0.0))
    assert not overlap(a, Rect(1.0 + 1e-9, 0.0, 0.5, 0.5, 0.0))
    # a diamond whose corner points into a's corner region: the axis-aligned shadows meet, the
    # diamond's own axes separate them
    assert not overlap(a, Rect(1.2, 1.2, 0.5, 0.5, math.pi / 4))


def test_inside_needs_every_corner():
    region = Rect(0.0, 0.0, 1.0, 0.5, 0.0)
    assert inside(Rect(0.5, 0.0, 0.5, 0.5, 0.0), region)  # its corners on the region's edges
    assert not inside(Rect(0.55, 0.0, 0.5, 0.5, 0.0), region)
    assert not inside(Rect(0.0, 0.0, 0.4, 0.4, math.pi / 4), region)  # turned: two corners stick out in y


@pytest.mark.parametrize("margin", [0.0, 0.002])
def test_a_rods_footprint_is_its_width_across_and_length_along_plus_the_margin(margin):
    r = rod_rect(0.3, -0.1, 0.7, margin=margin)
    assert (r.cx, r.cy, r.yaw) == (0.3, -0.1, 0.7)
    assert r.hx == pytest.approx(C.ROD_WIDTH / 2 + margin) and r.hy == pytest.approx(C.ROD_LENGTH / 2 + margin)


def test_the_finger_pads_sit_either_side_of_the_hand_along_its_y_axis():
    yaw, width = 0.6, 0.05
    pads = finger_rects(0.4, 0.1, yaw, width)
    hand_y = rotation(yaw) @ [0.0, 1.0]  # the fingers close along the hand's local y
    centres = [np.array([p.cx, p.cy]) - [0.4, 0.1] for p in pads]
    for c in centres:
        assert abs(c @ rotation(yaw)[:, 0]) < 1e-12  # nothing along the hand's x
        assert abs(c @ hand_y) == pytest.approx(width / 2 + FINGER_FOOTPRINT[0] / 2)
    assert centres[0] @ hand_y < 0 < centres[1] @ hand_y or centres[1] @ hand_y < 0 < centres[0] @ hand_y
    for p in pads:
        assert (p.hx, p.hy, p.yaw) == (FINGER_FOOTPRINT[1] / 2, FINGER_FOOTPRINT[0] / 2, yaw)


def _aabb_xy(body: int, link: int, client: int) -> tuple[np.ndarray, np.ndarray]:
    from planner.world.bullet import p

    lo, hi = p.getAABB(body, link, physicsClientId=client)
    return np.array(lo[:2]), np.array(hi[:2])


def test_the_fixture_footprints_are_the_simulated_box_and_the_chest_with_its_drawer_swept_open():
    """The start generator keeps rods clear of these footprints: they must cover the bodies pybullet
    simulates (the drawer at both ends of its travel), and not by much more."""
    from planner.geometry import box_rect, drawer_sweep_rect
    from planner.world.bullet import p
    from planner.world.profile import model_profile
    from planner.world.scene import build_scene

    box = build_scene("rod-in-box", model_profile("rod-in-box"))
    try:
        lo, hi = _aabb_xy(box.box, -1, box.client)
        c = box_rect().corners()
        assert np.allclose(c.min(0), lo, atol=1e-3) and np.allclose(c.max(0), hi, atol=1e-3)
    finally:
        p.disconnect(box.client)
    chest = build_scene("rod-in-drawer", model_profile("rod-in-drawer"))
    try:
        boxes = [_aabb_xy(chest.chest, -1, chest.client), _aabb_xy(chest.chest, 0, chest.client)]
        p.resetJointState(chest.chest, 0, C.DRAWER_TRAVEL, physicsClientId=chest.client)
        boxes.append(_aabb_xy(chest.chest, 0, chest.client))
        lo, hi = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
        c = drawer_sweep_rect().corners()
        assert np.all(c.min(0) <= lo + 1e-6) and np.all(c.max(0) >= hi - 1e-6)  # covers every body
        assert np.all(lo - c.min(0) <= 0.01) and np.all(c.max(0) - hi <= 0.01)  # within 1 cm of them
    finally:
        p.disconnect(chest.client)


@pytest.mark.parametrize("footprint", ["box", "drawer"])
def test_a_fixture_margin_grows_the_footprint_on_every_side(footprint):
    from planner.geometry import box_rect, drawer_sweep_rect

    make = box_rect if footprint == "box" else drawer_sweep_rect
    a, b = make(), make(0.02)
    assert (b.cx, b.cy, b.yaw) == (a.cx, a.cy, a.yaw)
    assert (b.hx - a.hx, b.hy - a.hy) == pytest.approx((0.02, 0.02))
