"""The evaluation's landing: the ground station's, for N simulated vehicles at once.

:func:`st3m.eval.sim.fly` with ``landing=True`` ends each flight as
``st3m link --yes`` does (:mod:`st3m.link.supervisor`): once the plan is done
for a vehicle, its target follows the landing reference from the plan's end
(:func:`st3m.link.landing.landing_trajectory`: down to the ground, then on
at :attr:`~st3m.link.landing.LandConfig.sink_m_s` to
:attr:`~st3m.link.landing.LandConfig.floor_m` below the estimated ground),
and its land detector (:class:`st3m.control.touchdown.Touchdown`, the C
core's ``st3m_land``, fed with the simulated accelerometer and gyro) decides:
while it probes, the rotors run at the probe level; when it says LANDED, the
vehicle is disarmed (throttles 0, tilts at the trim) for the rest of the
flight. The altitude (the estimate's) is only the detector's hint.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from st3m.control.touchdown import LandVerdict, Touchdown, TouchdownConfig
from st3m.link.landing import LandConfig, landing_trajectory

__all__ = ["EvalLanding"]


class EvalLanding:
    """N vehicles' landing state (module docstring).

    Args:
        end: (3,) the plan's last point, m NED (where the landing begins).
        trim_command: (5,) the hover trim command (throttles 1-3, tilts 1-2).
        gear_height_m: the CG's height above the gear contact, m.
        n: vehicles.
        dt: control period, s.
        config: the landing reference's sink rate and floor (the ground station's).
        touchdown: the detector's hint and probe.
    """

    def __init__(
        self,
        end: np.ndarray,
        trim_command: np.ndarray,
        gear_height_m: float,
        n: int,
        dt: float,
        config: LandConfig | None = None,
        touchdown: TouchdownConfig | None = None,
    ) -> None:
        self.cfg = config or LandConfig()
        self.end = np.asarray(end, dtype=np.float64).reshape(3)
        self.ground_end = -float(self.end[2]) < 0.5
        # a ground-ending plan sinks on at once (no hover at the ground), as the ground station's
        self._cfg = replace(self.cfg, brake_hold_s=0.0) if self.ground_end else self.cfg
        self.ref = landing_trajectory(self.end, np.zeros(3), self._cfg)
        self.trim = np.asarray(trim_command, dtype=np.float64).reshape(5)
        self.dt = float(dt)
        self.touch = [Touchdown(self.trim[0:3], gear_height_m, touchdown) for _ in range(n)]
        self.t_done = np.full(n, np.nan)  # s: when the plan was done for each vehicle
        self.landed_step = -np.ones(n, dtype=np.int64)  # the step each was disarmed at, -1: never
        self.probe_steps = np.zeros(n, dtype=np.int64)

    @property
    def disarmed(self) -> np.ndarray:
        """(N,) bool: the detector said LANDED and the vehicle's motors are stopped."""
        return self.landed_step >= 0

    def target(self, t: float, targets: np.ndarray, done: np.ndarray) -> np.ndarray:
        """(N, 3) targets at ``t`` (s): past the plan's end, the landing reference's."""
        d = np.asarray(done, dtype=bool).reshape(-1)
        out = np.array(targets, dtype=np.float64, copy=True)
        self.t_done[d & np.isnan(self.t_done)] = t
        sinking = ~np.isnan(self.t_done)
        if sinking.any():
            out[sinking] = self.ref.at(t - self.t_done[sinking])
        return out

    def command(
        self,
        k: int,
        cmd: np.ndarray,
        accel: np.ndarray,
        gyro: np.ndarray,
        est_pos: np.ndarray,
        targets: np.ndarray,
    ) -> np.ndarray:
        """(N, 5) commands at step ``k``: the detector fed with (N, 3) ``accel``/``gyro`` (body axes)."""
        out = np.array(cmd, dtype=np.float64, copy=True)
        t_us = int(round(k * self.dt * 1e6))
        for i, td in enumerate(self.touch):
            if self.landed_step[i] >= 0:
                out[i, 0:3] = 0.0
                out[i, 3:5] = self.trim[3:5]
                continue
            v = td.update(t_us, accel[i], gyro[i], est_pos[i], targets[i], not np.isnan(self.t_done[i]))
            if v is LandVerdict.PROBING:
                out[i, 0:3] = td.probe()
                self.probe_steps[i] += 1
            elif v is LandVerdict.LANDED:
                self.landed_step[i] = k
                out[i, 0:3] = 0.0
                out[i, 3:5] = self.trim[3:5]
        return out
