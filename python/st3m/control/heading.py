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

from dataclasses import dataclass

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
        v = np.asarray(target_vel, dtype=np.float64)
        if self.psi.shape[0] != v.shape[0]:
            self.reset(v.shape[0])
        speed = np.hypot(v[:, 0], v[:, 1])
        want = np.arctan2(v[:, 1], v[:, 0])
        turn = np.angle(np.exp(1j * (want - self.psi)))  # the short way round, in (-pi, pi]
        lim = self.cfg.yaw_rate_rad_s * self.dt
        follow = np.isfinite(speed) & (speed > self.cfg.speed_on_m_s)
        turned = np.angle(np.exp(1j * (self.psi + np.clip(turn, -lim, lim))))
        self.psi = np.where(follow, turned, self.psi)
        return self.psi


def yaw_frame(psi: np.ndarray, R: np.ndarray, delta_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,), (N, 3, 3) body -> NED, (N, 3) NED -> the same seen from the frame turned by psi about z."""
    c, s = np.cos(psi), np.sin(psi)
    rt = np.zeros((psi.shape[0], 3, 3))  # Rz(psi)^T
    rt[:, 0, 0] = c
    rt[:, 0, 1] = s
    rt[:, 1, 0] = -s
    rt[:, 1, 1] = c
    rt[:, 2, 2] = 1.0
    return np.einsum("nij,njk->nik", rt, R), np.einsum("nij,nj->ni", rt, delta_p)
