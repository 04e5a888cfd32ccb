"""Simulator speed figures (printed by ``st3m bench sim``; never asserted in tests)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from st3m.errors import St3mError
from st3m.sim import dynamics as D
from st3m.sim.params import VehicleParams, load_vehicle
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.refkernel import paper_constants, paper_reference_step

__all__ = ["bench_sim", "training_step"]


def _rate(fn, n_items: int, min_time: float) -> float:
    """Items/s of ``fn`` in this thread's CPU time (one core's work: the machine's other load, which
    shares the cores, does not count against it)."""
    fn()  # warm-up (JIT compile)
    reps, t = 0, 0.0
    t0 = time.thread_time()
    while t < min_time:
        fn()
        reps += 1
        t = time.thread_time() - t0
    return reps * n_items / t


def training_step(task: Any, action: np.ndarray) -> np.ndarray:
    """One step of :class:`~st3m.envs.task.HoverTask` (or the track task) as the training env takes
    it: step all vehicles, then reset the finished ones (crashed or timed out) in place; returns
    their indices."""
    _, _, crashed, truncated, _ = task.step(action)
    done = np.flatnonzero(crashed | truncated)
    task.reset(done)
    return done


def bench_sim(vehicle: VehicleParams | None = None, n: int = 4096, min_time: float = 2.0) -> dict:
    """Env-steps/s (100 Hz control, 4 RK4 substeps = 400 Hz physics) per second of CPU time on one
    core: the bare physics (full and paper model; the paper model also in the plain reference kernel
    of :mod:`st3m.sim.refkernel`, and the ratio of the two), the batched HRM task as training runs
    it (randomisation on, finished vehicles reset: :func:`training_step`, without SB3's VecEnv
    bookkeeping), the tracking task the same way, and the single gymnasium env (its defaults:
    randomisation off)."""
    from st3m.envs.hover import HoverEnv
    from st3m.envs.task import HoverTask, TaskConfig
    from st3m.envs.track_task import TrackTask

    if n < 1:
        raise St3mError(f"the batch size must be >= 1 vehicle (st3m bench sim --n), got {n}")
    v = vehicle or load_vehicle()
    out: dict = {"n": n, "control_hz": 100, "physics_hz": 400}
    for name, opts in (("full", SimOptions()), ("paper", SimOptions.paper())):
        P = build_ptable(v, opts, n)
        X = D.hover_state(n, (0.0, 0.0, -1000.0))
        X[:, 3] = 5.0  # moving at 5 m/s, so the wing model is exercised
        X[:, 13:16] = 1300.0
        cmd = np.tile([0.5, 0.5, 0.5, 0.0, 0.0], (n, 1))
        sf = np.empty((n, 3))
        wind = np.zeros((n, 3))

        def phys(P=P, X=X, cmd=cmd, sf=sf, wind=wind):
            D.step_inplace(X, cmd, P, 0.01, 4, wind, sf)

        out[f"physics_{name}_steps_per_s"] = _rate(phys, n, min_time)
        if name == "paper":  # the plain kernel of the same model, on the same states and commands
            k = paper_constants(v)

            def ref(X=X, cmd=cmd, sf=sf, k=k):
                paper_reference_step(X, cmd, k, 0.01, 4, sf)

            out["physics_paper_reference_steps_per_s"] = _rate(ref, n, min_time)
            out["physics_paper_vs_reference"] = (
                out["physics_paper_steps_per_s"] / out["physics_paper_reference_steps_per_s"]
            )
    # the task as training runs it: randomised airframes, latency, wind and estimate noise, and every
    # finished vehicle (crashed or timed out) reset in place
    task = HoverTask(v, n, TaskConfig(randomize=True), seed=0)
    task.reset()
    act = np.zeros((n, 5))

    def vec_step():
        training_step(task, act)

    out["batched_task_steps_per_s"] = _rate(vec_step, n, min_time)
    # the tracking task (its own reference per vehicle, observation v2; randomised by default), the same way
    track = TrackTask(v, n, seed=0)
    track.reset()

    def track_step():
        training_step(track, act)

    out["batched_track_task_steps_per_s"] = _rate(track_step, n, min_time)
    env = HoverEnv(v)
    env.reset(seed=0)
    a = np.zeros(5, dtype=np.float32)

    def single():
        for _ in range(100):
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()

    out["single_env_steps_per_s"] = _rate(single, 100, min_time)
    return out
