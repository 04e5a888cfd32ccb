"""The gyro rest calibration (st3m.nav.calib): known answers and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.nav.calib import GYRO_BIAS_SIGMA_FLOOR, rest_gyro_bias


def test_bias_is_the_mean_and_sigma_three_standard_errors():
    rng = np.random.default_rng(0)
    g = np.array([0.01, -0.02, 0.005]) + rng.normal(size=(400, 3)) * [0.05, 0.01, 0.01]
    bias, sig = rest_gyro_bias(g)
    np.testing.assert_allclose(bias, g.mean(axis=0))
    assert sig == pytest.approx(3 * np.std(g[:, 0], ddof=1) / 20.0)  # the noisiest axis, N = 400
    assert sig == pytest.approx(0.0075, rel=0.1)


def test_quiet_gyro_sigma_is_the_floor():
    bias, sig = rest_gyro_bias(np.full((200, 3), 0.01))
    np.testing.assert_allclose(bias, 0.01)
    assert sig == GYRO_BIAS_SIGMA_FLOOR


@pytest.mark.parametrize("g", [np.zeros((1, 3)), np.zeros((10, 2)), np.full((5, 3), np.nan), np.zeros(3)])
def test_bad_samples_refused(g):
    with pytest.raises(St3mError, match="rest calibration needs"):
        rest_gyro_bias(g)
