"""What every controller provides: the typed interface the evaluation, the ground station and the
tuners fly.

A controller turns the vehicle state a flight sees (true or estimated) and the
hover targets BalancePath gives into actuator commands, for N vehicles at once.
It declares its name (the flight record's), the control period it is called
at and the BalancePath settings it is flown with, so no caller has to probe
for them. :class:`st3m.control.pid.DualLoopPID` and
:class:`st3m.control.st3m_controller.ST3MController` implement it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from st3m.planning.balancepath import PlannerSettings
from st3m.sim.plant import FlightState

__all__ = ["Controller", "FlightState", "PlannerSettings"]


class Controller(Protocol):
    """A batched controller.

    Attributes:
        name: the name flight records and tables use (``"pid"``, ``"st3m"``).
        dt: the control period the controller is called at, s (100 Hz: 0.01).
        planner: the BalancePath K and lead it is flown with
            (:class:`~st3m.planning.balancepath.PlannerSettings`; None fields keep the default).
    """

    name: str
    dt: float
    planner: PlannerSettings

    def reset(self, n: int) -> None:
        """Start a flight of ``n`` vehicles (clears integrators and the previous command)."""
        ...

    def command(self, state: FlightState, targets: np.ndarray) -> np.ndarray:
        """``state`` arrays (N, ...) and ``targets`` (N, 3) m NED -> (N, 5) commands in the
        ActionMap's command units (throttle 0..1 x3, tilt rad x2)."""
        ...
