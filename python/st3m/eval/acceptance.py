"""Hover acceptance (issue 3): reach and hold a fixed target from random starts, randomisation on.

``episodes`` vehicles start as HRM training episodes do (drawn by
:meth:`st3m.envs.task.HoverTask.reset`: up to 2 m and 20 deg from a target
10 m up, small velocities and rates, actuators at the hover trim, and with
randomisation the training distribution of airframe, latency, wind and
sensor noise). An episode succeeds when the vehicle stays within
``radius_m`` (0.2 m) of the target for ``hold_s`` (10 s) without a crash
within ``duration_s`` (25 s). The policy passes with at least
``pass_count`` (95) of 100 successes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.envs.task import HoverTask, TaskConfig
from st3m.flight.crash import crash_check
from st3m.flight.world import DT
from st3m.sim.params import VehicleParams

__all__ = ["hover_acceptance", "held"]


def held(inside: np.ndarray, alive_at_end: np.ndarray, hold_steps: int) -> np.ndarray:
    """(T, N) inside the radius per step, (N,) alive at the end -> (N,) whether each episode held: some
    run of at least ``hold_steps`` consecutive steps inside, and no crash by the end."""
    inside = np.asarray(inside, dtype=bool)
    run = np.zeros(inside.shape[1], dtype=np.int64)
    best = np.zeros_like(run)
    for row in inside:
        run = np.where(row, run + 1, 0)
        best = np.maximum(best, run)
    return (best >= hold_steps) & np.asarray(alive_at_end, dtype=bool)


def hover_acceptance(
    controller: Controller,
    vehicle: VehicleParams,
    episodes: int = 100,
    seed: int = 0,
    randomize: bool = True,
    radius_m: float = 0.2,
    hold_s: float = 10.0,
    duration_s: float = 25.0,
    pass_count: int = 95,
) -> dict[str, Any]:
    """Run the acceptance; returns counts, per-episode results and ``passed``."""
    task = HoverTask(vehicle, episodes, TaskConfig(randomize=randomize), seed=seed)
    task.reset()
    world = task.plant  # the training episode's start, airframe, latency, wind and noise
    target = task.target.copy()
    controller.reset(episodes)
    hold_steps = int(round(hold_s / DT))
    inside_log = []
    reached_at = np.full(episodes, np.nan)
    alive = np.ones(episodes, dtype=bool)
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(int(round(duration_s / DT))):
            cmd = controller.command(world.estimate(), target)
            world.step(cmd)
            crashed, _ = crash_check(world.state, vehicle.geometry.gear_height_m)
            crashed |= -world.state[:, 2] < 0.3  # the training env's crash altitude
            alive &= ~crashed
            d = np.linalg.norm(world.state[:, 0:3] - target, axis=1)
            inside = (d <= radius_m) & alive
            inside_log.append(inside)
            first = inside & np.isnan(reached_at)
            reached_at[first] = (k + 1) * DT
    success = held(np.array(inside_log), alive, hold_steps)
    n_ok = int(success.sum())
    return {
        "episodes": episodes,
        "successes": n_ok,
        "success_rate": n_ok / episodes,
        "passed": n_ok >= pass_count * episodes / 100,
        "crashed": int((~alive).sum()),
        "randomize": randomize,
        "mean_reach_time_s": float(np.nanmean(reached_at)) if np.isfinite(reached_at).any() else None,
        "criteria": {
            "radius_m": radius_m,
            "hold_s": hold_s,
            "duration_s": duration_s,
            "pass_percent": pass_count,
        },
    }
