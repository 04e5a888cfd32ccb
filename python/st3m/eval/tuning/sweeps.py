"""The sweeps that chose the ST3M controller's wrappers (``st3m tune-sweep heading|damping|integral``).

Each sweep flies the ST3M controller on the tuning trajectories
(:data:`st3m.planning.trajectories.ST3M_TUNING`) once per setting of one
wrapper, the others as shipped, and scores it as ``st3m tune-planner`` does
(:func:`st3m.eval.tuning.planner.score_on_tuning`: the geometric mean of the
ST3M / PID ratios of Table II's measures, lower is better). The damping and
integrator sweeps also run the hover acceptance at seed 1000 (the acceptance
itself uses seed 0); a setting must hold 95 of 100 episodes to be chosen.
The results go to a tuning record (:mod:`st3m.eval.tuning.record`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from st3m.control.factory import make_controller
from st3m.control.heading import HeadingFollow
from st3m.control.target_damping import TargetDamping
from st3m.control.target_integral import TargetIntegral
from st3m.errors import St3mError
from st3m.eval.acceptance import hover_acceptance
from st3m.eval.tuning.planner import TABLE2_KEYS, pid_reference, score_on_tuning
from st3m.planning.trajectories import ST3M_TUNING
from st3m.sim.params import VehicleParams

__all__ = ["Sweep", "SWEEPS", "run_sweep", "sweep_record"]

ACCEPTANCE_SEED = 1000


@dataclass(frozen=True)
class Sweep:
    """One wrapper's grid: ``wrapper`` is the :func:`make_controller` keyword it sets; None in ``grid``
    turns the wrapper off."""

    name: str
    wrapper: str
    grid: tuple[Any, ...]
    acceptance: bool  # run the seed-1000 hover acceptance per setting

    def label(self, cfg: Any) -> str:
        return "off" if cfg is None else ", ".join(f"{k} {v:g}" for k, v in asdict(cfg).items())


_INTEGRAL = TargetIntegral()
SWEEPS: dict[str, Sweep] = {
    "heading": Sweep(
        "heading",
        "heading",
        (
            None,
            *(
                HeadingFollow(s, r)
                for s, r in ((2.0, 0.5), (2.0, 1.0), (3.0, 0.5), (3.0, 1.0), (3.0, 2.0), (2.0, 2.0))
            ),
        ),
        acceptance=False,
    ),
    "damping": Sweep(
        "damping",
        "damping",
        (
            None,
            *(
                TargetDamping(h, v)
                for h, v in (
                    (0.2, 0.0),
                    (0.6, 0.0),
                    (1.0, 0.0),
                    (1.5, 0.0),
                    (2.0, 0.0),
                    (3.0, 0.0),
                    (0.0, 0.3),
                    (1.5, 0.3),
                    (1.5, 0.6),
                    (1.5, 1.0),
                    (1.5, 1.5),
                    (1.5, 2.5),
                )
            ),
            TargetDamping(1.5, 0.0, 4.0),
        ),
        acceptance=True,
    ),
    "integral": Sweep(
        "integral",
        "integral",
        (
            None,
            *(
                replace(_INTEGRAL, gain_per_s=g, error_clip_m=e)
                for g, e in (
                    (0.2, 1.0),
                    (0.3, 1.0),
                    (0.4, 1.0),
                    (0.5, 1.0),
                    (0.3, 2.0),
                    (0.4, 2.0),
                    (0.4, 3.0),
                    (0.5, 2.0),
                )
            ),
            *(
                replace(_INTEGRAL, gain_per_s=0.4, error_clip_m=2.0, still_speed_m_s=s)
                for s in (0.2, 1.0, 1e9)
            ),
        ),
        acceptance=True,
    ),
}


def run_sweep(
    sweep: Sweep,
    vehicle: VehicleParams,
    policy: str | Path | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly every setting of ``sweep``; one row each: ``config``, the setting's fields, ``score``,
    ``crashed``, ``held`` (acceptance successes of 100, when the sweep runs it) and, per tuning
    trajectory, ``[mean |pitch| deg, max error m, mean error m]``."""
    ref = pid_reference(vehicle)
    rows = []
    for cfg in sweep.grid:
        ctl = make_controller("st3m", vehicle, policy=policy, **{sweep.wrapper: cfg})
        row: dict[str, Any] = {"config": sweep.label(cfg), **(asdict(cfg) if cfg is not None else {})}
        if sweep.acceptance:
            row["held"] = hover_acceptance(ctl, vehicle, seed=ACCEPTANCE_SEED)["successes"]
        res = score_on_tuning(ctl, vehicle, ref)
        row["score"], row["crashed"] = res["score"], res["crashed"]
        for name, r in res["per_trajectory"].items():
            row[name] = [r[k] for k in TABLE2_KEYS]
        rows.append(row)
        if progress is not None:
            progress(row)
    return rows


def sweep_record(sweep: Sweep, rows: list[dict[str, Any]], pass_count: int = 95) -> dict[str, Any]:
    """The ``[result]`` table: the lowest score among the settings that pass the acceptance (all, for a
    sweep without it) and fly every tuning trajectory without a crash."""
    ok = [r for r in rows if r["crashed"] == 0 and r.get("held", 100) >= pass_count]
    if not ok:
        raise St3mError(f"no setting of the {sweep.name} sweep passed; nothing to choose")
    best = min(ok, key=lambda r: r["score"])
    rule = "lowest score among settings with no crash"
    if sweep.acceptance:
        rule += f" and >= {pass_count}/100 held"
    return {
        "best": best["config"],
        "best_score": best["score"],
        "rule": rule,
        "measures": f"per trajectory: {', '.join(TABLE2_KEYS)}",
        "trajectories": list(ST3M_TUNING),
    }
