"""References the ground station flies on its own: the controlled landing, and the climb to an air start.

:func:`landing_trajectory` is what ``st3m link`` flies on the first Ctrl-C,
on ``land`` typed in its status line, and (with ``--yes``) at the end of a
trajectory that ends in the air: brake at ``decel_m_s2`` along the current
velocity (the vehicle stops ``v^2 / (2 decel)`` ahead), hold there, descend
vertically at ``descent_m_s`` down to ``slow_height_m`` above the ground,
then at ``final_m_s`` to the ground, then on at ``sink_m_s`` to ``floor_m``
below the *estimated* ground, and stay there. The estimate's ground is not
the true one (a GPS is a metre off in height): the reference goes on sinking
gently until the vehicle rests on its gear, wherever that is. The supervisor
plays it through BalancePath like any trajectory, so the active controller
(policy or PID) flies it, and disarms when the land detector
(:mod:`st3m.control.touchdown`: impact, stillness, throttle probe) says
LANDED; altitude is only its hint.

:func:`with_takeoff` puts a vertical climb in front of a trajectory that
starts in the air: the vehicle arms on the ground below the start.

:class:`Touchdowns` measures the vertical speed of every ground contact
(the same 5 cm band above the gear as :mod:`st3m.flight.crash`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.control.land import LAND_HEIGHT_M
from st3m.errors import St3mError
from st3m.flight.crash import CRASH_IMPACT_M_S
from st3m.planning.trajectories import Trajectory, smoothstep5

__all__ = ["LandConfig", "landing_trajectory", "with_takeoff", "Touchdowns", "resting"]

CONTACT_BAND_M = 0.05  # m above resting on the gear: a ground contact, as st3m.flight.crash judges one
_AIRBORNE_M = 0.3  # m above resting on the gear: off the ground (a new contact may follow)
_REST_M_S = 0.5  # m/s: slower than this on the gear is at rest (st3m.control.land's 0.5 m/s)


@dataclass(frozen=True)
class LandConfig:
    """The controlled landing's reference (units in the names)."""

    decel_m_s2: float = 2.0  # braking along the velocity at the request
    brake_hold_s: float = 1.5  # hover at the stop point before descending
    descent_m_s: float = 1.0  # vertical speed down to slow_height_m
    slow_height_m: float = 2.0  # above the ground
    final_m_s: float = 0.4  # vertical speed for the last slow_height_m
    sink_m_s: float = 0.3  # vertical speed below the estimated ground
    floor_m: float = 1.5  # the reference sinks this far below the estimated ground, then stays
    ground_hold_s: float = 3.0  # the reference stays on the ground this long (then keeps its last point)
    period_s: float = 0.05  # sample spacing of the reference

    def __post_init__(self) -> None:
        for name in ("decel_m_s2", "descent_m_s", "slow_height_m", "final_m_s", "sink_m_s", "period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise St3mError(f"landing: {name} must be a finite number > 0, got {v!r}")
        for name in ("brake_hold_s", "ground_hold_s", "floor_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise St3mError(f"landing: {name} must be a finite number >= 0, got {v!r}")
        for name in ("final_m_s", "sink_m_s"):
            if getattr(self, name) >= CRASH_IMPACT_M_S:
                raise St3mError(
                    f"landing: {name} {getattr(self, name)} m/s is a crash (> {CRASH_IMPACT_M_S} m/s)"
                )


def landing_trajectory(pos: np.ndarray, vel: np.ndarray, config: LandConfig | None = None) -> Trajectory:
    """The landing reference from ``pos`` (3,) m NED moving at ``vel`` (3,) m/s NED (module docstring).

    The start is clamped to the ground (z <= 0); the end is ``floor_m`` below it. Its time 0 is the
    request.
    """
    c = config or LandConfig()
    p0 = np.asarray(pos, dtype=np.float64).copy()
    v0 = np.asarray(vel, dtype=np.float64).copy()
    if not (np.isfinite(p0).all() and np.isfinite(v0).all()):
        raise St3mError(f"landing: position {p0} and velocity {v0} must be finite")
    p0[2] = min(p0[2], 0.0)
    speed = float(np.linalg.norm(v0))
    t_brake = speed / c.decel_m_s2
    d = v0 / speed if speed > 0 else np.zeros(3)
    ts: list[float] = []
    ps: list[np.ndarray] = []
    n = math.ceil(t_brake / c.period_s)
    for k in range(n + 1):
        t = t_brake * k / n if n else 0.0
        p = p0 + v0 * t - 0.5 * c.decel_m_s2 * d * t * t
        p[2] = min(p[2], 0.0)
        ts.append(t)
        ps.append(p)
    stop = ps[-1].copy()
    t = ts[-1]

    def add(dur: float, f) -> None:
        nonlocal t
        m = max(1, math.ceil(dur / c.period_s))
        for k in range(1, m + 1):
            ts.append(t + dur * k / m)
            ps.append(f(k / m))
        t += dur

    add(max(c.brake_hold_s, c.period_s), lambda u: stop.copy())
    h0 = -float(stop[2])
    h_slow = min(h0, c.slow_height_m)

    def at_height(h: float) -> np.ndarray:
        return np.array([stop[0], stop[1], -h])

    if h0 > h_slow:
        add((h0 - h_slow) / c.descent_m_s, lambda u: at_height(h0 + (h_slow - h0) * u))
    if h_slow > 0:
        add(h_slow / c.final_m_s, lambda u: at_height(h_slow * (1.0 - u)))
    if c.floor_m > 0:
        add(c.floor_m / c.sink_m_s, lambda u: at_height(-c.floor_m * u))
    add(max(c.ground_hold_s, c.period_s), lambda u: at_height(-c.floor_m))
    return Trajectory("land", np.array(ts), np.array(ps))


def with_takeoff(traj: Trajectory, climb_m_s: float = 1.0, hold_s: float = 2.0) -> Trajectory:
    """``traj`` itself when it starts on the ground; else a climb from the ground below its start first.

    The climb is a smooth (quintic) rise at ``climb_m_s`` on average (at least
    3 s), then ``hold_s`` of hover at the start; the trajectory follows,
    shifted in time. The result starts on the ground, where the pre-arm
    checks expect the vehicle.
    """
    if traj.start_on_ground:
        return traj
    s = traj.start
    ground = np.array([s[0], s[1], 0.0])
    dur = max(3.0, -float(s[2]) / climb_m_s)
    u = np.linspace(0.0, 1.0, max(2, int(dur / 0.05) + 1))
    climb = ground + (s - ground) * smoothstep5(u)[:, None]
    t = np.concatenate([[0.0], 1.0 + u * dur, [1.0 + dur + hold_s], 1.0 + dur + hold_s + traj.t[1:]])
    p = np.concatenate([ground[None], climb, s[None], traj.pos[1:]])
    return Trajectory(traj.name, t, p, start_on_ground=True)


def resting(pos: np.ndarray, vel: np.ndarray, gear_height_m: float) -> bool:
    """On the gear (within the land detector's band) and slower than 0.5 m/s."""
    return bool(-float(pos[2]) <= gear_height_m + LAND_HEIGHT_M and float(np.linalg.norm(vel)) < _REST_M_S)


class Touchdowns:
    """The descent speed (m/s, down positive) of each ground contact seen in the position samples.

    A contact starts when a vehicle that was at least 0.3 m above resting on
    its gear (or never seen yet) comes within 5 cm of it; its speed is the
    largest downward speed of that sample and the one before (the sample rate
    may miss the instant itself).
    """

    def __init__(self, gear_height_m: float) -> None:
        self.gear = gear_height_m
        self.speeds: list[float] = []
        self.times: list[float] = []
        self._airborne = False
        self._prev_vz = 0.0

    def update(self, t: float, pos: np.ndarray, vel: np.ndarray) -> float | None:
        """Feed one sample at flight time ``t`` (s); returns the contact's speed when one starts."""
        h = -float(pos[2]) - self.gear
        vz = float(vel[2])
        got = None
        if h > _AIRBORNE_M:
            self._airborne = True
        elif self._airborne and h <= CONTACT_BAND_M:
            self._airborne = False
            got = max(vz, self._prev_vz)
            self.speeds.append(got)
            self.times.append(t)
        self._prev_vz = vz
        return got

    @property
    def worst(self) -> float | None:
        return max(self.speeds) if self.speeds else None
