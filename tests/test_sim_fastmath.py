"""The kernels' atan2 and tanh agree with libm to a few units in the last place."""

import math

import numba as nb
import numpy as np
import pytest

from st3m.sim import fastmath as F


@nb.njit
def _both(y, x, a, t):
    for i in range(y.size):
        a[i] = F.atan2(y[i], x[i])
        t[i] = F.tanh(y[i])


@pytest.mark.parametrize("scale", [1e-9, 1e-3, 0.5, 1.0, 30.0, 1e4])
def test_atan2_and_tanh_match_libm(scale):
    rng = np.random.default_rng(0)
    y, x = rng.normal(size=(2, 20000)) * scale
    a, t = np.empty_like(y), np.empty_like(y)
    _both(y, x, a, t)
    eps = np.finfo(float).eps
    assert np.max(np.abs(a - np.arctan2(y, x)) / np.abs(np.arctan2(y, x))) < 4 * eps
    assert np.max(np.abs(t - np.tanh(y)) / np.abs(np.tanh(y))) < 4 * eps


def test_known_values_and_the_axes():
    y = np.array([0.0, 1.0, -1.0, 0.0, 0.0, 1.0, 1.0, -1.0, 50.0, -50.0])
    x = np.array([1.0, 0.0, 0.0, -1.0, 0.0, 1.0, -1.0, -1.0, 1.0, 1.0])
    a, t = np.empty_like(y), np.empty_like(y)
    _both(y, x, a, t)
    expect = [0.0, math.pi / 2, -math.pi / 2, math.pi, 0.0, math.pi / 4, 3 * math.pi / 4, -3 * math.pi / 4]
    np.testing.assert_allclose(a[:8], expect, rtol=1e-15, atol=0)
    assert t[8] == 1.0 and t[9] == -1.0 and t[0] == 0.0
