"""The state vector's layout: every named slice holds the fields it says, and a State is immutable."""

import math

import numpy as np
import pytest

from planner.state import (
    DRAWER, EE, GRIPPER, INDEX, OBJECTS, POSITIONS, ROD0, ROD1, ROD_YAWS, RODS, STATE_DIM, STATE_FIELDS, YAWS, State,
    fold_half_turn, layout, pose_slice, wrap_angle)


def test_the_named_slices_hold_the_fields_they_name():
    fields = np.array(STATE_FIELDS)
    assert list(fields[EE]) == ["ee_x", "ee_y", "ee_z", "ee_yaw"]
    assert list(fields[ROD0]) == ["rod0_x", "rod0_y", "rod0_z", "rod0_yaw"] and RODS == (ROD0, ROD1)
    assert list(fields[ROD1]) == ["rod1_x", "rod1_y", "rod1_z", "rod1_yaw"]
    assert fields[GRIPPER] == "gripper_width" and list(fields[DRAWER]) == ["drawer_x", "drawer_y", "drawer_z"]
    assert [fields[i] for i in YAWS] == ["ee_yaw", "rod0_yaw", "rod1_yaw"] and ROD_YAWS == YAWS[1:]
    assert sorted([*POSITIONS, *YAWS, GRIPPER]) == list(range(STATE_DIM)) == sorted(INDEX.values())
    for obj in OBJECTS:
        assert list(fields[pose_slice(obj)]) == [f"{obj}_{c}" for c in ("x", "y", "z", "yaw")]
    with pytest.raises(ValueError, match="drawer"):
        pose_slice("drawer")
    assert layout()["fields"] == list(STATE_FIELDS)


def test_a_state_from_its_parts_reads_back_by_name_and_cannot_be_changed():
    s = State.from_parts([1, 2, 3, 0.5], [4, 5, 6, 0.1], [7, 8, 9, -0.2], 0.03)
    assert list(s.drawer) == [0.0, 0.0, 0.0]  # a task without a drawer
    assert list(s.ee) == [1, 2, 3, 0.5] and list(s.rod(1)) == [7, 8, 9, -0.2] and s.gripper_width == 0.03
    assert s.as_dict()["rod0_yaw"] == 0.1 and list(s.pose("rod0")) == [4, 5, 6, 0.1]
    with pytest.raises(ValueError):
        s.vec[0] = 9.0
    t = s.replace(rod1_y=-1.0).with_vec(DRAWER, [0.4, 0.1, 0.045])
    assert t.rod(1)[1] == -1.0 and list(t.drawer) == [0.4, 0.1, 0.045] and s.rod(1)[1] == 8.0
    with pytest.raises(ValueError, match="16 values"):
        State(np.zeros(STATE_DIM - 1))
    with pytest.raises(ValueError, match="non-finite"):
        State(np.full(STATE_DIM, np.nan))


@pytest.mark.parametrize("a, wrapped", [(0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (4.0, 4.0 - 2 * math.pi),
                                        (-4.0, 2 * math.pi - 4.0), (7.0, 7.0 - 2 * math.pi)])
def test_wrap_angle_lands_in_the_half_open_turn(a, wrapped):
    assert float(wrap_angle(a)) == pytest.approx(wrapped, abs=1e-12)
    assert np.allclose(wrap_angle(np.array([a, a])), wrapped)


def test_folds_keep_arrays_arrays():
    a = np.array([0.0, math.pi / 2, 2.0])
    assert np.allclose(fold_half_turn(a), [0.0, -math.pi / 2, 2.0 - math.pi])
