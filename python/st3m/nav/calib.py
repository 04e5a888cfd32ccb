"""The gyro rest calibration: the gyro's bias from samples taken while the vehicle is still.

In a hover nothing measures heading, so the yaw-rate bias is unobservable
until the flight accelerates; a filter started with a wide gyro-bias
uncertainty lets its yaw wander on weak velocity coupling meanwhile. The
vehicle rests before it may arm, so the mean gyro over that rest is its bias
(:func:`rest_gyro_bias`), taken off every sample, and the filter is started
with the calibration's own uncertainty instead of the wide default: three
standard errors of the mean, but never below :data:`GYRO_BIAS_SIGMA_FLOOR`
(turn-on to in-flight drift, temperature). Used by the ground station
(:class:`st3m.link.navstate.GroundNav`) and by ``st3m bench nav``.
"""

from __future__ import annotations

import math

import numpy as np

from st3m.errors import St3mError

__all__ = ["GYRO_BIAS_SIGMA_FLOOR", "rest_gyro_bias"]

GYRO_BIAS_SIGMA_FLOOR = 0.002  # rad/s (0.11 deg/s): what a rest calibration is trusted to, at best


def rest_gyro_bias(gyro) -> tuple[np.ndarray, float]:
    """(bias (3,) rad/s, its 1-sigma rad/s) from gyro samples (N, 3) rad/s taken at rest, N >= 2.

    The sigma is ``max(GYRO_BIAS_SIGMA_FLOOR, 3 * std / sqrt(N))`` (the largest
    axis' sample standard deviation): the filter's initial gyro-bias sigma.
    """
    g = np.asarray(gyro, dtype=float)
    if g.ndim != 2 or g.shape[1] != 3 or g.shape[0] < 2 or not np.all(np.isfinite(g)):
        raise St3mError(f"rest calibration needs >= 2 finite gyro samples of 3 axes, got shape {g.shape}")
    se = float(np.max(np.std(g, axis=0, ddof=1))) / math.sqrt(g.shape[0])
    return g.mean(axis=0), max(GYRO_BIAS_SIGMA_FLOOR, 3.0 * se)
