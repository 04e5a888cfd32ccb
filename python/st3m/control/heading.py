"""Heading follow: let the north-trained hover policy face the way the targets move.

HRM trains the policy to hold its nose north (the reward's heading term) and
its cruise episodes move north, so a bare policy flies any other direction
sideways or backwards: on a turn the vehicle rolls instead of using its
tilting rotors, and lags far behind. The dynamics are invariant under a
rotation about the vertical (gravity is along z), so the ST3M controller
shows the policy the world in a frame turned by a heading reference psi:

    R' = Rz(psi)^T R,    Delta P' = Rz(psi)^T Delta P    (body-frame V, omega unchanged)

In that frame "north" is psi, and the policy turns its nose there. psi
follows the direction of the targets' horizontal motion while they move
faster than ``speed_on_m_s``, turning at most ``yaw_rate_rad_s`` the short
way round, and holds when they are slower (hover, step moves between hover
points, vertical climbs). It starts at 0, the heading HRM trains.

Whether it helps depends on the policy: it needs one that yaws briskly.
``st3m eval --no-heading`` turns it off. The shipped values were chosen on
the tuning trajectories by ``st3m tune-sweep heading``; the record is
``docs/tuning/heading.toml`` (see ``docs/tuning.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.errors import St3mError

__all__ = ["HeadingFollow", "HeadingReference", "DEFAULT_HEADING", "HEADING_FOLLOW", "yaw_frame"]


@dataclass(frozen=True)
class HeadingFollow:
    """Parameters of the heading reference (see the module docstring)."""

    speed_on_m_s: float = 3.0  # m/s, horizontal target speed above which psi follows the motion
    yaw_rate_rad_s: float = 1.0  # rad/s, the fastest psi turns

    def __post_init__(self) -> None:
        for name in ("speed_on_m_s", "yaw_rate_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"HeadingFollow.{name} must be a finite number >= 0, got {v!r}")


HEADING_FOLLOW = HeadingFollow()  # the tuned parameters
DEFAULT_HEADING: HeadingFollow | None = HEADING_FOLLOW  # what the ST3M controller flies unless told


class HeadingReference:
    """psi (rad, from north, NED) for N vehicles, updated once per control tick from their targets'
    velocities."""

    def __init__(self, config: HeadingFollow, dt: float) -> None:
        if not dt > 0:
            raise St3mError(f"the control period must be > 0 s, got {dt!r}")
        self.cfg = config
        self.dt = float(dt)
        self.psi = np.zeros(0)

    def reset(self, n: int) -> None:
        self.psi = np.zeros(n)

    def __call__(self, target_vel: np.ndarray) -> np.ndarray:
        """(N, 3) the hover targets' velocities (m/s, NED) -> (N,) psi."""
        v = np.ascontiguousarray(target_vel, dtype=np.float64)
        if self.psi.shape[0] != v.shape[0]:
            self.reset(v.shape[0])
        psi = np.empty_like(self.psi)
        _follow(v, self.psi, self.cfg.speed_on_m_s, self.cfg.yaw_rate_rad_s * self.dt, psi)
        self.psi = psi
        return psi


@nb.njit(cache=True)
def _wrap(x):
    """The angle of exp(i x), in (-pi, pi] (as ``np.angle(np.exp(1j * x))``)."""
    return math.atan2(math.sin(x), math.cos(x))


@nb.njit(cache=True)
def _follow(v, psi, speed_on, lim, out):
    """One tick of the rule of the module docstring per vehicle (compiled)."""
    for i in range(v.shape[0]):
        speed = math.hypot(v[i, 0], v[i, 1])
        if math.isfinite(speed) and speed > speed_on:
            turn = _wrap(math.atan2(v[i, 1], v[i, 0]) - psi[i])  # the short way round
            out[i] = _wrap(psi[i] + min(max(turn, -lim), lim))
        else:
            out[i] = psi[i]


def yaw_frame(psi: np.ndarray, R: np.ndarray, delta_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,), (N, 3, 3) body -> NED, (N, 3) NED -> the same seen from the frame turned by psi about z."""
    f = np.ascontiguousarray
    Rf, dp = f(R, dtype=np.float64), f(delta_p, dtype=np.float64)
    R2, dp2 = np.empty(Rf.shape), np.empty(dp.shape)
    _yaw(f(psi, dtype=np.float64), Rf, dp, R2, dp2)
    return R2, dp2


@nb.njit(cache=True)
def _yaw(psi, R, dp, R2, dp2):
    """Rz(psi)^T R and Rz(psi)^T delta_p per vehicle (compiled; Rz^T = [[c, s, 0], [-s, c, 0], [0, 0, 1]])."""
    for i in range(psi.shape[0]):
        c, s = math.cos(psi[i]), math.sin(psi[i])
        for k in range(3):
            R2[i, 0, k] = c * R[i, 0, k] + s * R[i, 1, k]
            R2[i, 1, k] = -s * R[i, 0, k] + c * R[i, 1, k]
            R2[i, 2, k] = R[i, 2, k]
        dp2[i, 0] = c * dp[i, 0] + s * dp[i, 1]
        dp2[i, 1] = -s * dp[i, 0] + c * dp[i, 1]
        dp2[i, 2] = dp[i, 2]


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
_follow(np.zeros((1, 3)), np.zeros(1), 0.0, 0.0, np.zeros(1))
yaw_frame(np.zeros(1), np.zeros((1, 3, 3)), np.zeros((1, 3)))
