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

from st3m.envs.observation import OBS_DIM, build_observation
from st3m.envs.reward import CRASH_PENALTY, REACH_RADIUS, hover_reward
from st3m.errors import St3mError
from st3m.sim import dynamics as D
from st3m.sim.actions import ActionMap
from st3m.sim.frames import quat_from_euler, rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import Plant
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


@nb.njit(cache=True)
def _score(x, target, R, steps, cycle, max_steps, crash_alt, max_dist, heading_w, cycle_steps,
           dist, rew, crashed, truncated, done_cycle):  # fmt: skip
    """Reward, termination and the HRM cycle bookkeeping for all N vehicles (in place)."""
    n = x.shape[0]
    dp = target - x[:, 0:3]
    up = np.empty(n)
    for i in range(n):
        up[i] = R[i, 2, 2]
    r = hover_reward(up, x[:, 3:6], x[:, 10:13], dp)
    for i in range(n):
        d = math.sqrt(dp[i, 0] ** 2 + dp[i, 1] ** 2 + dp[i, 2] ** 2)
        dist[i] = d
        hx, hy = R[i, 0, 0], R[i, 1, 0]
        hn = math.sqrt(hx * hx + hy * hy)
        heading_err = 1.0 - hx / hn if hn > 1e-9 else 2.0
        if d <= REACH_RADIUS:
            r[i] -= heading_w * heading_err
        bad = False
        for j in range(x.shape[1]):
            if not math.isfinite(x[i, j]):
                bad = True
        c = bad or (-x[i, 2] < crash_alt) or (up[i] < 0.0) or (d > max_dist)
        crashed[i] = c
        rew[i] = r[i] + CRASH_PENALTY if c else r[i]
        truncated[i] = (steps[i] >= max_steps[i]) and not c
        cycle[i] += 1
        dc = cycle[i] >= cycle_steps
        done_cycle[i] = dc
        if dc:
            cycle[i] = 0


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
        idx = self._all if idx is None else np.asarray(idx)
        m = len(idx)
        if m:
            rng, cfg = self.rng, self.cfg
            self.target[idx] = [0.0, 0.0, -cfg.start_altitude_m]
            off = rng.normal(size=(m, 3))
            off *= (cfg.start_pos_m * rng.uniform(0, 1, (m, 1)) ** (1 / 3)) / np.linalg.norm(
                off, axis=1, keepdims=True
            )
            x = D.hover_state(m)
            x[:, 0:3] = self.target[idx] + off
            # random tilt axis and angle up to start_tilt, small yaw
            tilt = cfg.start_tilt_rad * np.sqrt(rng.uniform(0, 1, m))
            ax = rng.uniform(-np.pi, np.pi, m)
            q_tilt = quat_from_euler(tilt * np.cos(ax), tilt * np.sin(ax), rng.uniform(-0.2, 0.2, m))
            x[:, 6:10] = q_tilt
            x[:, 3:6] = rng.uniform(-1, 1, (m, 3)) * cfg.start_speed_m_s / np.sqrt(3)
            x[:, 10:13] = rng.uniform(-1, 1, (m, 3)) * cfg.start_rate_rad_s / np.sqrt(3)
            x[:, 13:16] = np.array(self.trim.omega)
            x[:, 16:18] = np.array(self.trim.mu)
            self.plant.state[idx] = x
            self.plant.sf[idx] = 0.0
            self.plant.hold_command(idx, self.trim.command)
            self.plant.redraw(idx)
            self.prev_action[idx] = self.trim_action
            self.steps[idx] = 0
            self.cycle[idx] = 0
            self.cycles_done[idx] = 0
            self.fixed_target[idx] = rng.uniform(0, 1, m) < cfg.hover_fraction
            self.cruising[idx] = self.cruise_enabled & (rng.uniform(0, 1, m) < cfg.cruise_fraction)
            self.cruising[idx] &= ~self.fixed_target[idx]
            self.cruise_speed[idx] = rng.uniform(*cfg.cruise_speed_m_s, m)
            self.target_speed[idx] = 0.0
            cruise_steps = cfg.max_steps if cfg.cruise_max_steps is None else cfg.cruise_max_steps
            self.limit[idx] = np.where(self.cruising[idx], cruise_steps, cfg.max_steps)
            if cfg.cruise_flying_fraction > 0:  # (no draw otherwise: default runs keep their random stream)
                self.flying[idx] = self.cruising[idx] & (rng.uniform(0, 1, m) < cfg.cruise_flying_fraction)
                self.target_speed[idx] = np.where(self.flying[idx], self.cruise_speed[idx], 0.0)
                fly = idx[self.flying[idx]]
                if fly.size:  # already moving north at the cruise speed (body-frame velocity)
                    Rf = rotmat(self.plant.state[fly, 6:10])
                    self.plant.state[fly, 3:6] += self.cruise_speed[fly, None] * Rf[:, 0, :]
            self._observe(idx=None if m == self.n else idx)  # the others keep the step's observation
        return self.obs

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray):
        """Apply (N, 5) actions; returns obs, reward, terminated, truncated, info arrays.

        Finished vehicles are *not* reset here (the adapters decide); their
        final observation is in the returned ``obs``. A non-finite action (a
        diverged policy) raises :class:`St3mError` before anything changes.
        """
        a = np.asarray(action, dtype=np.float64).reshape(self.n, 5)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            raise St3mError(
                f"non-finite action for vehicle(s) {bad[:8].tolist()} (first: {a[bad[0]].tolist()}); "
                "actions must be finite numbers in [-1, 1]: the policy has diverged (NaN weights or "
                "observations), so restart training from a sound checkpoint or lower the learning rate"
            )
        a = np.minimum(np.maximum(a, -1.0), 1.0)
        self.plant.step(self.amap.to_command(a))
        self.prev_action = a
        self.steps += 1

        x = self.state
        R = rotmat(x[:, 6:10])
        c = self.cfg
        n = self.n
        dist = np.empty(n)
        rew = np.empty(n)
        crashed = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        done_cycle = np.empty(n, dtype=np.bool_)
        _score(x, self.target, R, self.steps, self.cycle, self.limit, c.crash_altitude_m,
               c.max_distance_m, c.heading_weight, c.cycle_steps, dist, rew, crashed, truncated,
               done_cycle)  # fmt: skip
        if self.cruising.any():  # moving hover points: accelerate to their speed, then hold it
            go = self.cruising & (self.flying | (self.steps * self.cfg.dt > self.cfg.cruise_start_s))
            dv = self.cfg.cruise_accel_m_s2 * self.cfg.dt
            self.target_speed = np.where(go, np.minimum(self.target_speed + dv, self.cruise_speed), 0.0)
            self.target[:, 0] += self.target_speed * self.cfg.dt
        walk = done_cycle & ~self.fixed_target & ~self.cruising
        if self.k > 0 and walk.any():
            j = np.flatnonzero(walk)
            move = self.rng.uniform(-self.k, self.k, (len(j), 3))
            t = self.target[j] + move
            t[:, 2] = np.clip(t[:, 2], -self.cfg.max_target_alt_m, -self.cfg.min_target_alt_m)
            self.target[j] = t
        self.cycles_done += done_cycle

        self._observe(R)
        info = {"distance": dist, "crashed": crashed, "cycles": self.cycles_done.copy()}
        return self.obs, rew.astype(np.float32), crashed, truncated, info

    # ------------------------------------------------------------------ observe
    def _observe(self, R: np.ndarray | None = None, idx: np.ndarray | None = None) -> None:
        """Observations of vehicles ``idx`` (all when None) from the plant's estimate (truth, or noisy
        when randomising); ``R``: the true attitudes' matrices of all, when already computed."""
        tgt, prev = self.target, self.prev_action
        if idx is not None:
            tgt, prev = tgt[idx], prev[idx]
        if self.randomize:
            est = self.plant.estimate(idx)
            R = rotmat(est.quat)
            v, w, dp = est.vel_body, est.omega, tgt - est.pos
        else:
            x = self.plant.state if idx is None else self.plant.state[idx]
            if R is None or idx is not None:
                R = rotmat(x[:, 6:10])
            v, w, dp = x[:, 3:6], x[:, 10:13], tgt - x[:, 0:3]
        if idx is None:
            build_observation(R, v, w, dp, prev, out=self.obs)
        else:
            self.obs[idx] = build_observation(R, v, w, dp, prev)
