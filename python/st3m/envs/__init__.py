"""Environments for Hover Reward Maximization (HRM). Registers ``st3m/Hover-v0``."""

from __future__ import annotations

import gymnasium as gym

from st3m.envs.hover import HoverEnv
from st3m.envs.task import HoverTask, TaskConfig

__all__ = ["HoverEnv", "HoverTask", "TaskConfig"]

if "st3m/Hover-v0" not in gym.registry:
    gym.register(id="st3m/Hover-v0", entry_point="st3m.envs.hover:HoverEnv", max_episode_steps=None)
