"""``st3m/Hover-v0``: the HRM task (paper Algorithm 1) as a gymnasium environment.

A thin N = 1 adapter over :class:`st3m.envs.task.HoverTask` (the same code
the batched ``HoverVecEnv`` runs).

Observation (20 floats; see :mod:`st3m.envs.observation` for the layout):
attitude (two rotation-matrix columns), 0.25 sigma(V), sigma(omega),
0.25 sigma(Delta P), the previous action.

Action (5 floats in [-1, 1]): ``[Omega_1, Omega_2, Omega_3, mu_1, mu_2]``,
mapped to throttle fractions and tilt radians by :mod:`st3m.sim.actions`.

Reward: :func:`st3m.envs.reward.hover_reward` plus a small heading term and a
crash penalty. Termination on crash or leaving bounds; truncation after
``max_steps``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from st3m.envs.observation import OBS_DIM, OBS_HIGH, OBS_LOW
from st3m.envs.task import HoverTask, TaskConfig
from st3m.sim.params import VehicleParams, load_vehicle
from st3m.sim.ptable import SimOptions

__all__ = ["HoverEnv"]


class HoverEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(
        self,
        vehicle: VehicleParams | str | None = None,
        k: float = 0.0,
        randomize: bool = False,
        max_steps: int = 1000,
        options: SimOptions | None = None,
        config: TaskConfig | None = None,
    ) -> None:
        super().__init__()
        veh = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
        cfg = config or TaskConfig(k=k, randomize=randomize, max_steps=max_steps)
        self.task = HoverTask(veh, 1, cfg, options)
        self.observation_space = gym.spaces.Box(OBS_LOW, OBS_HIGH, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)

    @property
    def k(self) -> float:
        return self.task.k

    @k.setter
    def k(self, value: float) -> None:
        self.task.k = float(value)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
        obs = self.task.reset()
        return obs[0].copy(), {}

    def step(self, action):
        obs, rew, term, trunc, info = self.task.step(np.asarray(action).reshape(1, 5))
        out = {"distance": float(info["distance"][0]), "cycles": int(info["cycles"][0])}
        return obs[0].copy(), float(rew[0]), bool(term[0]), bool(trunc[0]), out
