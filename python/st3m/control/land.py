"""The land detector both controllers use (PX4's, simplified): is a vehicle resting at a ground target?

A vehicle is *landed* when its hover target and the vehicle itself are both
within ``land_height_m`` of resting on the gear (NED, ground at z = 0), it
moves slower than 0.5 m/s, and the target is not climbing away. Landed, the
PID idles its motors and clears its integrators, and the ST3M controller
clears its target integrator's bias: on the ground an altitude error cannot
be removed, and integrating it would wind the controller up into the ground.
"""

from __future__ import annotations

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
    gear = gear_height_m + land_height_m
    slow = np.linalg.norm(v_ned, axis=1) < _SLOW_M_S
    return (-targets[:, 2] <= gear) & (-pos[:, 2] <= gear) & slow & (target_vel[:, 2] >= -_CLIMB_M_S)
