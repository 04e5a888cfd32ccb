"""The tracking task over N vehicles at once: a sibling of :class:`st3m.envs.task.HoverTask`.

Same plant and randomisation (airframe, 0-30 ms latency, wind and gusts, sensor noise, through
:class:`st3m.sim.plant.Plant`), but each episode draws a random feasible reference
(:mod:`st3m.envs.track_ref`: hover random walks, take-offs, landings, transitions, climbs, turns,
S-bends, any heading) and the policy sees observation v2 (:func:`st3m.envs.observation.
build_observation_track`), whose memory is updated with the reference positions only, exactly as the
controller does at run time. Reward: :func:`st3m.envs.track_reward.track_reward`.

Curriculum: ``level`` in [0, 1] scales the envelope (:func:`st3m.envs.track_ref.envelope_at`);
``--direct`` trains at level 1 from the start. Episodes last ``max_steps`` (12 s); terminated on a
crash (the evaluation's: non-finite, inverted, ground impact faster than 2 m/s) or further than
``max_distance_m`` from the reference. With ``privileged`` each observation carries, after the 32 of
v2, what only an asymmetric critic sees (:mod:`st3m.envs.track_privileged`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.envs.observation import OBS2_DIM, TrackMemory, build_observation_track, track_update
from st3m.envs.track_privileged import PRIV_DIM, privileged_features
from st3m.envs.track_ref import FLY, HOVER, LANDING, TAKEOFF, draw_reference, envelope_at
from st3m.envs.track_reward import CRASH_PENALTY, track_reward
from st3m.errors import St3mError
from st3m.sim import dynamics as D
from st3m.sim.actions import ActionMap
from st3m.sim.frames import quat_from_euler, rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import Plant
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization
from st3m.sim.trim import hover_trim

__all__ = ["TrackTask", "TrackConfig"]

CRASH_IMPACT_M_S = 2.0  # as st3m.flight.crash (envs sits below flight, so the rule is restated)


@dataclass(frozen=True)
class TrackConfig:
    dt: float = 0.01  # s
    n_sub: int = 4
    max_steps: int = 1200  # 12 s episodes
    level: float = 0.0  # curriculum level in [0, 1]
    kind_p: tuple[float, float, float, float] = (0.15, 0.6, 0.1, 0.15)  # hover, fly, takeoff, landing
    hold_p: float = 0.0  # share of the hover references that hold one point all episode (track_ref)
    start_tilt_rad: float = math.radians(10.0)
    start_rate_rad_s: float = 0.3
    max_distance_m: float = 20.0
    randomize: bool = True
    privileged: bool = False  # append the critic's inputs (st3m.envs.track_privileged) to each observation

    def __post_init__(self) -> None:
        p = tuple(float(v) for v in self.kind_p)
        if len(p) != 4 or not all(math.isfinite(v) and v >= 0 for v in p) or sum(p) <= 0:
            raise St3mError(
                "TrackConfig.kind_p is 4 shares >= 0 (hover, fly, takeoff, landing), some > 0; "
                f"got {self.kind_p!r}"
            )
        if not (math.isfinite(self.hold_p) and 0.0 <= self.hold_p <= 1.0):
            raise St3mError(f"TrackConfig.hold_p is a share in [0, 1], got {self.hold_p!r}")


@nb.njit(cache=True)
def _crash(x, R, ref, gear_h, max_dist, crashed, dist):
    for i in range(x.shape[0]):
        bad = False
        for j in range(x.shape[1]):
            if not math.isfinite(x[i, j]):
                bad = True
        d = math.sqrt((ref[i, 0] - x[i, 0]) ** 2 + (ref[i, 1] - x[i, 1]) ** 2 + (ref[i, 2] - x[i, 2]) ** 2)
        dist[i] = d
        vz = R[i, 2, 0] * x[i, 3] + R[i, 2, 1] * x[i, 4] + R[i, 2, 2] * x[i, 5]
        impact = (-x[i, 2] < gear_h + 0.05) and (vz > CRASH_IMPACT_M_S)
        crashed[i] = bad or (R[i, 2, 2] < 0.0) or impact or (d > max_dist) or not math.isfinite(d)


class TrackTask:
    """N vehicles tracking random references. Public arrays have a leading axis N."""

    def __init__(self, vehicle: VehicleParams, n: int, config: TrackConfig | None = None,
                 options: SimOptions | None = None, randomization: Randomization | None = None,
                 seed: int | None = None) -> None:  # fmt: skip
        self.vehicle = vehicle
        self.n = int(n)
        self.cfg = config or TrackConfig()
        self.options = options or SimOptions()
        self.level = float(self.cfg.level)
        self.amap = ActionMap.from_vehicle(vehicle)
        self.trim = hover_trim(vehicle, self.options)
        self.trim_action = self.amap.to_action(self.trim.command)
        self.gear_h = vehicle.geometry.gear_height_m
        n, c = self.n, self.cfg
        rng = np.random.default_rng(seed)
        self.plant = Plant(vehicle, n, self.options, c.randomize, randomization or Randomization(), rng,
                           c.dt, c.n_sub)  # fmt: skip
        self.refs = np.zeros((n, c.max_steps + 1, 3))
        self.kind = np.zeros(n, dtype=np.int64)
        self.mem = TrackMemory(n)
        self.prev_action = np.zeros((n, 5))
        self.steps = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, OBS2_DIM), dtype=np.float32)
        self.obs_dim = OBS2_DIM + (PRIV_DIM if c.privileged else 0)
        self._full = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._all = np.arange(n)

    @property
    def rng(self) -> np.random.Generator:
        return self.plant.rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        self.plant.rng = value

    @property
    def state(self) -> np.ndarray:
        return self.plant.state

    def ref_now(self) -> np.ndarray:
        """(N, 3) the references at each vehicle's current step, m NED."""
        return self.refs[self._all, np.minimum(self.steps, self.cfg.max_steps)]

    def reset(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Reset vehicles ``idx`` (all when None) with new references; returns all observations
        ((N, 32) observation v2, or with ``privileged`` (N, 32 + PRIV_DIM), the critic's part after)."""
        idx = self._all if idx is None else np.asarray(idx)
        if len(idx) == 0:
            return self._output()
        rng, c = self.rng, self.cfg
        env = envelope_at(self.level)
        p = np.asarray(c.kind_p, dtype=np.float64)
        kinds = rng.choice(4, size=len(idx), p=p / p.sum())
        x = D.hover_state(len(idx))
        psi = np.zeros(len(idx))
        v0 = np.zeros((len(idx), 3))
        ground = np.zeros(len(idx), dtype=bool)
        for m, i in enumerate(idx):
            pos, psi[m], v0[m] = draw_reference(
                rng, int(kinds[m]), env, c.max_steps, c.dt, self.gear_h, c.hold_p
            )
            self.refs[i] = pos
            ground[m] = kinds[m] == TAKEOFF
        self.kind[idx] = kinds
        m = len(idx)
        off = rng.normal(size=(m, 3))
        off /= np.linalg.norm(off, axis=1, keepdims=True)
        off *= env.start_offset_m * rng.uniform(0, 1, (m, 1)) ** (1 / 3)
        off[ground] = 0.0
        x[:, 0:3] = self.refs[idx, 0] + off
        tilt = c.start_tilt_rad * np.sqrt(rng.uniform(0, 1, m)) * ~ground
        ax = rng.uniform(-np.pi, np.pi, m)
        yaw = psi + rng.uniform(-0.3, 0.3, m)
        x[:, 6:10] = quat_from_euler(tilt * np.cos(ax), tilt * np.sin(ax), yaw)
        R = rotmat(x[:, 6:10])
        x[:, 3:6] = np.einsum("nji,nj->ni", R, v0) + rng.uniform(-0.3, 0.3, (m, 3)) * ~ground[:, None]
        x[:, 10:13] = rng.uniform(-1, 1, (m, 3)) * c.start_rate_rad_s / np.sqrt(3) * ~ground[:, None]
        x[:, 13:16] = np.array(self.trim.omega)
        x[:, 16:18] = np.array(self.trim.mu)
        x[ground, 13:16] = 0.0
        self.plant.state[idx] = x
        self.plant.sf[idx] = 0.0
        self.plant.hold_command(idx, np.where(ground[:, None], 0.0, self.trim.command))
        self.plant.redraw(idx)
        self.prev_action[idx] = self.trim_action
        self.steps[idx] = 0
        self.mem.reset(idx, self.refs[idx, 0], psi, v0)
        self._observe(idx)
        return self._output()

    def step(self, action: np.ndarray):
        """Apply (N, 5) actions in [-1, 1]; returns obs, reward, terminated, truncated, info."""
        a = np.asarray(action, dtype=np.float64).reshape(self.n, 5)
        if not np.isfinite(a).all():
            raise St3mError("non-finite action: the policy has diverged; restart from a sound checkpoint "
                            "or lower the learning rate")  # fmt: skip
        a = np.clip(a, -1.0, 1.0)
        self.plant.step(self.amap.to_command(a))
        self.steps += 1
        ref = self.ref_now()
        x = self.state
        R = rotmat(x[:, 6:10])
        v_ned = np.einsum("nij,nj->ni", R, x[:, 3:6])
        est = self.plant.estimate()
        track_update(self.mem, ref, est.pos, self.cfg.dt)
        # reward on the truth; the reference velocity is the memory's (what the policy is shown)
        e_pos = ref - x[:, 0:3]
        e_vel = self.mem.v - v_ned
        hx, hy = R[:, 0, 0], R[:, 1, 0]
        hn = np.maximum(np.hypot(hx, hy), 1e-9)
        cos_h = (hx * np.cos(self.mem.psi) + hy * np.sin(self.mem.psi)) / hn
        rew = track_reward(e_pos, e_vel, R[:, 2, 2].copy(), x[:, 10:13], a, self.prev_action, cos_h)
        crashed = np.empty(self.n, dtype=np.bool_)
        dist = np.empty(self.n)
        _crash(x, R, ref, self.gear_h, self.cfg.max_distance_m, crashed, dist)
        rew = np.where(crashed, CRASH_PENALTY, rew)
        self.prev_action = a
        truncated = (self.steps >= self.cfg.max_steps) & ~crashed
        self._observe(None, est)
        info = {"distance": dist, "crashed": crashed}
        return self._output(), rew.astype(np.float32), crashed, truncated, info

    def _output(self) -> np.ndarray:
        """The observations handed out: v2, with the privileged part appended when configured."""
        if not self.cfg.privileged:
            return self.obs
        self._full[:, :OBS2_DIM] = self.obs
        self._full[:, OBS2_DIM:] = privileged_features(self)
        return self._full

    def _observe(self, idx: np.ndarray | None, est=None) -> None:
        if est is None:
            est = self.plant.estimate(idx)
        R = rotmat(est.quat)
        if idx is None:
            build_observation_track(R, est.vel_body, est.omega, est.pos, self.mem, self.prev_action,
                                    out=self.obs)  # fmt: skip
        else:
            sub = TrackMemory(len(idx))
            for name in ("ref", "v", "a", "psi", "integral"):
                setattr(sub, name, getattr(self.mem, name)[idx])
            self.obs[idx] = build_observation_track(R, est.vel_body, est.omega, est.pos, sub,
                                                    self.prev_action[idx])  # fmt: skip


__all__ += ["HOVER", "FLY", "TAKEOFF", "LANDING"]
