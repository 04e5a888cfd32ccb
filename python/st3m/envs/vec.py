"""A stable-baselines3 ``VecEnv`` over :class:`~st3m.envs.task.HoverTask`: N vehicles, one call.

No Python object per vehicle: ``step_wait`` is one batched physics call plus
array bookkeeping. Finished vehicles are reset in place and, as SB3 expects,
their last observation is in ``infos[i]["terminal_observation"]`` and
``infos[i]["episode"]`` carries the return and length (what ``Monitor`` gives).
``infos[i]["k_start"]`` is the curriculum k in force at the episode's first
step (the curriculum counts an episode only for the level it started at).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from st3m.envs.observation import OBS_HIGH, OBS_LOW
from st3m.envs.task import HoverTask, TaskConfig
from st3m.sim.params import VehicleParams
from st3m.sim.ptable import SimOptions

try:  # stable-baselines3 is in the optional [train] extra
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError:  # pragma: no cover - ground-station installs
    VecEnv = object  # type: ignore[assignment,misc]

__all__ = ["HoverVecEnv"]


class HoverVecEnv(VecEnv):  # type: ignore[misc]
    def __init__(
        self,
        vehicle: VehicleParams,
        num_envs: int = 64,
        config: TaskConfig | None = None,
        options: SimOptions | None = None,
        seed: int | None = None,
        reward_scale: float = 1.0,
    ) -> None:
        if VecEnv is object:
            raise ImportError("HoverVecEnv needs stable-baselines3: pip install 'st3m[train]'")
        self._setup(HoverTask(vehicle, num_envs, config, options, seed=seed), OBS_LOW, OBS_HIGH, reward_scale)

    def _setup(self, task: Any, low: np.ndarray, high: np.ndarray, reward_scale: float) -> None:
        """The VecEnv over ``task`` (N = ``task.n`` vehicles) with observations within [low, high]."""
        self.task = task
        num_envs = task.n
        obs_space = gym.spaces.Box(low, high, low.shape, np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
        self.render_mode = None
        VecEnv.__init__(self, num_envs, obs_space, act_space)
        self._actions = np.zeros((num_envs, 5))
        self._ret = np.zeros(num_envs)
        self._len = np.zeros(num_envs, dtype=np.int64)
        self._dist_sum = np.zeros(num_envs)
        self._k_start = np.zeros(num_envs)  # the curriculum value at each episode's first step
        self.reward_scale = float(reward_scale)

    # What the episode records name the curriculum value, and what they add (the track task's kind).
    _start_key = "k_start"

    def _curriculum(self) -> float:
        return self.task.k

    def _episode_extra(self, i: int) -> dict[str, Any]:
        return {}

    # --- curriculum hook
    @property
    def k(self) -> float:
        return self.task.k

    @k.setter
    def k(self, value: float) -> None:
        self.task.k = float(value)

    @property
    def cruise_enabled(self) -> bool:
        return self.task.cruise_enabled

    @cruise_enabled.setter
    def cruise_enabled(self, value: bool) -> None:
        self.task.cruise_enabled = bool(value)

    # --- VecEnv API
    def reset(self) -> np.ndarray:
        if self._seeds and self._seeds[0] is not None:
            self.task.rng = np.random.default_rng(self._seeds[0])
        self._reset_seeds()
        self._ret[:] = 0
        self._len[:] = 0
        self._dist_sum[:] = 0
        return self.task.reset().copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        self._k_start[self._len == 0] = self._curriculum()  # episodes taking their first step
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
                    self._start_key: float(self._k_start[i]),
                    **self._episode_extra(i),
                }
            self._ret[idx] = 0
            self._len[idx] = 0
            self._dist_sum[idx] = 0
            obs = self.task.reset(idx)
        return obs.copy(), rew * self.reward_scale, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        fn = getattr(self, method_name)
        return [fn(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
