"""``st3m eval`` as a library call: fly the controllers, compute the metrics."""

from __future__ import annotations

from typing import Any

from st3m.control.interface import Controller
from st3m.control.st3m_controller import ST3MController
from st3m.errors import St3mError
from st3m.eval.sim import fly
from st3m.flight.log import FlightLog
from st3m.flight.metrics import flight_metrics, summarize
from st3m.planning.balancepath import config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim.params import VehicleParams

__all__ = ["evaluate"]


def evaluate(
    controllers: list[Controller],
    trajectory: Trajectory,
    vehicle: VehicleParams,
    seeds: int = 5,
    randomize: bool = False,
    seed: int = 0,
    K_m: float | None = None,
    lead_s: float | None = None,
) -> tuple[dict[str, Any], list[FlightLog]]:
    """Fly each controller with ``seeds`` vehicles; returns ``({name: summary + per_seed}, logs)``.

    BalancePath uses ``K_m`` and ``lead_s`` when given, else the controller's own
    :class:`~st3m.planning.balancepath.PlannerSettings` (the PID: lead 0), else its defaults.
    """
    if seeds < 1:
        raise St3mError("--seeds must be >= 1")
    results: dict[str, Any] = {}
    logs = []
    for c in controllers:
        cfg = config_for(c, K_m=K_m, lead_s=lead_s)
        log = fly(c, trajectory, vehicle, n=seeds, randomize=randomize, seed=seed, balance=cfg)
        per = flight_metrics(log)
        res = summarize(per)
        res["per_seed"] = per
        res["balancepath"] = {"K_m": cfg.K_m, "lead_s": cfg.lead_s, "eps1_m_s": cfg.eps1_m_s,
                              "eps2_rad_s": cfg.eps2_rad_s}  # fmt: skip
        if isinstance(c, ST3MController):  # what wraps the policy: parameters, or None when off
            res.update(c.record())
        results[c.name] = res
        logs.append(log)
    return results, logs
