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
``--out`` writes the grid as a tuning record (:func:`planner_record`); the
committed one is ``docs/tuning/planner.toml``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from st3m.control.factory import make_controller
from st3m.eval.run import evaluate
from st3m.eval.tuning.record import command_line, provenance, record_toml
from st3m.planning.trajectories import ST3M_TUNING, builtin
from st3m.sim.params import VehicleParams

__all__ = [
    "tune_planner",
    "planner_record",
    "pid_reference",
    "score_on_tuning",
    "tuning_cells",
    "TABLE2_KEYS",
]

TABLE2_KEYS = ("pitch_mean_abs_deg", "pos_err_max_m", "pos_err_mean_m")


def pid_reference(vehicle: VehicleParams, seeds: int = 5, seed: int = 100) -> dict[str, dict[str, float]]:
    """The PID's Table II measures on each ST3M tuning trajectory: the denominators of the score."""
    pid = make_controller("pid", vehicle)
    out = {}
    for name in ST3M_TUNING:
        r = evaluate([pid], builtin(name), vehicle, seeds=seeds, randomize=True, seed=seed)[0]["pid"]
        out[name] = {k: r[k] for k in TABLE2_KEYS}
    return out


def score_on_tuning(
    controller,
    vehicle: VehicleParams,
    ref: dict[str, dict[str, float]],
    seeds: int = 5,
    seed: int = 100,
    K_m: float | None = None,
    lead_s: float | None = None,
) -> dict[str, Any]:
    """Fly ``controller`` on every ST3M tuning trajectory (BalancePath at ``K_m`` / ``lead_s``, else the
    controller's own); returns ``score`` (the geometric mean of the ratios to ``ref``, lower is
    better), ``crashed`` and ``per_trajectory`` (its Table II measures)."""
    logs: list[float] = []
    per: dict[str, dict[str, float]] = {}
    crashed = 0
    for name in ST3M_TUNING:
        res, _ = evaluate([controller], builtin(name), vehicle, seeds=seeds, randomize=True, seed=seed,
                          K_m=K_m, lead_s=lead_s)  # fmt: skip
        r = res[controller.name]
        per[name] = {k: r[k] for k in TABLE2_KEYS}
        crashed += r["n_crashed"]
        logs += [math.log(max(r[k], 1e-9) / max(ref[name][k], 1e-9)) for k in TABLE2_KEYS]
    return {"score": math.exp(sum(logs) / len(logs)), "crashed": crashed, "per_trajectory": per}


def tuning_cells(row: dict[str, Any]) -> list[str]:
    """A :func:`score_on_tuning` result as text cells: the score, then ``"name pitch max/mean"`` (deg, m)
    per trajectory (the sweeps that choose the ST3M controller's parameters print these)."""
    cells = [f"score {row['score']:.3f}"]
    for name, r in row["per_trajectory"].items():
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
    ref = pid_reference(vehicle, seeds, seed)
    st3m = make_controller("st3m", vehicle, policy=policy)
    grid = []
    for K in K_values:
        for lead in lead_values:
            row = {"K_m": K, "lead_s": lead,
                   **score_on_tuning(st3m, vehicle, ref, seeds, seed, K_m=K, lead_s=lead)}  # fmt: skip
            grid.append(row)
            if progress is not None:
                progress(row)
    ok = [r for r in grid if r["crashed"] == 0] or grid
    best = min(ok, key=lambda r: r["score"])
    return {
        "pid": ref,
        "grid": grid,
        "best": {"K_m": best["K_m"], "lead_s": best["lead_s"], "score": best["score"]},
        "seeds": seeds,
        "seed": seed,
        "trajectories": list(ST3M_TUNING),
    }


def planner_record(report: dict[str, Any], vehicle: VehicleParams, policy: str | Path) -> str:
    """A :func:`tune_planner` report as the text of a tuning record (:mod:`st3m.eval.tuning.record`)."""
    prov = provenance(
        command_line("st3m tune-planner"),
        vehicle,
        policy=str(policy),
        seeds=report["seeds"],
        seed=report["seed"],
        trajectories=report["trajectories"],
    )
    rows = [
        {
            "K_m": r["K_m"],
            "lead_s": r["lead_s"],
            "score": r["score"],
            "crashed": r["crashed"],
            **{n: [m[k] for k in TABLE2_KEYS] for n, m in r["per_trajectory"].items()},
        }
        for r in report["grid"]
    ]
    best = report["best"]
    result = {
        "K_m": best["K_m"],
        "lead_s": best["lead_s"],
        "best_score": best["score"],
        "rule": "lowest score among the pairs with no crash on any tuning trajectory",
        "measures": f"per trajectory: {', '.join(TABLE2_KEYS)}",
        "pid": {n: [m[k] for k in TABLE2_KEYS] for n, m in report["pid"].items()},
    }
    title = "BalancePath K and lead for the ST3M controller (st3m tune-planner)"
    return record_toml(title, prov, result, rows)
