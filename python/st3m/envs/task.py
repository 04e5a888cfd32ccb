"""HRM (Algorithm 1) over N vehicles at once: the one implementation behind both envs.

:class:`HoverTask` holds arrays of shape ``(N, ...)`` and steps all vehicles
in one call of the batched dynamics. :class:`st3m.envs.vec.HoverVecEnv` (a
stable-baselines3 ``VecEnv``) and :class:`st3m.envs.hover.HoverEnv` (a
gymnasium ``Env``, N = 1) are thin adapters over it.

Episode: the vehicle starts within ``start_pos_m`` (2 m) and ``start_tilt_rad``
(20 deg) of a hover target 10 m up, with actuators at the hover trim. The
target starts fixed; each time the vehicle completes a *cycle* of
``cycle_steps`` (4 s; Algorithm 1's inner loop) the target moves by
``Rand(-k, k)`` on each axis (a random walk; in ``hover_fraction`` of the
episodes the target stays fixed whatever k, so the final policy keeps the
precision of the k = 0 stage; and once k = K, in ``cruise_fraction`` of them
the hover point moves north at a steady speed of 4-16 m/s, as BalancePath's
target does in cruise - "cruise as a special case of hover"; the paper
writes ``Rand(0, k) 1_{3x1}``, which read literally would only move along
the diagonal). Terminated on a crash (below 0.3 m, inverted, or
further than ``max_distance_m`` from the target); truncated after
``max_steps`` (the paper's T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.envs.observation import OBS_DIM, write_observation
from st3m.envs.reward import CRASH_PENALTY, REACH_RADIUS, step_reward
from st3m.errors import St3mError
from st3m.sim.actions import ActionMap
from st3m.sim.frames import quat_from_euler1, rotmat9
from st3m.sim.params import VehicleParams
from st3m.sim.plant import Plant, estimate_row
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization
from st3m.sim.trim import hover_trim

__all__ = ["HoverTask", "TaskConfig"]


@dataclass(frozen=True)
class TaskConfig:
    dt: float = 0.01  # s, control period (100 Hz)
    n_sub: int = 4  # physics substeps per control step (400 Hz)
    max_steps: int = 1000  # T, steps per episode (10 s)
    k: float = 0.0  # m, target random-walk range (curriculum variable)
    start_pos_m: float = 2.0
    start_tilt_rad: float = np.radians(20.0)
    start_speed_m_s: float = 1.0
    start_rate_rad_s: float = 0.5
    start_altitude_m: float = 10.0
    min_target_alt_m: float = 3.0
    max_target_alt_m: float = 40.0
    cycle_steps: int = 400  # 4 s per HRM cycle, then the target moves
    hover_fraction: float = 0.25  # share of episodes whose target stays fixed at any k (hover precision)
    # Once k = K (``HoverTask.cruise_enabled``): a share of the episodes chase a hover point that
    # moves north at a steady speed, like BalancePath's moving target during cruise.
    cruise_fraction: float = 0.4
    cruise_speed_m_s: tuple[float, float] = (4.0, 16.0)  # drawn uniformly per episode
    cruise_accel_m_s2: float = 2.0  # the moving target's acceleration up to its speed
    cruise_start_s: float = 1.0  # the target waits this long before it sets off
    cruise_max_steps: int | None = None  # steps per cruise episode (None: max_steps)
    # a share of the cruise episodes start at the cruise speed (vehicle and target moving north)
    cruise_flying_fraction: float = 0.0
    crash_altitude_m: float = 0.3
    max_distance_m: float = 25.0
    heading_weight: float = 0.1  # see reward.py
    randomize: bool = False


# The compiled task step inlines the one copy of each rule from its own module (the observation's
# write_observation, the reward's step_reward, the plant's estimate_row, frames' rotmat9). numba's cache
# checks only this file's time stamp: after editing one of those, touch this file (or clear __pycache__).


@nb.njit(cache=True, error_model="numpy")
def _map_actions(raw, scale, offset, a, cmd):
    """Clip the (N, 5) actions ``raw`` to [-1, 1] into ``a`` and map them to commands ``cmd`` (the
    action map's ``offset + scale a``); returns the first vehicle with a non-finite action (nothing
    written then), or -1."""
    n = raw.shape[0]
    for i in range(n):
        for j in range(5):
            if not math.isfinite(raw[i, j]):
                return i
    for i in range(n):
        for j in range(5):
            x = min(max(raw[i, j], -1.0), 1.0)
            a[i, j] = x
            cmd[i, j] = offset[j] + scale[j] * x
    return -1


@nb.njit(inline="always", cache=True, error_model="numpy")
def _observe_row(obs, i, k, X, target, prev, noisy, vel_bias, rate_bias, z, sig):
    """Observation of vehicle ``i`` into ``obs[i]``: from the truth, or (``noisy``) from the plant's
    estimate with the draws ``z[:, k]``."""
    if noisy:
        pos, v, q, w = estimate_row(X, i, vel_bias, rate_bias, z, k, sig)
        R = rotmat9(q[0], q[1], q[2], q[3])
    else:
        pos = (X[i, 0], X[i, 1], X[i, 2])
        v = (X[i, 3], X[i, 4], X[i, 5])
        w = (X[i, 10], X[i, 11], X[i, 12])
        R = rotmat9(X[i, 6], X[i, 7], X[i, 8], X[i, 9])
    dp = (target[i, 0] - pos[0], target[i, 1] - pos[1], target[i, 2] - pos[2])
    write_observation(obs, i, R, v, w, dp, prev, i)


@nb.njit(cache=True, error_model="numpy")
def _observe_rows(obs, idx, X, target, prev, noisy, vel_bias, rate_bias, z, sig):
    for k in range(idx.shape[0]):
        _observe_row(obs, idx[k], k, X, target, prev, noisy, vel_bias, rate_bias, z, sig)


@nb.njit(cache=True, error_model="numpy")
def _after_physics(X, target, steps, cycle, cycles_done, limit, fixed, cruising, flying, target_speed,
                   cruise_speed, move, k_walk, p, prev, noisy, vel_bias, rate_bias, z, sig, obs,
                   dist, rew, crashed, truncated):  # fmt: skip
    """Everything of :meth:`HoverTask.step` after the physics, per vehicle in one pass: the reward
    (:func:`st3m.envs.reward.step_reward` plus the heading term and the crash penalty), termination,
    the HRM cycle, the moving targets (cruise, and the random walk with the draws ``move``, one row
    per walking vehicle in order) and the observation. ``p``: (dt s, crash altitude m, max distance
    m, heading weight, cycle steps, cruise start s, cruise acceleration m/s^2, min and max target
    altitude m)."""
    dt, crash_alt, max_dist, heading_w, cycle_steps = p[0], p[1], p[2], p[3], p[4]
    cruise_start, cruise_accel, min_alt, max_alt = p[5], p[6], p[7], p[8]
    n = X.shape[0]
    any_cruise = False
    for i in range(n):
        any_cruise = any_cruise or cruising[i]
    m = 0
    for i in range(n):
        R = rotmat9(X[i, 6], X[i, 7], X[i, 8], X[i, 9])
        dx, dy, dz = target[i, 0] - X[i, 0], target[i, 1] - X[i, 1], target[i, 2] - X[i, 2]
        up = R[8]
        r = step_reward(up, X[i, 3], X[i, 4], X[i, 5], X[i, 10], X[i, 11], X[i, 12], dx, dy, dz)
        d = math.sqrt(dx**2 + dy**2 + dz**2)
        dist[i] = d
        hx, hy = R[0], R[3]
        hn = math.sqrt(hx * hx + hy * hy)
        heading_err = 1.0 - hx / hn if hn > 1e-9 else 2.0
        if d <= REACH_RADIUS:
            r -= heading_w * heading_err
        bad = False
        for j in range(X.shape[1]):
            if not math.isfinite(X[i, j]):
                bad = True
        c = bad or (-X[i, 2] < crash_alt) or (up < 0.0) or (d > max_dist)
        crashed[i] = c
        rew[i] = r + CRASH_PENALTY if c else r
        truncated[i] = (steps[i] >= limit[i]) and not c
        cycle[i] += 1
        done_cycle = cycle[i] >= cycle_steps
        if done_cycle:
            cycle[i] = 0
        # moving hover points: accelerate to their speed, then hold it
        if any_cruise:
            if cruising[i] and (flying[i] or steps[i] * dt > cruise_start):
                target_speed[i] = min(target_speed[i] + cruise_accel * dt, cruise_speed[i])
            else:
                target_speed[i] = 0.0
            target[i, 0] += target_speed[i] * dt
        if k_walk and done_cycle and not fixed[i] and not cruising[i]:
            for j in range(3):
                target[i, j] += move[m, j]
            target[i, 2] = min(max(target[i, 2], -max_alt), -min_alt)
            m += 1
        if done_cycle:
            cycles_done[i] += 1
        _observe_row(obs, i, i, X, target, prev, noisy, vel_bias, rate_bias, z, sig)


@nb.njit(cache=True, error_model="numpy")
def _start_rows(idx, off, u, u2, p, cruise_enabled, trim, trim_action, X, sf, cmd_buf, target, prev, steps,
                cycle, cycles_done, fixed, cruising, cruise_speed, target_speed, limit, flying):  # fmt: skip
    """The start of an episode for vehicles ``idx`` (the plant's draws are :meth:`Plant.redraw`'s).

    The vehicle starts within ``start_pos_m`` of a target ``start_altitude_m`` up (a uniform point
    in the ball: a normal direction ``off[k]``, radius ``start_pos_m u^(1/3)``), tilted by up to
    ``start_tilt_rad`` (sqrt-uniform angle about a uniform axis) with a small yaw (+-0.2 rad), moving
    and turning uniformly within ``start_speed_m_s`` and ``start_rate_rad_s`` per axis over sqrt(3),
    actuators at the trim. ``u``: 10 uniform draws per vehicle (blocks of len(idx): radius, tilt, axis,
    yaw; then speed and rate, 3 per vehicle each), ``u2``: the episode's kind (fixed target, cruising,
    cruise speed and, when ``cruise_flying_fraction`` > 0, a flying start). ``p``: (start altitude,
    start pos, start tilt, start speed, start rate, hover fraction, cruise fraction, cruise speed low
    and high, flying fraction, max steps, cruise max steps); ``trim``: (omega x3, mu x2, command x5).
    """
    m = idx.shape[0]
    alt, r_pos, tilt_max, v_max, w_max, hover_f, cruise_f, c_lo, c_hi, fly_f, max_steps, cruise_steps = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])  # fmt: skip
    root3 = math.sqrt(3.0)
    for k in range(m):
        i = idx[k]
        target[i, 0] = 0.0
        target[i, 1] = 0.0
        target[i, 2] = -alt
        o0, o1, o2 = off[k, 0], off[k, 1], off[k, 2]
        s = (r_pos * u[k] ** (1 / 3)) / math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
        X[i, 0] = target[i, 0] + o0 * s
        X[i, 1] = target[i, 1] + o1 * s
        X[i, 2] = target[i, 2] + o2 * s
        tilt = tilt_max * math.sqrt(u[m + k])
        ax = -math.pi + 2 * math.pi * u[2 * m + k]
        yaw = -0.2 + 0.4 * u[3 * m + k]
        q = quat_from_euler1(tilt * math.cos(ax), tilt * math.sin(ax), yaw)
        for j in range(4):
            X[i, 6 + j] = q[j]
        for j in range(3):
            X[i, 3 + j] = (-1.0 + 2.0 * u[4 * m + 3 * k + j]) * v_max / root3
            X[i, 10 + j] = (-1.0 + 2.0 * u[7 * m + 3 * k + j]) * w_max / root3
            X[i, 13 + j] = trim[j]
            sf[i, j] = 0.0
        X[i, 16] = trim[3]
        X[i, 17] = trim[4]
        for L in range(cmd_buf.shape[1]):
            for j in range(5):
                cmd_buf[i, L, j] = trim[5 + j]
        for j in range(5):
            prev[i, j] = trim_action[j]
        steps[i] = 0
        cycle[i] = 0
        cycles_done[i] = 0
        fixed[i] = u2[k] < hover_f
        cruising[i] = cruise_enabled and (u2[m + k] < cruise_f) and not fixed[i]
        cruise_speed[i] = c_lo + (c_hi - c_lo) * u2[2 * m + k]
        target_speed[i] = 0.0
        limit[i] = cruise_steps if cruising[i] else max_steps
        if fly_f > 0:
            flying[i] = cruising[i] and (u2[3 * m + k] < fly_f)
            if flying[i]:  # already moving north at the cruise speed (body-frame velocity)
                target_speed[i] = cruise_speed[i]
                R = rotmat9(X[i, 6], X[i, 7], X[i, 8], X[i, 9])
                for j in range(3):
                    X[i, 3 + j] += cruise_speed[i] * R[j]


class HoverTask:
    """N vehicles doing HRM. All public arrays have a leading axis N."""

    def __init__(
        self,
        vehicle: VehicleParams,
        n: int,
        config: TaskConfig | None = None,
        options: SimOptions | None = None,
        randomization: Randomization | None = None,
        seed: int | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.n = int(n)
        self.cfg = config or TaskConfig()
        self.options = options or SimOptions()
        self.rnd = randomization or Randomization()
        self.k = float(self.cfg.k)
        self.amap = ActionMap.from_vehicle(vehicle)
        self.trim = hover_trim(vehicle, self.options)
        self.trim_action = self.amap.to_action(self.trim.command)
        n, c = self.n, self.cfg
        rng = np.random.default_rng(seed)
        self.plant = Plant(vehicle, n, self.options, c.randomize, self.rnd, rng, c.dt, c.n_sub)
        self.target = np.zeros((n, 3))
        self.prev_action = np.zeros((n, 5))
        self.steps = np.zeros(n, dtype=np.int64)
        self.cycle = np.zeros(n, dtype=np.int64)
        self.cycles_done = np.zeros(n, dtype=np.int64)
        self.fixed_target = np.zeros(n, dtype=bool)
        self.cruise_enabled = False
        self.cruising = np.zeros(n, dtype=bool)
        self.cruise_speed = np.zeros(n)
        self.flying = np.zeros(n, dtype=bool)
        self.limit = np.full(n, self.cfg.max_steps, dtype=np.int64)  # steps before truncation
        self.target_speed = np.zeros(n)
        self.obs = np.zeros((n, OBS_DIM), dtype=np.float32)
        self._all = np.arange(n)
        self._cmd = np.zeros((n, 5))  # this step's commands
        self._no_move = np.zeros((0, 3))
        self._no_noise = np.zeros((4, 0, 3))
        c = self.cfg
        cruise_steps = c.max_steps if c.cruise_max_steps is None else c.cruise_max_steps
        self._start = np.array(
            [
                c.start_altitude_m,
                c.start_pos_m,
                c.start_tilt_rad,
                c.start_speed_m_s,
                c.start_rate_rad_s,
                c.hover_fraction,
                c.cruise_fraction,
                *c.cruise_speed_m_s,
                c.cruise_flying_fraction,
                c.max_steps,
                cruise_steps,
            ],
            dtype=np.float64,
        )
        t = self.trim
        self._trim = np.array([*t.omega, *t.mu, *np.asarray(t.command, dtype=np.float64)])
        self._params = np.array(
            [
                c.dt,
                c.crash_altitude_m,
                c.max_distance_m,
                c.heading_weight,
                c.cycle_steps,
                c.cruise_start_s,
                c.cruise_accel_m_s2,
                c.min_target_alt_m,
                c.max_target_alt_m,
            ]
        )

    # The plant's arrays, for callers that inspect the vehicles.
    @property
    def rng(self) -> np.random.Generator:
        return self.plant.rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        self.plant.rng = value

    @property
    def randomize(self) -> bool:
        return self.plant.randomize

    @property
    def state(self) -> np.ndarray:
        return self.plant.state

    @property
    def ptable(self) -> np.ndarray:
        return self.plant.ptable

    @property
    def sf(self) -> np.ndarray:
        return self.plant.sf

    # ------------------------------------------------------------------ reset
    def reset(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Reset vehicles ``idx`` (all when None); returns the observations of all."""
        idx = self._all if idx is None else np.asarray(idx, dtype=np.int64)
        m = len(idx)
        if m:
            rng, cfg = self.rng, self.cfg
            # the draws in the order of the start's recipe (see _start_rows); consecutive uniform draws
            # are one call (uniform(a, b) is a + (b - a) u of the same stream)
            off = rng.standard_normal((m, 3))
            u = rng.random(10 * m)
            self.plant.redraw(idx)
            u2 = rng.random((4 if cfg.cruise_flying_fraction > 0 else 3) * m)
            z = rng.standard_normal((4, m, 3)) if self.randomize else self._no_noise
            p = self.plant
            _start_rows(idx, off, u, u2, self._start, self.cruise_enabled, self._trim, self.trim_action,
                        p.state, p.sf, p.cmd_buf, self.target, self.prev_action, self.steps, self.cycle,
                        self.cycles_done, self.fixed_target, self.cruising, self.cruise_speed,
                        self.target_speed, self.limit, self.flying)  # fmt: skip
            _observe_rows(
                self.obs,
                idx,
                p.state,
                self.target,
                self.prev_action,
                self.randomize,
                p.vel_bias,
                p.rate_bias,
                z,
                p.noise_levels,
            )  # fmt: skip (the others keep the step's observation)
        return self.obs

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray):
        """Apply (N, 5) actions; returns obs, reward, terminated, truncated, info arrays.

        Finished vehicles are *not* reset here (the adapters decide); their
        final observation is in the returned ``obs``. A non-finite action (a
        diverged policy) raises :class:`St3mError` before anything changes.
        """
        raw = np.ascontiguousarray(np.asarray(action, dtype=np.float64).reshape(self.n, 5))
        a = np.empty((self.n, 5))
        if _map_actions(raw, self.amap.scale, self.amap.offset, a, self._cmd) >= 0:
            bad = np.flatnonzero(~np.isfinite(raw).all(axis=1))
            raise St3mError(
                f"non-finite action for vehicle(s) {bad[:8].tolist()} (first: {raw[bad[0]].tolist()}); "
                "actions must be finite numbers in [-1, 1]: the policy has diverged (NaN weights or "
                "observations), so restart training from a sound checkpoint or lower the learning rate"
            )
        p, c, n = self.plant, self.cfg, self.n
        p.step(self._cmd)
        self.prev_action = a
        self.steps += 1
        # the random draws, in the order the steps below take them: the walking targets' moves
        # (vehicles completing a cycle now), then the estimate's noise
        walk = self.k > 0
        move = self._no_move
        if walk:
            j = np.flatnonzero((self.cycle >= c.cycle_steps - 1) & ~self.fixed_target & ~self.cruising)
            walk = len(j) > 0
            if walk:
                move = self.rng.uniform(-self.k, self.k, (len(j), 3))
        z = self.rng.standard_normal((4, n, 3)) if self.randomize else self._no_noise
        dist = np.empty(n)
        rew = np.empty(n)
        crashed = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        _after_physics(p.state, self.target, self.steps, self.cycle, self.cycles_done, self.limit,
                       self.fixed_target, self.cruising, self.flying, self.target_speed, self.cruise_speed,
                       move, walk, self._params, a, self.randomize, p.vel_bias, p.rate_bias, z,
                       p.noise_levels, self.obs, dist, rew, crashed, truncated)  # fmt: skip
        info = {"distance": dist, "crashed": crashed, "cycles": self.cycles_done.copy()}
        return self.obs, rew.astype(np.float32), crashed, truncated, info

    # ------------------------------------------------------------------ observe
    def _observe(self, idx: np.ndarray | None = None) -> None:
        """Observations of vehicles ``idx`` (all when None) from the plant's estimate (truth, or noisy
        when randomising)."""
        idx = self._all if idx is None else np.asarray(idx, dtype=np.int64)
        p = self.plant
        z = self.rng.standard_normal((4, len(idx), 3)) if self.randomize else self._no_noise
        _observe_rows(self.obs, idx, p.state, self.target, self.prev_action, self.randomize, p.vel_bias,
                      p.rate_bias, z, p.noise_levels)  # fmt: skip
