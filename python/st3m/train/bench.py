"""Training speed figures (``st3m bench train``; printed, never asserted in tests).

Trains hover only (k = K = 0) for ``timesteps`` steps in a temporary run
folder, then runs the hover acceptance (100 randomised episodes from up to
2 m / 20 deg away, hold within 0.2 m for 10 s) on the result, and reports
the wall time, the steps per second and the acceptance.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

__all__ = ["bench_train"]


def bench_train(timesteps: int = 2_000_000, seed: int = 0, n_envs: int = 128) -> dict:
    from stable_baselines3 import PPO

    from st3m.eval.acceptance import hover_acceptance
    from st3m.eval.controllers import ST3MController
    from st3m.sim.params import load_vehicle
    from st3m.train.run import quick_config, train

    cfg = quick_config(k_max=0, timesteps=timesteps, seed=seed, n_envs=n_envs)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        final = train(cfg, Path(d) / "run", show_progress=False)
        wall = time.perf_counter() - t0
        meta = json.loads((Path(d) / "run" / "config.json").read_text())
        model = PPO.load(final, device="cpu")
        vehicle = load_vehicle()
        acc = hover_acceptance(ST3MController.from_sb3(vehicle, model), vehicle, seed=seed + 1)
    return {
        "timesteps": int(meta["timesteps_done"]),
        "wall_s": wall,
        "steps_per_s": meta["timesteps_done"] / wall,
        "n_envs": n_envs,
        "acceptance_successes": acc["successes"],
        "acceptance_episodes": acc["episodes"],
        "acceptance_passed": acc["passed"],
    }
