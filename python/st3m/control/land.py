"""The land detector both controllers use (PX4's, simplified): is a vehicle resting at a ground target?

A vehicle is *landed* when its hover target and the vehicle itself are both
within ``land_height_m`` of resting on the gear (NED, ground at z = 0), it
moves slower than 0.5 m/s, and the target is not climbing away. Landed, the
PID idles its motors and clears its integrators, and the ST3M controller
clears its target integrator's bias: on the ground an altitude error cannot
be removed, and integrating it would wind the controller up into the ground.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["LAND_HEIGHT_M", "landed"]

LAND_HEIGHT_M = 0.15  # m above resting on the gear
_SLOW_M_S = 0.5  # m/s, the vehicle's speed below which it may be resting
_CLIMB_M_S = 0.05  # m/s, a target rising faster than this is taking off


def landed(
    targets: np.ndarray, pos: np.ndarray, v_ned: np.ndarray, target_vel: np.ndarray, gear_height_m: float,
    land_height_m: float = LAND_HEIGHT_M,
) -> np.ndarray:  # fmt: skip
    """(N, 3) targets and positions (m), vehicle and target velocities (m/s), all NED -> (N,) landed."""
    f = np.ascontiguousarray
    t, p = f(targets, dtype=np.float64), f(pos, dtype=np.float64)
    v, tv = f(v_ned, dtype=np.float64), f(target_vel, dtype=np.float64)
    if not t.shape == p.shape == v.shape == tv.shape:  # rows broadcast as numpy would
        shape = np.broadcast_shapes(t.shape, p.shape, v.shape, tv.shape)
        t, p, v, tv = (f(np.broadcast_to(a, shape)) for a in (t, p, v, tv))
    out = np.empty(p.shape[0], dtype=np.bool_)
    _landed(t, p, v, tv, float(gear_height_m + land_height_m), out)  # compiled: the rule below, per row
    return out


@nb.njit(cache=True)
def _landed(t, p, v, tv, gear, out):
    for i in range(p.shape[0]):
        speed = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])  # as np.linalg.norm
        out[i] = (
            (-t[i, 2] <= gear) and (-p[i, 2] <= gear) and (speed < _SLOW_M_S) and (tv[i, 2] >= -_CLIMB_M_S)
        )


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
landed(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), 0.0)
