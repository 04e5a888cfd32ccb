"""Training speed figures (``st3m bench train``; printed, never asserted in tests).

Trains hover only (k = K = 0) for up to ``timesteps`` steps in a temporary
run folder. Every ``check_every`` steps it pauses and runs the hover
acceptance (100 randomised episodes from up to 2 m / 20 deg away, hold
within 0.2 m for 10 s; the ST3M controller as shipped, with its target
integrator) on the policy so far, and stops at the first pass. It reports
the training wall time and steps at that pass (the acceptance runs are not
counted), every check, and the steps per second. Next to each wall time it
reports the process's CPU seconds (``time.process_time``, acceptance runs
not counted) and the load average: on a shared machine the CPU seconds say
what the run would take alone (one torch thread, nothing else running).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

__all__ = ["bench_train"]


# The first wave's training settings (what `st3m train` ran before the throughput work); timed beside
# the current defaults so the speed-up is measured on the same machine in the same run.
FIRST_WAVE = {"n_envs": 128, "n_steps": 64, "batch_size": 2048, "n_epochs": 10, "learning_rate": 5e-4,
              "learning_rate_final": 5e-5, "torch_threads": 1}  # fmt: skip


def bench_train(timesteps: int = 3_000_000, seed: int = 0, check_every: int = 100_000,
                baseline: bool = True, presets: tuple[str, ...] = (), **overrides) -> dict:  # fmt: skip
    """Time hover training with the current defaults (with ``overrides``: TrainConfig fields), then with
    each of ``presets`` (names in :data:`st3m.train.presets.PRESETS`, the same overrides on top) and,
    when ``baseline``, with :data:`FIRST_WAVE` (the same overrides on top), one after the other.

    Returns the default run's figures at the top level (``steps_per_s``, ``passed_at_timesteps``,
    ``passed_at_wall_s``, ``cpu_steps_per_s``, ``passed_at_cpu_s``, ``checks``, ...), the baseline's as
    ``baseline_steps_per_s``, ``baseline_passed_at_timesteps``, ``baseline_passed_at_wall_s`` and
    ``baseline`` (its whole record), ``speedup`` (steps/s over the baseline's), and under
    ``presets[name]`` each preset's whole record with its ``speedup`` over the baseline.
    """
    from st3m.train.presets import preset_overrides

    chosen = {name: preset_overrides(name) for name in presets}  # an unknown name fails before training
    out = _bench_one(timesteps, seed, check_every, overrides)
    if chosen:
        out["presets"] = {name: _bench_one(timesteps, seed, check_every, {**p, **overrides})
                          for name, p in chosen.items()}  # fmt: skip
    if baseline:
        base = _bench_one(timesteps, seed, check_every, {**FIRST_WAVE, **overrides})
        out.update({"baseline_steps_per_s": base["steps_per_s"],
                    "baseline_passed_at_timesteps": base["passed_at_timesteps"],
                    "baseline_passed_at_wall_s": base["passed_at_wall_s"],
                    "speedup": out["steps_per_s"] / base["steps_per_s"], "baseline": base})  # fmt: skip
        for r in out.get("presets", {}).values():
            r["speedup"] = r["steps_per_s"] / base["steps_per_s"]
    return out


def _bench_one(timesteps: int, seed: int, check_every: int, overrides: dict) -> dict:
    """One hover training run with acceptance checks (the module docstring)."""
    from st3m.control.st3m_controller import ST3MController
    from st3m.eval.acceptance import hover_acceptance
    from st3m.sim.params import load_vehicle
    from st3m.train.run import quick_config, train

    vehicle = load_vehicle()
    cfg = quick_config(**{**overrides, "k_max": 0, "timesteps": timesteps, "seed": seed})
    checks: list[dict] = []
    paused = paused_cpu = 0.0  # s (wall, CPU) spent in the acceptance checks
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()

    def check(model, steps: int) -> bool:
        nonlocal paused, paused_cpu
        t, c = time.perf_counter(), time.process_time()
        trained_s = t - t0 - paused  # since the call (setup included), without earlier checks
        trained_cpu = c - c0 - paused_cpu
        acc = hover_acceptance(ST3MController.from_sb3(vehicle, model), vehicle, seed=seed + 1)
        paused += time.perf_counter() - t
        paused_cpu += time.process_time() - c
        checks.append({"timesteps": int(steps), "train_wall_s": trained_s, "train_cpu_s": trained_cpu,
                       "successes": acc["successes"], "crashed": acc["crashed"],
                       "passed": bool(acc["passed"])})  # fmt: skip
        return bool(acc["passed"])

    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d) / "run", show_progress=False, check=check, check_every=check_every)
        meta = json.loads((Path(d) / "run" / "config.json").read_text())
        cpu = time.process_time() - c0 - paused_cpu  # setup, learn() and the final save
    wall = meta["wall_s"] - paused  # PPO's learn() alone
    first = next((c for c in checks if c["passed"]), None)
    return {
        "timesteps": int(meta["timesteps_done"]),
        "wall_s": wall,
        "steps_per_s": meta["timesteps_done"] / wall,
        "cpu_s": cpu,
        "cpu_steps_per_s": meta["timesteps_done"] / cpu,
        "load_avg_start": load0,
        "load_avg_end": os.getloadavg()[0],
        "n_envs": cfg.n_envs,
        "torch_threads": cfg.torch_threads,
        "config": {k: v for k, v in meta["config"].items() if k != "vehicle"},
        "checks": checks,
        "passed_at_timesteps": None if first is None else first["timesteps"],
        "passed_at_wall_s": None if first is None else first["train_wall_s"],
        "passed_at_cpu_s": None if first is None else first["train_cpu_s"],
    }
