"""Planar geometry: oriented rectangles (footprints) and their overlap, for preconditions and models."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner import constants as C

FINGER_FOOTPRINT = (0.022, 0.020)  # a Panda finger pad seen from above: along the hand's y, along its x


@dataclass(frozen=True)
class Rect:
    """A rectangle in the xy plane: centre, half sizes along its local x and y, heading of its local x."""

    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float

    def corners(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ax = np.array([c, s]) * self.hx
        ay = np.array([-s, c]) * self.hy
        ctr = np.array([self.cx, self.cy])
        return np.array([ctr + ax + ay, ctr - ax + ay, ctr - ax - ay, ctr + ax - ay])

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([c, s]), np.array([-s, c])

    def contains(self, x: float, y: float) -> bool:
        ux, uy = self.axes()
        d = np.array([x - self.cx, y - self.cy])
        return bool(abs(d @ ux) <= self.hx + 1e-12 and abs(d @ uy) <= self.hy + 1e-12)


def overlap(a: Rect, b: Rect) -> bool:
    """Separating-axis test of two oriented rectangles."""
    ca, cb = a.corners(), b.corners()
    for axis in (*a.axes(), *b.axes()):
        pa, pb = ca @ axis, cb @ axis
        if pa.max() < pb.min() or pb.max() < pa.min():
            return False
    return True


def inside(a: Rect, region: Rect) -> bool:
    """Whether every corner of `a` lies in `region`."""
    return all(region.contains(float(x), float(y)) for x, y in a.corners())


def rod_rect(x: float, y: float, yaw: float, margin: float = 0.0) -> Rect:
    """A rod's footprint: its long side is its local y."""
    return Rect(x, y, C.ROD_WIDTH / 2 + margin, C.ROD_LENGTH / 2 + margin, yaw)


def finger_rects(x: float, y: float, yaw: float, width: float) -> tuple[Rect, Rect]:
    """Footprints of the two finger pads for a hand at (x, y, yaw) opened to `width`.

    The fingers move along the hand's y axis, which points along yaw - pi/2 in the world.
    """
    dy = np.array([math.sin(yaw), -math.cos(yaw)])
    off = (width / 2 + FINGER_FOOTPRINT[0] / 2) * dy
    return tuple(
        Rect(x + sgn * off[0], y + sgn * off[1], FINGER_FOOTPRINT[1] / 2, FINGER_FOOTPRINT[0] / 2, yaw)
        for sgn in (1.0, -1.0)
    )  # type: ignore[return-value]


def box_rect(margin: float = 0.0) -> Rect:
    """Outer footprint of the box."""
    return Rect(C.BOX_CENTER[0], C.BOX_CENTER[1], C.BOX_INNER[0] / 2 + C.BOX_WALL + margin,
                C.BOX_INNER[1] / 2 + C.BOX_WALL + margin, 0.0)


def drawer_sweep_rect(margin: float = 0.0) -> Rect:
    """Footprint of the chest plus everything the drawer can sweep when fully opened."""
    y0 = C.DRAWER_FRONT_Y_CLOSED - C.DRAWER_TRAVEL - C.DRAWER_WALL
    y1 = C.CHEST_FRONT_Y + C.CHEST_DEPTH
    hx = C.CHEST_INNER_HALF_X + C.CHEST_WALL
    return Rect(C.CHEST_CENTER_X, (y0 + y1) / 2, hx + margin, (y1 - y0) / 2 + margin, 0.0)
