"""Where a PPO iteration's time goes (``st3m bench train-profile``; printed, never asserted).

Trains hover (k = K = 0) for ``timesteps`` steps with the given TrainConfig overrides and splits
the time of every PPO iteration into:

* ``task_s`` - the batched task's ``HoverVecEnv.step_wait`` (physics, observation, reward, resets,
  the episode records), summed over the rollout;
* ``rollout_overhead_s`` - the rest of SB3's ``collect_rollouts``: the policy forward, the action
  sampling and clipping, the buffer add, the callbacks, GAE;
* ``update_s`` - ``PPO.train``: ``n_epochs`` x minibatches of forward + backward + Adam step.

Each part is counted both in wall seconds and in this thread's CPU seconds
(``time.thread_time``): on a shared machine the CPU seconds are the work done and the wall
seconds what the user waits.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

__all__ = ["profile_train"]


class _Clock:
    """Wall and thread-CPU seconds summed over the calls it wraps."""

    def __init__(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0

    def wrap(self, fn):
        def timed(*args, **kwargs):
            w, c = time.perf_counter(), time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall += time.perf_counter() - w
                self.cpu += time.thread_time() - c

        return timed


def profile_train(timesteps: int = 300_000, seed: int = 0, **overrides) -> dict:
    """Train hover for ``timesteps`` steps with TrainConfig ``overrides`` and return the time split
    (see the module docstring) as ``{"wall": {...}, "cpu": {...}}`` with ``task_s``,
    ``rollout_overhead_s``, ``update_s``, ``total_s`` and each part's ``*_fraction``, plus
    ``timesteps``, ``steps_per_s`` (wall), ``cpu_steps_per_s``, the load average at the start and
    the end, and the config's PPO fields."""
    from stable_baselines3 import PPO

    from st3m.errors import St3mError
    from st3m.train.run import quick_config, train

    if timesteps < 1:
        raise St3mError(f"timesteps must be >= 1 (steps to train while timing), got {timesteps}")

    cfg = quick_config(
        **{**overrides, "k_max": 0, "timesteps": timesteps, "seed": seed, "checkpoint_every": 0}
    )
    task, rollout, update = _Clock(), _Clock(), _Clock()
    load0 = os.getloadavg()
    orig_collect, orig_train = PPO.collect_rollouts, PPO.train

    def collect(self, env, *args, **kwargs):
        if not getattr(env.step_wait, "_st3m_timed", False):
            env.step_wait = task.wrap(env.step_wait)
            env.step_wait._st3m_timed = True
        return rollout.wrap(orig_collect)(self, env, *args, **kwargs)

    PPO.collect_rollouts = collect
    PPO.train = update.wrap(orig_train)
    try:
        with tempfile.TemporaryDirectory() as d:
            train(cfg, Path(d) / "run", show_progress=False)
    finally:
        PPO.collect_rollouts, PPO.train = orig_collect, orig_train
    out: dict = {"timesteps": timesteps, "load_avg_start": load0[0], "load_avg_end": os.getloadavg()[0],
                 "config": {k: getattr(cfg, k) for k in ("n_envs", "n_steps", "batch_size", "n_epochs",
                                                         "learning_rate", "torch_threads")}}  # fmt: skip
    for kind in ("wall", "cpu"):
        t = getattr(task, kind)
        r = getattr(rollout, kind)
        u = getattr(update, kind)
        total = r + u
        out[kind] = {"task_s": t, "rollout_overhead_s": r - t, "update_s": u, "total_s": total,
                     "task_fraction": t / total, "rollout_overhead_fraction": (r - t) / total,
                     "update_fraction": u / total}  # fmt: skip
    out["steps_per_s"] = timesteps / out["wall"]["total_s"]
    out["cpu_steps_per_s"] = timesteps / out["cpu"]["total_s"]
    return out
