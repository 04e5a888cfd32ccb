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

Chosen on the tuning trajectories (5 randomised seeds from seed 100, with
the integrator (0.4/s, 2 m at the time) and the velocity damping on,
BalancePath lead 0.45 s; score as in ``st3m tune-planner``, then mean
|pitch| deg, max / mean error m; ``python -m st3m.control.heading`` prints
the sweep, at the controller's current settings, since then lead 0.38 s, so
a re-run differs slightly). For the shipped policy:

    speed_on yaw_rate   score  tune-turn            tune-steps           tune-transition
    off                 2.060  3.34  8.43 / 3.46    1.89  3.65 / 1.21    4.37  2.28 / 1.04
    2 m/s    0.5 rad/s  1.857  7.03  2.46 / 1.50    2.00  3.65 / 1.23    (unchanged: north)
    2 m/s    1 rad/s    1.873  7.02  2.45 / 1.50    2.15  3.67 / 1.27
    3 m/s    0.5 rad/s  1.845  7.03  2.46 / 1.50    1.89  3.65 / 1.21
    3 m/s    1 rad/s    1.844  7.02  2.45 / 1.50    1.89  3.65 / 1.21   <- shipped
    3 m/s    2 rad/s    1.843  7.02  2.44 / 1.49    1.89  3.65 / 1.21
    2 m/s    2 rad/s    1.931  7.02  2.44 / 1.49    2.75  3.74 / 1.41

Below 3 m/s BalancePath's targets between step moves would swing the nose
for nothing; at 3 m/s the turn gains all of it and the steps lose nothing.
tune-cruise heads north, where no setting changes anything (4.37 2.88 /
1.11); the table predates the controller's land detector, which moves the
scores by about 0.001. 2 rad/s scores 0.001 lower than the shipped 1 rad/s, within the
sweep's noise; the setting chosen before the damping stays.

Scores are ratios to the PID of the time, since re-tuned
(``st3m.control.pid_tune``); this sweep was not re-run against it (the lead's
was, and kept its choice: ``st3m.eval.controllers``).

Whether it helps depends on the policy: it needs one that yaws briskly. A
policy trained with the reward scaled by 0.1 (seed 0, not shipped) flew
the turn sideways better and yawed more slowly, and lost a little with it
(lead 0.45 s): off 3.90 8.81 / 3.43, on (3 m/s, 1 rad/s) 5.41 9.52 / 3.60.
Re-run the sweep after retraining; ``st3m eval --no-heading`` turns it off.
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


def _sweep() -> None:  # pragma: no cover - a tuning aid, run by hand
    from st3m.control.factory import make_controller
    from st3m.eval.planner_tune import pid_reference, score_on_tuning, tuning_cells
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    ref = pid_reference(vehicle)
    grid = [None] + [HeadingFollow(s, r) for s, r in ((2.0, 0.5), (2.0, 1.0), (3.0, 0.5), (3.0, 1.0),
                                                      (3.0, 2.0), (2.0, 2.0))]  # fmt: skip
    print("speed_on yaw_rate | score | per tuning trajectory: mean |pitch| deg, max / mean error m")
    for cfg in grid:
        ctl = make_controller("st3m", vehicle, heading=cfg)  # cfg None: off
        row = ["off" if cfg is None else f"{cfg.speed_on_m_s:g} m/s {cfg.yaw_rate_rad_s:g} rad/s"]
        print(" | ".join(row + tuning_cells(score_on_tuning(ctl, vehicle, ref))), flush=True)


if __name__ == "__main__":  # pragma: no cover
    _sweep()
