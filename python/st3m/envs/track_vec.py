"""A stable-baselines3 ``VecEnv`` over :class:`~st3m.envs.track_task.TrackTask` (N vehicles, one call).

As :class:`st3m.envs.vec.HoverVecEnv`: finished vehicles are reset in place, their last observation is
``infos[i]["terminal_observation"]``, ``infos[i]["episode"]`` carries return and length, and
``infos[i]["level_start"]`` the curriculum level the episode started at.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from st3m.envs.observation import OBS2_DIM, OBS2_HIGH, OBS2_LOW
from st3m.envs.track_task import TrackConfig, TrackTask
from st3m.envs.vec import HoverVecEnv
from st3m.sim.params import VehicleParams
from st3m.sim.ptable import SimOptions

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError:  # pragma: no cover
    VecEnv = object  # type: ignore[assignment,misc]

__all__ = ["TrackVecEnv"]


class TrackVecEnv(HoverVecEnv):  # the VecEnv plumbing (get_attr, seeds...) is HoverVecEnv's
    def __init__(self, vehicle: VehicleParams, num_envs: int = 128, config: TrackConfig | None = None,
                 options: SimOptions | None = None, seed: int | None = None,
                 reward_scale: float = 1.0) -> None:  # fmt: skip
        if VecEnv is object:
            raise ImportError("TrackVecEnv needs stable-baselines3: pip install 'st3m[train]'")
        self.task = TrackTask(vehicle, num_envs, config, options, seed=seed)  # type: ignore[assignment]
        obs_space = gym.spaces.Box(OBS2_LOW, OBS2_HIGH, (OBS2_DIM,), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
        self.render_mode = None
        VecEnv.__init__(self, num_envs, obs_space, act_space)
        self._actions = np.zeros((num_envs, 5))
        self._ret = np.zeros(num_envs)
        self._len = np.zeros(num_envs, dtype=np.int64)
        self._dist_sum = np.zeros(num_envs)
        self._k_start = np.zeros(num_envs)
        self.reward_scale = float(reward_scale)

    @property
    def level(self) -> float:
        return self.task.level

    @level.setter
    def level(self, value: float) -> None:
        self.task.level = float(value)

    def step_wait(self):
        self._k_start[self._len == 0] = self.task.level
        obs, rew, term, trunc, info = self.task.step(self._actions)
        self._ret += rew
        self._len += 1
        self._dist_sum += info["distance"]
        done = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i] = {
                    "terminal_observation": obs[i].copy(),
                    "TimeLimit.truncated": bool(trunc[i]),
                    "episode": {"r": float(self._ret[i]), "l": int(self._len[i]), "t": 0.0},
                    "mean_distance": float(self._dist_sum[i] / self._len[i]),
                    "crashed": bool(term[i]),
                    "level_start": float(self._k_start[i]),
                    "kind": int(self.task.kind[i]),
                }
            self._ret[idx] = 0
            self._len[idx] = 0
            self._dist_sum[idx] = 0
            obs = self.task.reset(idx)
        return obs.copy(), rew * self.reward_scale, done, infos
