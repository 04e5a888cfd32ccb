"""Accelerometer six-position calibration: per body axis a bias and a scale from six still readings.

The vehicle is held still in six positions, each putting one body axis
(FRD) along gravity, up or down: level and upside down (z), nose down and up
(x), right and left side down (y). Still, the accelerometer reads the
specific force -g in body axes: -9.81 m/s^2 on the axis that points down.
With the vehicle's correction ``(raw - bias) * scale`` (``st3m_params.h``),
an axis that reads ``r_up`` (+g expected) and ``r_down`` (-g expected) gets

    bias  = (r_up + r_down) / 2
    scale = 2 g / (r_up - r_down)

A position that does not look like its description (the axis reads less
than half of g, or another axis more) is refused with the position named.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from st3m.errors import St3mError

__all__ = ["GRAVITY_M_S2", "POSITIONS", "six_position"]

GRAVITY_M_S2 = 9.80665
POSITIONS = (
    ("level, right side up", 2, -1),
    ("upside down", 2, +1),
    ("nose down (on its nose)", 0, -1),
    ("nose up (on its tail)", 0, +1),
    ("right side down (on its right side)", 1, -1),
    ("left side down (on its left side)", 1, +1),
)
"""(what the operator does, the body axis along gravity, the sign of its reading)."""


def six_position(means: Sequence[Sequence[float]]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(bias m/s^2, scale) per body axis x, y, z from the mean readings (m/s^2) in :data:`POSITIONS` order."""
    if len(means) != 6 or any(len(m) != 3 for m in means):
        raise St3mError("six-position calibration needs 6 readings of 3 axes")
    g = GRAVITY_M_S2
    for (what, axis, sign), m in zip(POSITIONS, means, strict=True):
        if not all(math.isfinite(v) for v in m):
            raise St3mError(f"position '{what}': the readings are not finite; check the IMU")
        if sign * m[axis] < 0.5 * g or any(abs(m[k]) > 0.5 * g for k in range(3) if k != axis):
            raise St3mError(
                f"position '{what}': the accelerometer reads ({m[0]:.2f}, {m[1]:.2f}, {m[2]:.2f}) m/s^2, "
                "not gravity along that axis; redo the calibration, placing the vehicle as asked"
            )
    bias, scale = [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]
    for axis in range(3):
        up = next(m[axis] for (_, a, s), m in zip(POSITIONS, means, strict=True) if a == axis and s > 0)
        down = next(m[axis] for (_, a, s), m in zip(POSITIONS, means, strict=True) if a == axis and s < 0)
        bias[axis] = 0.5 * (up + down)
        scale[axis] = 2.0 * g / (up - down)
    return tuple(bias), tuple(scale)
