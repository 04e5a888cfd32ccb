"""``st3m eval`` as a library call: fly the controllers, compute the metrics."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.control.st3m_controller import ST3MController
from st3m.errors import St3mError
from st3m.eval.sim import fly
from st3m.flight.log import FlightLog
from st3m.flight.metrics import flight_metrics, summarize
from st3m.planning.balancepath import config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim.params import VehicleParams
from st3m.sim.randomization import Randomization

__all__ = ["evaluate", "EVAL_CHUNK", "chunk_seed"]


EVAL_CHUNK = 100  # vehicles flown at once; more seeds are flown in chunks of this many


def chunk_seed(seed: int, j: int) -> int:
    """The randomisation seed of chunk ``j`` of an evaluation with base ``seed``: ``seed`` itself for
    the first chunk (so up to :data:`EVAL_CHUNK` seeds fly exactly as one batch did), an independent
    stream for each later one."""
    return seed if j == 0 else int(np.random.SeedSequence([seed, j]).generate_state(1)[0])


def evaluate(
    controllers: list[Controller],
    trajectory: Trajectory,
    vehicle: VehicleParams,
    seeds: int = 5,
    randomize: bool = False,
    seed: int = 0,
    K_m: float | None = None,
    lead_s: float | None = None,
    progress: Callable[[float, int], None] | None = None,
    on_flight: Callable[[FlightLog, int], None] | None = None,
    randomization: Randomization | None = None,
) -> tuple[dict[str, Any], list[FlightLog]]:
    """Fly each controller with ``seeds`` vehicles; returns ``({name: summary + per_seed}, logs)``.

    BalancePath uses ``K_m`` and ``lead_s`` when given, else the controller's own
    :class:`~st3m.planning.balancepath.PlannerSettings` (the PID: lead 0), else its defaults.

    The vehicles fly in chunks of :data:`EVAL_CHUNK` (seeded by :func:`chunk_seed`), so memory stays
    that of one chunk's time series however many seeds: only the per-seed metrics are kept, and
    ``logs`` holds each controller's first chunk (its seed 0 is what the figures plot).
    ``on_flight(log, first)``, when given, receives every chunk's log and the index of its first seed
    (``st3m eval --log`` writes them). ``progress(done, total)`` is told the seeds flown so far
    (fractional within a chunk) out of ``len(controllers) * seeds``.
    """
    if seeds < 1:
        raise St3mError("--seeds must be >= 1")
    results: dict[str, Any] = {}
    logs = []
    total = len(controllers) * seeds
    for ci, c in enumerate(controllers):
        cfg = config_for(c, K_m=K_m, lead_s=lead_s)
        per: list[dict[str, Any]] = []
        for j, first in enumerate(range(0, seeds, EVAL_CHUNK)):
            n = min(EVAL_CHUNK, seeds - first)
            base = ci * seeds + first

            def tick(k: int, steps: int, base: int = base, n: int = n) -> None:
                if progress is not None:
                    progress(base + n * k / steps, total)

            log = fly(c, trajectory, vehicle, n=n, randomize=randomize, seed=chunk_seed(seed, j),
                      balance=cfg, progress=tick, randomization=randomization)  # fmt: skip
            per.extend(flight_metrics(log))
            if on_flight is not None:
                on_flight(log, first)
            if j == 0:
                logs.append(log)
        res = summarize(per)
        res["per_seed"] = per
        res["balancepath"] = {"K_m": cfg.K_m, "lead_s": cfg.lead_s, "eps1_m_s": cfg.eps1_m_s,
                              "eps2_rad_s": cfg.eps2_rad_s}  # fmt: skip
        if isinstance(c, ST3MController):  # what wraps the policy: parameters, or None when off
            res.update(c.record())
        results[c.name] = res
    return results, logs
