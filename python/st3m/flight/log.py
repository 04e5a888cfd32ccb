"""The record of a batched flight (:class:`FlightLog`): what the metrics, the plots and the logs share.

The evaluation (:func:`st3m.eval.sim.fly`) fills one as it flies; the ground
station's JSON-lines log is turned back into one
(:func:`st3m.link.log.to_flight_log`), so ``st3m plot`` and the metrics are
the same for a simulated and a flown flight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FlightLog"]


@dataclass
class FlightLog:
    """Recorded flights. T samples (after each step), N vehicles."""

    controller: str
    trajectory: str
    t: np.ndarray  # (T,) s
    pos: np.ndarray  # (T, N, 3) m NED, true
    vel: np.ndarray  # (T, N, 3) m/s NED, true
    euler: np.ndarray  # (T, N, 3) rad (roll, pitch, yaw), true
    omega: np.ndarray  # (T, N, 3) rad/s, true body rates
    target: np.ndarray  # (T, N, 3) m NED, the hover targets the controller chased
    ref: np.ndarray  # (T, 3) m NED, the reference trajectory at t
    command: np.ndarray  # (T, N, 5)
    planner_done: np.ndarray  # (T, N) bool
    crash_step: np.ndarray  # (N,) first crashed sample index, -1 if none
    crash_reason: list[str] = field(default_factory=list)
    ref_duration: float = 0.0  # s, the reference's duration (the metrics window)
    ref_end: np.ndarray = field(default_factory=lambda: np.zeros(3))
    landed_step: np.ndarray | None = None  # (N,) step the land detector disarmed each at, -1 never; None: off
