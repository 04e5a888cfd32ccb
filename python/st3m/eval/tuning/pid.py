"""Automated, reproducible gain search for the dual-loop PID (``st3m tune-pid``).

A small evolution strategy (CMA-ES without the covariance: a diagonal
(mu, lambda)-ES with weighted recombination and step-size adaptation from
the selected spread) over the box :data:`st3m.control.pid.GAIN_BOUNDS`,
normalised to [0, 1] (gains spanning decades in log scale). Generation 0
holds the starting gains as its first member, so the result is never worse
than the start on the tuning cost.

Each generation is **one batched simulation per tuning trajectory**: the
population flies at once as N vehicles, every vehicle with its own gains and
the same randomised airframe, wind and latency (common random numbers,
redrawn each generation from the seed). The tuning trajectories
(:data:`st3m.planning.trajectories.TUNING`) are not the evaluation ones.

Costs are compared only within a draw: the incumbent flies in every
generation, and the generation's best on that draw (the incumbent included)
becomes the next incumbent. Each generation's winner is a finalist; the
finalists then fly ``final_draws`` further independent draws together, and
the lowest mean cost over those draws is the result, so gains that win only
on an easy draw (no latency, light wind) are not kept. ``st3m tune-pid``
writes the result with its provenance to ``control/pid_gains.toml``.

Cost of a gain set on one draw, averaged over the tuning trajectories::

    pos_err_mean + 0.3 pos_err_max + 2 rate_rms + 0.05 (time to finish - duration)
    + 100 if crashed (+ 30 s of finishing time if never finished)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import fields

import numpy as np

from st3m.control.pid import GAIN_BOUNDS, DualLoopPID, PIDGains
from st3m.errors import St3mError
from st3m.eval.sim import fly
from st3m.flight.metrics import flight_metrics
from st3m.planning.trajectories import TUNING
from st3m.sim.params import VehicleParams
from st3m.sim.randomization import Randomization

__all__ = ["tune_pid", "gains_cost", "LOG_SCALE"]

_NAMES = [f.name for f in fields(PIDGains)]
# gains searched in log scale (strictly positive lower bound, wide range)
LOG_SCALE = {k for k, (lo, hi) in GAIN_BOUNDS.items() if lo > 0 and hi / lo >= 20}


def _to_unit(g: PIDGains) -> np.ndarray:
    u = []
    for k in _NAMES:
        lo, hi = GAIN_BOUNDS[k]
        v = getattr(g, k)
        u.append(math.log(v / lo) / math.log(hi / lo) if k in LOG_SCALE else (v - lo) / (hi - lo))
    return np.array(u)


def _from_unit(u: np.ndarray) -> PIDGains:
    vals = {}
    for k, x in zip(_NAMES, np.clip(u, 0.0, 1.0), strict=True):
        lo, hi = GAIN_BOUNDS[k]
        vals[k] = float(lo * (hi / lo) ** x if k in LOG_SCALE else lo + x * (hi - lo))
    if vals["v_trans_hi_m_s"] <= vals["v_trans_lo_m_s"] + 0.5:
        vals["v_trans_hi_m_s"] = min(GAIN_BOUNDS["v_trans_hi_m_s"][1], vals["v_trans_lo_m_s"] + 0.5)
    return PIDGains(**vals)


def gains_cost(metrics_per_traj: list[list[dict]], durations: list[float]) -> np.ndarray:
    """(P,) costs from per-trajectory, per-vehicle metric dicts (see the module docstring)."""
    p = len(metrics_per_traj[0])
    cost = np.zeros(p)
    for mets, dur in zip(metrics_per_traj, durations, strict=True):
        for i, m in enumerate(mets):
            c = m["pos_err_mean_m"] + 0.3 * m["pos_err_max_m"] + 2.0 * m["rate_rms_rad_s"]
            tf = m["time_to_finish_s"]
            c += 0.05 * ((tf - dur) if tf is not None else 30.0)
            if m["crashed"] or not math.isfinite(c):
                c = 100.0 + (c if math.isfinite(c) else 100.0)
            cost[i] += c / len(durations)
    return cost


def _costs(
    vehicle: VehicleParams,
    gains: list[PIDGains],
    trajs: list,
    randomize: bool,
    draw: int,
    randomization: Randomization | None = None,
) -> np.ndarray:
    """(len(gains),) costs of the gain sets flown together on one draw (every tuning trajectory)."""

    mets = []
    for tr in trajs:
        pid = DualLoopPID(vehicle, gains)
        log = fly(pid, tr, vehicle, n=len(gains), randomize=randomize, seed=draw, tail_s=8.0,
                  common_draw=True, randomization=randomization)  # fmt: skip
        mets.append(flight_metrics(log))
    return gains_cost(mets, [t.duration for t in trajs])


def tune_pid(
    vehicle: VehicleParams,
    budget: int = 384,
    seed: int = 0,
    population: int = 32,
    start: PIDGains | None = None,
    randomize: bool = True,
    progress: Callable[[int, int, float, float], None] | None = None,
    final_draws: int = 8,
    max_latency_ms: int = 30,
) -> tuple[PIDGains, dict]:
    """Search gains; ``budget`` = gain sets evaluated in the search, then each generation's winner flies
    ``final_draws`` more draws (see the module docstring). Returns the chosen gains and a report dict."""
    if final_draws < 1:
        raise St3mError(f"final_draws must be >= 1, got {final_draws}")
    if max_latency_ms < 0 or max_latency_ms % 10:
        raise St3mError(
            f"--max-latency-ms must be a multiple of the 10 ms control period >= 0, got {max_latency_ms}"
        )
    rnd = Randomization(max_latency_steps=max_latency_ms // 10)
    rng = np.random.default_rng(seed)
    trajs = [f() for f in TUNING.values()]
    dim = len(_NAMES)
    mean = _to_unit(start or PIDGains())
    sigma = np.full(dim, 0.12)
    n_gen = max(1, budget // population)
    mu = population // 4
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    best_u = mean.copy()
    finalists: list[np.ndarray] = []
    history = []
    t0 = time.perf_counter()
    for gen in range(n_gen):
        U = np.clip(mean + sigma * rng.standard_normal((population, dim)), 0.0, 1.0)
        U[0] = best_u  # the incumbent flies this generation's draw with the challengers
        gains = [_from_unit(u) for u in U]
        U = np.array([_to_unit(g) for g in gains])
        draw = int(rng.integers(0, 2**31 - 1))
        cost = _costs(vehicle, gains, trajs, randomize, draw, rnd)
        order = np.argsort(cost, kind="stable")  # a tie keeps the incumbent (index 0)
        best_u = U[order[0]].copy()  # compared on the same draw only
        if not any(np.array_equal(best_u, f) for f in finalists):
            finalists.append(best_u)
        sel = U[order[:mu]]
        new_mean = w @ sel
        spread = np.sqrt(w @ (sel - mean) ** 2)
        sigma = np.clip(0.7 * sigma + 0.3 * spread, 0.01, 0.3)
        mean = new_mean
        history.append(
            {"generation": gen, "best_cost": float(cost[order[0]]), "median_cost": float(np.median(cost))}
        )
        if progress:
            progress(gen + 1, n_gen, float(cost[order[0]]), float(np.median(cost)))
    # the finalists on further draws, together: the lowest mean cost wins (a tie: the earliest)
    fin_gains = [_from_unit(u) for u in finalists]
    draws = [int(rng.integers(0, 2**31 - 1)) for _ in range(final_draws)]
    fin_cost = np.mean([_costs(vehicle, fin_gains, trajs, randomize, d, rnd) for d in draws], axis=0)
    pick = int(np.argmin(fin_cost))
    report = {
        "budget": n_gen * population,
        "population": population,
        "generations": n_gen,
        "seed": seed,
        "randomize": randomize,
        "max_latency_ms": max_latency_ms,
        "tuning_trajectories": list(TUNING),
        "cost": float(fin_cost[pick]),  # mean over the final draws
        "final_draws": final_draws,
        "finalist_costs": [float(c) for c in fin_cost],
        "chosen_finalist": pick,
        "wall_time_s": time.perf_counter() - t0,
        "history": history,
    }
    return fin_gains[pick], report
