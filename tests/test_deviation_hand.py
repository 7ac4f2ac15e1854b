"""Model deviation by hand: hand + half of each rod + drawer, positions only."""

from __future__ import annotations

import numpy as np

from planner.deviation import deviation
from planner.state import STATE_DIM


def pair() -> tuple[np.ndarray, np.ndarray]:
    predicted = np.zeros(STATE_DIM)
    observed = np.zeros(STATE_DIM)
    observed[0:4] = [0.3, 0.4, 0.0, 1.0]  # hand: 0.5 m (3-4-5), yaw ignored
    observed[4:8] = [0.0, 0.0, 0.2, -2.0]  # rod0: 0.2 m straight up, half counts: 0.1
    observed[8:12] = [0.06, 0.0, 0.08, 0.5]  # rod1: 0.1 m, half counts: 0.05
    observed[12] = 0.04  # gripper width ignored
    observed[13:16] = [0.0, 0.03, 0.04]  # drawer: 0.05 m
    return predicted, observed


def test_deviation_by_hand():
    p, o = pair()
    assert abs(float(deviation(p, o)) - 0.7) < 1e-12
    assert abs(float(deviation(o, p)) - 0.7) < 1e-12  # symmetric
    assert float(deviation(o, o)) == 0.0
    # each object alone
    for sl, want in ((slice(0, 4), 0.5), (slice(4, 8), 0.1), (slice(8, 12), 0.05), (slice(13, 16), 0.05),
                     (slice(12, 13), 0.0)):
        only = np.zeros(STATE_DIM)
        only[sl] = o[sl]
        assert abs(float(deviation(np.zeros(STATE_DIM), only)) - want) < 1e-12, sl


def test_deviation_batches():
    p, o = pair()
    shifted = o.copy()
    shifted[0:3] += [0.0, 0.0, 1.0]  # hand now (0.3, 0.4, 1.0) from the origin: sqrt(1.25)
    d = deviation(np.stack([p, p, o]), np.stack([o, shifted, o]))
    assert d.shape == (3,)
    np.testing.assert_allclose(d, [0.7, np.sqrt(1.25) + 0.2, 0.0], rtol=0, atol=1e-12)
    assert np.ndim(deviation(p, o)) == 0
