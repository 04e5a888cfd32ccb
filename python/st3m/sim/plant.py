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

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.sim import dynamics as D
from st3m.sim.params import VehicleParams
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.randomization import PHYSICS_COLUMNS, PHYSICS_FRACTIONS, Randomization

__all__ = ["Plant", "FlightState", "push_command", "advance_gust", "estimate_row"]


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


# The plant's per-vehicle rules, compiled. :class:`Plant` runs them over all vehicles; the training
# task's compiled step (:mod:`st3m.envs.task`) calls the same functions, so both see one world.


@nb.njit(inline="always", cache=True, error_model="numpy")
def push_command(cmd_buf, latency, command, applied, i):
    """Push ``command[i]`` into vehicle ``i``'s latency ring ``cmd_buf[i]`` (newest first) and write
    the command it now applies (``latency[i]`` steps old; a non-finite element is 0) into
    ``applied[i]``."""
    for k in range(cmd_buf.shape[1] - 1, 0, -1):
        for j in range(5):
            cmd_buf[i, k, j] = cmd_buf[i, k - 1, j]
    for j in range(5):
        cmd_buf[i, 0, j] = command[i, j]
    lat = latency[i]
    for j in range(5):
        c = cmd_buf[i, lat, j]
        applied[i, j] = c if math.isfinite(c) else 0.0


@nb.njit(inline="always", cache=True, error_model="numpy")
def advance_gust(wind, wind_mean, z, a_g, sigma, root, i):
    """One Ornstein-Uhlenbeck step of vehicle ``i``'s wind: ``a_g`` = exp(-dt / tau), ``z[i]`` three
    standard normal draws, ``sigma`` the gust's standard deviation (m/s), ``root`` = sqrt(1 - a_g^2)."""
    for j in range(3):
        wind[i, j] = wind_mean[i, j] + a_g * (wind[i, j] - wind_mean[i, j]) + z[i, j] * sigma * root


@nb.njit(inline="always", cache=True, error_model="numpy")
def estimate_row(X, i, vel_bias, rate_bias, z, k, sig):
    """The noisy state estimate of vehicle ``i`` (row ``X[i]``): position, body velocity, attitude
    quaternion and body rates as tuples. ``z[:, k]``: four (att, pos, vel, rate) triples of standard
    normal draws; ``sig``: (attitude rad, position m, velocity m/s, rate rad/s) noise levels;
    ``vel_bias[i]``, ``rate_bias[i]``: its turn-on biases. The attitude error is a small rotation
    (1, 0.5 n) normalised, applied on the body side."""
    d1 = 0.5 * z[0, k, 0] * sig[0]
    d2 = 0.5 * z[0, k, 1] * sig[0]
    d3 = 0.5 * z[0, k, 2] * sig[0]
    nq = math.sqrt(1.0 + d1 * d1 + d2 * d2 + d3 * d3)
    bw, bx, by, bz = 1.0 / nq, d1 / nq, d2 / nq, d3 / nq
    aw, ax, ay, az = X[i, 6], X[i, 7], X[i, 8], X[i, 9]
    quat = (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )
    pos = (X[i, 0] + z[1, k, 0] * sig[1], X[i, 1] + z[1, k, 1] * sig[1], X[i, 2] + z[1, k, 2] * sig[1])
    vel = (
        X[i, 3] + vel_bias[i, 0] + z[2, k, 0] * sig[2],
        X[i, 4] + vel_bias[i, 1] + z[2, k, 1] * sig[2],
        X[i, 5] + vel_bias[i, 2] + z[2, k, 2] * sig[2],
    )
    omega = (
        X[i, 10] + rate_bias[i, 0] + z[3, k, 0] * sig[3],
        X[i, 11] + rate_bias[i, 1] + z[3, k, 1] * sig[3],
        X[i, 12] + rate_bias[i, 2] + z[3, k, 2] * sig[3],
    )
    return pos, vel, quat, omega


@nb.njit(cache=True, error_model="numpy")
def _advance(cmd_buf, latency, command, applied, gust, wind, wind_mean, z, a_g, sigma, root):
    for i in range(command.shape[0]):
        push_command(cmd_buf, latency, command, applied, i)
        if gust:
            advance_gust(wind, wind_mean, z, a_g, sigma, root, i)


@nb.njit(cache=True, error_model="numpy")
def _estimate(X, idx, vel_bias, rate_bias, z, sig, pos, vel, quat, omega):
    for k in range(idx.shape[0]):
        p, v, q, w = estimate_row(X, idx[k], vel_bias, rate_bias, z, k, sig)
        for j in range(3):
            pos[k, j] = p[j]
            vel[k, j] = v[j]
            omega[k, j] = w[j]
        for j in range(4):
            quat[k, j] = q[j]


@nb.njit(cache=True, error_model="numpy")
def _redraw_rows(idx, u, lat, u2, z, fractions, levels, ptable, base, latency, wind_mean, wind, rate_bias,
                 vel_bias):  # fmt: skip
    """New randomisation draws for vehicles ``idx``: each parameter of :data:`PHYSICS_COLUMNS` times
    1 + U(-f, f) (``u``: one block of len(idx) uniform draws per parameter, in that order), the latency
    ``lat`` (steps), a steady wind uniform in the disc of radius ``levels[0]`` (``u2``: angle block,
    then radius block), the gust's start ``levels[1] z[0]`` on top, the rate and velocity biases
    ``levels[2] z[1]``, ``levels[3] z[2]``."""
    m = idx.shape[0]
    for k in range(m):
        i = idx[k]
        for c in range(ptable.shape[1]):
            ptable[i, c] = base[i, c]
        for b in range(len(PHYSICS_COLUMNS)):
            f = fractions[b]
            ptable[i, PHYSICS_COLUMNS[b]] *= 1.0 + (-f + (f - -f) * u[b * m + k])
        latency[i] = lat[k]
        ang = -np.pi + (np.pi - -np.pi) * u2[k]
        spd = levels[0] * math.sqrt(u2[m + k])
        wind_mean[i, 0] = spd * math.cos(ang)
        wind_mean[i, 1] = spd * math.sin(ang)
        wind_mean[i, 2] = 0.0
        for j in range(3):
            wind[i, j] = wind_mean[i, j] + z[0, k, j] * levels[1]
            rate_bias[i, j] = z[1, k, j] * levels[2]
            vel_bias[i, j] = z[2, k, j] * levels[3]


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
        self._applied = np.zeros((n, 5))  # the commands the physics applies this step
        self._no_draw = np.zeros((n, 3))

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
        # the draws of the recipe in _redraw_rows, in its order (consecutive uniform draws are one call:
        # uniform(a, b) is a + (b - a) u of the same stream)
        u = rng.random(len(PHYSICS_FRACTIONS) * m)
        lat = rng.integers(0, r.max_latency_steps + 1, m)
        u2 = rng.random(2 * m)
        z = rng.standard_normal((3, m, 3))
        fr = np.array([getattr(r, name) for name in PHYSICS_FRACTIONS], dtype=np.float64)
        levels = np.array([r.wind_max_m_s, r.gust_sigma_m_s, r.rate_bias_rad_s, r.velocity_bias_m_s])
        _redraw_rows(np.asarray(idx, dtype=np.int64), u, lat, u2, z, fr, levels, self.ptable,
                     self.base_ptable, self.latency, self.wind_mean, self.wind, self.rate_bias,
                     self.vel_bias)  # fmt: skip

    def hold_command(self, idx: np.ndarray, command: np.ndarray) -> None:
        """Fill the latency ring of vehicles ``idx`` with ``command``, (5,) or (len(idx), 5)."""
        c = np.asarray(command, dtype=np.float64)
        self.cmd_buf[idx] = c[:, None, :] if c.ndim == 2 else c

    def step(self, command: np.ndarray) -> None:
        """Advance all vehicles one control step under (N, 5) ``command`` (delayed by each latency)."""
        c = np.asarray(command, dtype=np.float64)
        if c.shape != (self.n, 5):
            c = np.broadcast_to(c, (self.n, 5))
        c = np.ascontiguousarray(c)
        if self.randomize:
            r = self.rnd
            a_g = np.exp(-self.dt / r.gust_tau_s)
            z = self.rng.standard_normal((self.n, 3))
            _advance(self.cmd_buf, self.latency, c, self._applied, True, self.wind, self.wind_mean, z,
                     float(a_g), r.gust_sigma_m_s, float(np.sqrt(1 - a_g * a_g)))  # fmt: skip
        else:
            _advance(self.cmd_buf, self.latency, c, self._applied, False, self.wind, self.wind_mean,
                     self._no_draw, 0.0, 0.0, 0.0)  # fmt: skip
        D.step_inplace(self.state, self._applied, self.ptable, self.dt, self.n_sub, self.wind, self.sf)

    @property
    def noise_levels(self) -> tuple[float, float, float, float]:
        """(attitude rad, position m, velocity m/s, rate rad/s): the estimate's noise, 1 sigma."""
        r = self.rnd
        return (
            float(r.attitude_noise_rad),
            float(r.position_noise_m),
            float(r.velocity_noise_m_s),
            float(r.rate_noise_rad_s),
        )

    def estimate(self, idx: np.ndarray | None = None) -> FlightState:
        """The state estimate a controller sees, of vehicles ``idx`` (all when None): the truth, or
        with noise and biases when randomising."""
        if not self.randomize:
            x = self.state if idx is None else self.state[idx]
            return FlightState.from_state(x.copy())
        idx = self._all if idx is None else np.asarray(idx, dtype=np.int64)
        m = len(idx)
        z = self.rng.standard_normal((4, m, 3))  # attitude, position, velocity, rate
        pos, vel, omega, quat = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 4))
        _estimate(self.state, idx, self.vel_bias, self.rate_bias, z, self.noise_levels, pos, vel, quat, omega)
        return FlightState(pos=pos, vel_body=vel, quat=quat, omega=omega)
