"""Flight metrics (the paper's Table II and more): a pure function over a recorded flight.

Per vehicle, over the reference window ``0 <= t <= ref_duration`` (and only
up to a crash):

=====================  ==========================================================  =====
key                    meaning                                                      unit
=====================  ==========================================================  =====
pitch_mean_abs_deg     mean |pitch|                                                 deg
pitch_max_abs_deg      max |pitch|                                                  deg
pos_err_mean_m         mean |p(t) - T(t)|, distance to the reference at the same t  m
pos_err_max_m          max of the same                                              m
rate_rms_rad_s         sqrt(mean |omega|^2), body rates: the vibration              rad/s
time_to_finish_s       first t when the planner is done and the vehicle is within   s
                       ``FINISH_RADIUS_M`` of the end at under ``FINISH_SPEED_M_S``
                       (None if never within the flight)
crashed                inverted, ground impact > 2 m/s, or non-finite state         bool
=====================  ==========================================================  =====

:func:`summarize` aggregates seeds: the mean of each number over the seeds
(``time_to_finish_s`` over the seeds that finished), ``crashed`` true if any
crashed, plus ``n_seeds``, ``n_crashed`` and ``n_finished``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from st3m.flight.log import FlightLog

__all__ = ["flight_metrics", "summarize", "METRIC_KEYS", "FINISH_RADIUS_M", "FINISH_SPEED_M_S"]

FINISH_RADIUS_M = 0.5
FINISH_SPEED_M_S = 0.5
METRIC_KEYS = (
    "pitch_mean_abs_deg",
    "pitch_max_abs_deg",
    "pos_err_mean_m",
    "pos_err_max_m",
    "rate_rms_rad_s",
    "time_to_finish_s",
    "crashed",
)


def flight_metrics(log: FlightLog) -> list[dict[str, Any]]:
    """One dict per vehicle with :data:`METRIC_KEYS`."""
    n = log.pos.shape[1]
    in_window = log.t <= log.ref_duration + 1e-9
    err = np.linalg.norm(log.pos - log.ref[:, None, :], axis=2)  # (T, N)
    end_d = np.linalg.norm(log.pos - log.ref_end[None, None, :], axis=2)
    speed = np.linalg.norm(log.vel, axis=2)
    out = []
    for i in range(n):
        c = int(log.crash_step[i])
        alive = np.ones(log.t.shape, dtype=bool) if c < 0 else np.arange(log.t.size) < c
        w = in_window & alive
        if not w.any():
            w = alive if alive.any() else np.zeros_like(alive)
            w[0] = True
        pitch = np.abs(np.degrees(log.euler[w, i, 1]))
        rates = log.omega[w, i, :]
        fin = (
            log.planner_done[:, i]
            & (end_d[:, i] <= FINISH_RADIUS_M)
            & (speed[:, i] <= FINISH_SPEED_M_S)
            & alive
        )
        out.append(
            {
                "pitch_mean_abs_deg": float(np.mean(pitch)),
                "pitch_max_abs_deg": float(np.max(pitch)),
                "pos_err_mean_m": float(np.mean(err[w, i])),
                "pos_err_max_m": float(np.max(err[w, i])),
                "rate_rms_rad_s": float(np.sqrt(np.mean(np.sum(rates * rates, axis=1)))),
                "time_to_finish_s": float(log.t[np.argmax(fin)]) if fin.any() else None,
                "crashed": c >= 0,
            }
        )
    return out


def summarize(per_vehicle: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate over seeds (see the module docstring)."""
    res: dict[str, Any] = {}
    for k in METRIC_KEYS[:5]:
        res[k] = float(np.mean([m[k] for m in per_vehicle]))
    tf = [m["time_to_finish_s"] for m in per_vehicle if m["time_to_finish_s"] is not None]
    res["time_to_finish_s"] = float(np.mean(tf)) if tf else None
    res["crashed"] = any(m["crashed"] for m in per_vehicle)
    res["n_seeds"] = len(per_vehicle)
    res["n_crashed"] = int(sum(m["crashed"] for m in per_vehicle))
    res["n_finished"] = len(tf)
    for k, v in res.items():
        if isinstance(v, float) and not math.isfinite(v):
            res[k] = None
    return res
