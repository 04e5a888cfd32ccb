"""A stable-baselines3 ``VecEnv`` over :class:`~st3m.envs.track_task.TrackTask` (N vehicles, one call).

As :class:`st3m.envs.vec.HoverVecEnv`: finished vehicles are reset in place, their last observation is
``infos[i]["terminal_observation"]``, ``infos[i]["episode"]`` carries return and length, and
``infos[i]["level_start"]`` the curriculum level the episode started at. With the config's
``privileged`` the observation space is observation v2 plus the critic's part
(:mod:`st3m.envs.track_privileged`), bounded by ``+-PRIV_BOUND``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from st3m.envs.observation import OBS2_HIGH, OBS2_LOW
from st3m.envs.track_privileged import PRIV_BOUND, PRIV_DIM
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
        task = TrackTask(vehicle, num_envs, config, options, seed=seed)
        lo, hi = OBS2_LOW, OBS2_HIGH
        if task.cfg.privileged:
            extra = np.full(PRIV_DIM, PRIV_BOUND, dtype=np.float32)
            lo, hi = np.concatenate([lo, -extra]), np.concatenate([hi, extra])
        self._setup(task, lo, hi, reward_scale)

    @property
    def level(self) -> float:
        return self.task.level

    @level.setter
    def level(self, value: float) -> None:
        self.task.level = float(value)

    _start_key = "level_start"

    def _curriculum(self) -> float:
        return self.task.level

    def _episode_extra(self, i: int) -> dict[str, Any]:
        return {"kind": int(self.task.kind[i])}
