"""What counts as a crash, in one place (evaluation, hover acceptance, ground station, flight logs).

A vehicle has crashed when its state is not finite, when it is inverted (body
z axis pointing up: ``R[2, 2] < 0``), or when it meets the ground (CG within
5 cm of its gear height) sinking faster than :data:`CRASH_IMPACT_M_S`.
"""

from __future__ import annotations

import numpy as np

from st3m.sim.frames import rotmat

__all__ = ["CRASH_IMPACT_M_S", "CRASH_REASONS", "crash_codes", "crash_check"]

CRASH_IMPACT_M_S = 2.0  # ground impact faster than this is a crash
CRASH_REASONS = {0: "", 1: "non-finite state", 2: "inverted", 3: f"ground impact > {CRASH_IMPACT_M_S} m/s"}


def crash_codes(pos: np.ndarray, vel_ned: np.ndarray, r22: np.ndarray, gear_h: float) -> np.ndarray:
    """(N, 3) NED position, (N, 3) NED velocity, (N,) R[2, 2] -> (N,) codes of :data:`CRASH_REASONS`."""
    pos, vel_ned, r22 = np.asarray(pos), np.asarray(vel_ned), np.asarray(r22)
    finite = np.isfinite(pos).all(-1) & np.isfinite(vel_ned).all(-1) & np.isfinite(r22)
    with np.errstate(invalid="ignore"):
        inverted = finite & (r22 < 0.0)
        impact = finite & (-pos[..., 2] < gear_h + 0.05) & (vel_ned[..., 2] > CRASH_IMPACT_M_S)
    return np.where(~finite, 1, np.where(inverted, 2, np.where(impact, 3, 0)))


def crash_check(x: np.ndarray, gear_h: float) -> tuple[np.ndarray, np.ndarray]:
    """Simulator states (N, 18) -> (N,) crashed now, (N,) reason code (see :data:`CRASH_REASONS`)."""
    finite = np.isfinite(x).all(axis=1)
    xs = np.where(finite[:, None], x, 0.0)
    R = rotmat(xs[:, 6:10])
    vel_ned = np.einsum("nij,nj->ni", R, xs[:, 3:6])
    codes = np.where(finite, crash_codes(xs[:, 0:3], vel_ned, R[:, 2, 2], gear_h), 1)
    return codes > 0, codes
