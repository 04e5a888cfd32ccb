"""interp3 is np.interp per axis, bit for bit (the schedule and trajectory lookups of every tick)."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.planning.interp import interp3
from st3m.planning.trajectories import load_trajectory


def _ref(x, xp, fp):
    return np.stack([np.interp(x, xp, fp[:, i]) for i in range(3)], axis=-1)


def test_equals_np_interp_bit_for_bit():
    rng = np.random.default_rng(0)
    for k in (1, 2, 3, 17, 500):
        xp = np.cumsum(rng.uniform(0.001, 0.1, k)) - 0.3
        fp = rng.normal(size=(k, 3)) * 10
        x = np.concatenate(
            [rng.uniform(xp[0] - 1, xp[-1] + 1, 2000), xp, [xp[0], xp[-1], np.nan, np.inf, -np.inf]]
        )
        got, want = interp3(x, xp, fp), _ref(x, xp, fp)
        assert got.shape == want.shape == (x.size, 3)
        np.testing.assert_array_equal(got, want)


def test_shapes_follow_x():
    xp, fp = np.array([0.0, 1.0]), np.array([[0.0, 1.0, 2.0], [1.0, 3.0, 5.0]])
    assert interp3(0.5, xp, fp).shape == (3,)
    np.testing.assert_array_equal(interp3(0.5, xp, fp), [0.5, 2.0, 3.5])
    assert interp3(np.zeros((4, 2)), xp, fp).shape == (4, 2, 3)


def test_trajectory_lookup_unchanged():
    tr = load_trajectory("transition")
    t = np.linspace(-1.0, tr.t[-1] + 1.0, 3001)
    np.testing.assert_array_equal(tr.at(t), _ref(t, tr.t, tr.pos))


def test_refuses_no_samples():
    with pytest.raises(ValueError, match="K >= 1"):
        interp3(0.0, np.zeros(0), np.zeros((0, 3)))
