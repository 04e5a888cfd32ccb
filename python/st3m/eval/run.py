"""``st3m eval`` as a library call: build the controllers, fly them, compute the metrics."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from st3m.control.heading import DEFAULT_HEADING, HeadingFollow
from st3m.control.target_damping import DEFAULT_DAMPING, TargetDamping
from st3m.control.target_integral import DEFAULT_INTEGRAL, TargetIntegral
from st3m.errors import St3mError, St3mWarning
from st3m.eval.controllers import Controller, ST3MController
from st3m.eval.metrics import flight_metrics, summarize
from st3m.eval.sim import FlightLog, fly
from st3m.paths import SHIPPED_POLICY
from st3m.planning.balancepath import config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim.params import VehicleParams

__all__ = ["make_controller", "evaluate", "DEFAULT_POLICY"]

DEFAULT_POLICY = SHIPPED_POLICY  # package data: the installed policy, wherever st3m is run from


def make_controller(
    name: str,
    vehicle: VehicleParams,
    policy: str | Path | None = None,
    gains: str | Path | None = None,
    integral: TargetIntegral | None = DEFAULT_INTEGRAL,
    heading: HeadingFollow | None = DEFAULT_HEADING,
    damping: TargetDamping | None = DEFAULT_DAMPING,
) -> Controller:
    """``"pid"`` (gains from the committed file or ``gains``) or ``"st3m"`` (ONNX ``policy``, with
    the target integrator ``integral``, the velocity damping ``damping`` and the heading follow
    ``heading``; None turns any of them off)."""
    if name == "pid":
        from st3m.control.pid import DualLoopPID, load_gains

        g, _ = load_gains(gains)
        return DualLoopPID(vehicle, g)
    if name == "st3m":
        p = Path(policy) if policy is not None else DEFAULT_POLICY
        if not p.is_file():
            raise St3mError(
                f"no ST3M policy at {p}: train one (`st3m train`) and export it (`st3m export`), "
                "pass --policy FILE, or evaluate the baseline alone with --controller pid"
            )
        from st3m.control.onnx_policy import OnnxPolicy

        why = OnnxPolicy(p).vehicle_mismatch(vehicle)  # warn, not refuse: a tweaked file may be meant
        if why:
            warnings.warn(why, St3mWarning, stacklevel=2)
        return ST3MController.from_onnx(vehicle, p, integral=integral, heading=heading, damping=damping)
    raise St3mError(f"unknown controller {name!r}; use st3m, pid or both")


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
) -> tuple[dict[str, Any], list[FlightLog]]:
    """Fly each controller with ``seeds`` vehicles; returns ``({name: summary + per_seed}, logs)``.

    BalancePath uses its defaults, ``K_m`` when given, and ``lead_s`` when
    given, else the controller's own ``planner_lead_s`` (the PID: 0), else
    the BalancePath default.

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
                      balance=cfg, progress=tick)  # fmt: skip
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
