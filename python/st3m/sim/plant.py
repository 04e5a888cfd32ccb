"""The plant: N simulated vehicles and what the world does to them.

One class for the training task (:class:`st3m.envs.task.HoverTask`), the
evaluation flights (:class:`st3m.flight.world.World`) and the sim-device, so the
policy is trained, judged and flown on the same world:

* the physics: :func:`st3m.sim.dynamics.step_inplace` at 100 Hz control /
  400 Hz physics with the realistic :class:`~st3m.sim.ptable.SimOptions`;
* with ``randomize`` (one switch), per vehicle and per :meth:`redraw`: the
  physical parameters of :mod:`st3m.sim.randomization`, a command latency of
  0-30 ms (a ring of past commands), a steady wind plus an Ornstein-Uhlenbeck
  gust, and the noise and biases of the state estimate the controller sees.

Commands are in actuator units (throttle fractions, tilt radians); a
non-finite command never reaches the physics (it is replaced by zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.sim import dynamics as D
from st3m.sim.frames import quat_mul, quat_normalize
from st3m.sim.params import VehicleParams
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.randomization import Randomization, apply_physics_randomization

__all__ = ["Plant", "FlightState"]


@dataclass(frozen=True)
class FlightState:
    """What a controller sees, true or estimated; arrays (N, ...)."""

    pos: np.ndarray  # (N, 3) m NED
    vel_body: np.ndarray  # (N, 3) m/s, body FRD
    quat: np.ndarray  # (N, 4) (w, x, y, z), body -> NED
    omega: np.ndarray  # (N, 3) rad/s, body rates

    @classmethod
    def from_state(cls, x: np.ndarray) -> FlightState:
        """From simulator states (N, 18) (see :mod:`st3m.sim.dynamics`)."""
        return cls(x[:, 0:3], x[:, 3:6], x[:, 6:10], x[:, 10:13])


class Plant:
    def __init__(
        self,
        vehicle: VehicleParams,
        n: int,
        options: SimOptions | None = None,
        randomize: bool = False,
        randomization: Randomization | None = None,
        rng: np.random.Generator | None = None,
        dt: float = 0.01,
        n_sub: int = 4,
    ) -> None:
        self.vehicle = vehicle
        self.n = int(n)
        self.options = options or SimOptions()
        self.rnd = randomization or Randomization()
        self.randomize = randomize
        self.rng = rng if rng is not None else np.random.default_rng()
        self.dt = dt
        self.n_sub = n_sub
        n = self.n
        self.base_ptable = build_ptable(vehicle, self.options, n)
        self.ptable = self.base_ptable.copy()
        self.state = D.hover_state(n)
        self.sf = np.zeros((n, 3))
        self.latency = np.zeros(n, dtype=np.int64)
        self.cmd_buf = np.zeros((n, self.rnd.max_latency_steps + 1, 5))
        self.wind = np.zeros((n, 3))
        self.wind_mean = np.zeros((n, 3))
        self.rate_bias = np.zeros((n, 3))
        self.vel_bias = np.zeros((n, 3))
        self._all = np.arange(n)

    def redraw(self, idx: np.ndarray | None = None) -> None:
        """New randomisation draws for vehicles ``idx`` (all when None); nominal when not randomising."""
        idx = self._all if idx is None else np.asarray(idx)
        m = len(idx)
        if m == 0:
            return
        if not self.randomize:
            self.ptable[idx] = self.base_ptable[idx]
            for a in (self.latency, self.wind, self.wind_mean, self.rate_bias, self.vel_bias):
                a[idx] = 0
            return
        r, rng = self.rnd, self.rng
        apply_physics_randomization(self.ptable, self.base_ptable, idx, r, rng)
        self.latency[idx] = rng.integers(0, r.max_latency_steps + 1, m)
        ang = rng.uniform(-np.pi, np.pi, m)
        spd = r.wind_max_m_s * np.sqrt(rng.uniform(0, 1, m))
        self.wind_mean[idx] = np.stack([spd * np.cos(ang), spd * np.sin(ang), np.zeros(m)], 1)
        self.wind[idx] = self.wind_mean[idx] + rng.normal(size=(m, 3)) * r.gust_sigma_m_s
        self.rate_bias[idx] = rng.normal(size=(m, 3)) * r.rate_bias_rad_s
        self.vel_bias[idx] = rng.normal(size=(m, 3)) * r.velocity_bias_m_s

    def hold_command(self, idx: np.ndarray, command: np.ndarray) -> None:
        """Fill the latency ring of vehicles ``idx`` with ``command``, (5,) or (len(idx), 5)."""
        c = np.asarray(command, dtype=np.float64)
        self.cmd_buf[idx] = c[:, None, :] if c.ndim == 2 else c

    def step(self, command: np.ndarray) -> None:
        """Advance all vehicles one control step under (N, 5) ``command`` (delayed by each latency)."""
        self.cmd_buf[:, 1:] = self.cmd_buf[:, :-1]
        self.cmd_buf[:, 0] = command
        applied = self.cmd_buf[self._all, self.latency]
        if not np.isfinite(applied).all():
            applied = np.where(np.isfinite(applied), applied, 0.0)
        if self.randomize:
            r = self.rnd
            a_g = np.exp(-self.dt / r.gust_tau_s)
            noise = self.rng.normal(size=(self.n, 3)) * r.gust_sigma_m_s * np.sqrt(1 - a_g * a_g)
            self.wind = self.wind_mean + a_g * (self.wind - self.wind_mean) + noise
        D.step_inplace(self.state, applied, self.ptable, self.dt, self.n_sub, self.wind, self.sf)

    def estimate(self, idx: np.ndarray | None = None) -> FlightState:
        """The state estimate a controller sees, of vehicles ``idx`` (all when None): the truth, or
        with noise and biases when randomising."""
        x = self.state if idx is None else self.state[idx]
        if not self.randomize:
            return FlightState.from_state(x.copy())
        r, rng, n = self.rnd, self.rng, x.shape[0]
        vb, rb = (self.vel_bias, self.rate_bias) if idx is None else (self.vel_bias[idx], self.rate_bias[idx])
        dq = np.concatenate([np.ones((n, 1)), 0.5 * rng.normal(size=(n, 3)) * r.attitude_noise_rad], 1)
        return FlightState(
            pos=x[:, 0:3] + rng.normal(size=(n, 3)) * r.position_noise_m,
            vel_body=x[:, 3:6] + vb + rng.normal(size=(n, 3)) * r.velocity_noise_m_s,
            quat=quat_mul(x[:, 6:10], quat_normalize(dq)),
            omega=x[:, 10:13] + rb + rng.normal(size=(n, 3)) * r.rate_noise_rad_s,
        )
