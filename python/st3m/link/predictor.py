"""Delay compensation for the ground mode: a Smith-predictor-style estimator.

Through a link whose round trip is ``R`` (:mod:`st3m.link.rtt`: from the
TELEMETRY instant a command answers to the first TELEMETRY that shows it
applied) the ground station computes, at the TELEMETRY instant ``T``, a
command that starts acting on the vehicle at ``T + R``; the controllers were
tuned and trained with it acting at once (``st3m eval``). Meanwhile the
commands already in flight act on the vehicle. The predictor therefore hands
the controller the state at ``T + H``, ``H = R`` in whole control periods
(the *horizon*), instead of the state at ``T``:

1. the actuators' state at ``T`` (rotor speeds, tilts) is rebuilt by running
   the vehicle model over the ``warmup_s`` before ``T`` under the commands
   that were acting then;
2. from the estimate at ``T`` and those actuators, the model
   (:func:`st3m.sim.dynamics.step_inplace`, the sim's own plant with the
   vehicle's nominal parameters) is stepped over ``H`` under the commands in
   flight, each applied from ``H`` after the TELEMETRY instant it answered.

The controller then aims at the reference at ``T + H`` (the supervisor plays
the schedule ahead by ``H``). With ``H = 0`` the prediction is the estimate
itself. Pure apart from the command history it is given; no clock.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError
from st3m.sim import dynamics as D
from st3m.sim import ptable as PT
from st3m.sim.params import VehicleParams
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions, build_ptable

__all__ = ["PredictorConfig", "SmithPredictor", "horizon_us"]


@dataclass(frozen=True)
class PredictorConfig:
    """dt_s: control (telemetry) period, s; max_horizon_s: the longest prediction, s;
    warmup_s: history the actuators are rebuilt from, s; n_sub: physics substeps per period;
    hysteresis_s: how far the measured horizon must move before the one in use follows, s."""

    dt_s: float = 0.01
    max_horizon_s: float = 0.3
    warmup_s: float = 0.15
    n_sub: int = 2
    hysteresis_s: float = 0.015

    def __post_init__(self) -> None:
        for name in ("dt_s", "max_horizon_s", "warmup_s", "hysteresis_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"predictor {name} must be a finite number >= 0 s, got {v!r}")
        if self.dt_s <= 0 or self.n_sub < 1:
            raise St3mError("predictor dt_s must be > 0 and n_sub >= 1")


def horizon_us(rtt_us: int | None, dt_us: int, max_us: int) -> int:
    """The prediction horizon for a measured round trip: the round trip in whole periods, 0..max."""
    if rtt_us is None or rtt_us <= 0:
        return 0
    steps = int(round(rtt_us / dt_us))
    return min(steps * dt_us, max_us // dt_us * dt_us)


class SmithPredictor:
    """Predicts the vehicle's state forward by the link's delay (see the module docstring)."""

    def __init__(self, vehicle: VehicleParams, config: PredictorConfig | None = None) -> None:
        self.cfg = config or PredictorConfig()
        self.ptable = build_ptable(vehicle, SimOptions())
        self._dt_us = int(round(self.cfg.dt_s * 1e6))
        self._t: list[int] = []  # TELEMETRY instants (vehicle us, unwrapped) the commands answered
        self._cmd: list[np.ndarray] = []
        self._last_raw: int | None = None
        self._offset = 0
        self.horizon_us = 0
        self._set = False  # the first measured round trip sets the horizon at once
        self._x = np.zeros((1, D.STATE_DIM))
        self._u = np.zeros((1, D.CMD_DIM))

    def reset(self) -> None:
        """Forget the commands (a new flight)."""
        self._t.clear()
        self._cmd.clear()
        self._last_raw = None
        self._offset = 0

    def _unwrap(self, t_us: int) -> int:
        t = t_us & 0xFFFFFFFF
        if self._last_raw is not None and t < self._last_raw and self._last_raw - t > (1 << 31):
            self._offset += 1 << 32
        self._last_raw = t
        return t + self._offset

    def set_rtt(self, rtt_us: int | None) -> int:
        """Follow the measured round trip (with hysteresis); returns the horizon in use, us."""
        h = horizon_us(rtt_us, self._dt_us, int(self.cfg.max_horizon_s * 1e6))
        if not self._set or abs(h - self.horizon_us) >= self.cfg.hysteresis_s * 1e6:
            self.horizon_us = h
            self._set = rtt_us is not None
        return self.horizon_us

    def sent(self, answers_t_us: int, command: np.ndarray) -> None:
        """A COMMAND (5,) was sent in answer to the TELEMETRY of vehicle time ``answers_t_us``."""
        t = self._unwrap(answers_t_us)
        if self._t and t < self._t[-1]:
            return  # out of order: ignored
        self._t.append(t)
        self._cmd.append(np.asarray(command, dtype=np.float64).reshape(D.CMD_DIM))
        keep = self.cfg.warmup_s + self.cfg.max_horizon_s + 2 * self.cfg.dt_s
        while self._t and self._t[0] < t - keep * 1e6:
            self._t.pop(0)
            self._cmd.pop(0)

    def _acting(self, tau: int) -> np.ndarray | None:
        """The command acting at (unwrapped) vehicle time ``tau``: the newest that answered before
        ``tau - horizon`` (half a period of tolerance)."""
        i = bisect.bisect_right(self._t, tau - self.horizon_us + self._dt_us // 2) - 1
        return self._cmd[i] if i >= 0 else None

    def predict(self, state: FlightState, t_us: int) -> FlightState:
        """The state (arrays (1, ...)) ``horizon_us`` after the estimate ``state`` at vehicle ``t_us``."""
        h = self.horizon_us
        if h <= 0 or not self._t:
            return state
        T = self._unwrap(t_us)
        dt = self.cfg.dt_s
        x = self._x
        x[0, 0:3] = state.pos[0]
        x[0, 3:6] = state.vel_body[0]
        x[0, 6:10] = state.quat[0]
        x[0, 10:13] = state.omega[0]
        n_warm = int(round(self.cfg.warmup_s / dt))
        first = self._acting(T - n_warm * self._dt_us)
        if first is None:
            first = self._cmd[0]
        x[0, 13:16] = first[0:3] * self.ptable[0, PT.C_OMEGA_MAX]  # steady rotor speeds of the oldest command
        x[0, 16:18] = first[3:5]
        rigid = x[0, 0:13].copy()
        u = self._u
        for k in range(n_warm, 0, -1):  # actuators only: the rigid body is put back afterwards
            c = self._acting(T - k * self._dt_us)
            u[0] = first if c is None else c
            D.step_inplace(x, u, self.ptable, dt, self.cfg.n_sub)
            x[0, 0:13] = rigid
        for j in range(h // self._dt_us):
            c = self._acting(T + j * self._dt_us)
            u[0] = first if c is None else c
            D.step_inplace(x, u, self.ptable, dt, self.cfg.n_sub)
        if not np.isfinite(x).all():
            return state
        return FlightState.from_state(x.copy())
