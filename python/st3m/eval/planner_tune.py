"""Choosing ST3M's BalancePath settings blind (``st3m tune-planner``): a grid over K and the lead.

Each (K, lead) pair is flown by the ST3M controller on every tuning
trajectory (:data:`st3m.planning.trajectories.ST3M_TUNING`, never the evaluation
ones) with ``seeds`` randomised vehicles; the PID baseline flies the same
trajectories once. The score of a pair is the geometric mean, over the
trajectories and Table II's three measures (mean |pitch|, max and mean
position error), of the ratio ST3M / PID: the quantity Table II judges, and
scale-free, so no trajectory or measure dominates by its units. A crash on
any tuning trajectory disqualifies the pair.

By default only K = 10 m, the policy's training K, is flown: as in the
paper, the planner's spacing is the policy's training range, and only the
lead is tuned. ``--K 8,10,12,15`` shows what other spacings would give.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from st3m.eval.run import evaluate, make_controller
from st3m.planning.trajectories import ST3M_TUNING, builtin
from st3m.sim.params import VehicleParams

__all__ = ["tune_planner", "tuning_cells", "TABLE2_KEYS"]

TABLE2_KEYS = ("pitch_mean_abs_deg", "pos_err_max_m", "pos_err_mean_m")


def tuning_cells(controller, vehicle: VehicleParams, seeds: int = 5, seed: int = 100) -> list[str]:
    """One cell per ST3M tuning trajectory, ``"name pitch max/mean"`` (deg, m), for the sweeps that
    choose the ST3M controller's parameters (``python -m st3m.control.target_integral``, ...)."""
    cells = []
    for name in ST3M_TUNING:
        res, _ = evaluate([controller], builtin(name), vehicle, seeds=seeds, randomize=True, seed=seed)
        r = res[controller.name]
        cells.append(
            f"{name} {r['pitch_mean_abs_deg']:.2f} {r['pos_err_max_m']:.2f}/{r['pos_err_mean_m']:.2f}"
        )
    return cells


def tune_planner(
    vehicle: VehicleParams,
    policy: str | Path | None = None,
    K_values: Sequence[float] = (10.0,),
    lead_values: Sequence[float] = (0.3, 0.45, 0.6, 0.8, 1.0),
    seeds: int = 5,
    seed: int = 100,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Score every (K, lead); returns ``{"pid": ..., "grid": [...], "best": {...}}`` (lower is better)."""
    trajs = {name: builtin(name) for name in ST3M_TUNING}
    pid = make_controller("pid", vehicle)
    ref = {n: evaluate([pid], t, vehicle, seeds=seeds, randomize=True, seed=seed)[0]["pid"]
           for n, t in trajs.items()}  # fmt: skip
    st3m = make_controller("st3m", vehicle, policy)
    grid = []
    for K in K_values:
        for lead in lead_values:
            logs: list[float] = []
            per: dict[str, dict[str, float]] = {}
            crashed = 0
            for n, t in trajs.items():
                res, _ = evaluate([st3m], t, vehicle, seeds=seeds, randomize=True, seed=seed, K_m=K,
                                  lead_s=lead)  # fmt: skip
                r = res[st3m.name]
                per[n] = {k: r[k] for k in TABLE2_KEYS}
                crashed += r["n_crashed"]
                logs += [math.log(max(r[k], 1e-9) / max(ref[n][k], 1e-9)) for k in TABLE2_KEYS]
            row = {"K_m": K, "lead_s": lead, "score": math.exp(sum(logs) / len(logs)), "crashed": crashed,
                   "per_trajectory": per}  # fmt: skip
            grid.append(row)
            if progress is not None:
                progress(row)
    ok = [r for r in grid if r["crashed"] == 0] or grid
    best = min(ok, key=lambda r: r["score"])
    return {
        "pid": {n: {k: ref[n][k] for k in TABLE2_KEYS} for n in trajs},
        "grid": grid,
        "best": {"K_m": best["K_m"], "lead_s": best["lead_s"], "score": best["score"]},
        "seeds": seeds,
        "seed": seed,
        "trajectories": list(trajs),
    }
