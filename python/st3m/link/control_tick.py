"""One control period of the flight: a reference played through BalancePath to a discrete-time controller.

:class:`ReferencePlayer` holds the BalancePath schedule being flown (the
trajectory, or the landing) and calls the controller once per TELEMETRY
frame, first catching up the control periods that lost frames skipped.
:func:`checked_command` turns the controller's output into a COMMAND, or
refuses it. Both are pure: the supervisor decides what a refusal means.
"""

from __future__ import annotations

import numpy as np

from st3m.control.interface import Controller, FlightState
from st3m.planning.balancepath import BalancePlanner
from st3m.protocol.messages import Command
from st3m.sim.actions import ActionMap

__all__ = ["CATCH_UP_MAX", "ReferencePlayer", "checked_command"]

CATCH_UP_MAX = 100  # control periods (1 s) a lost-telemetry gap is caught up for; longer: controller reset


def checked_command(cmd: np.ndarray, amap: ActionMap) -> Command | None:
    """(5,) controller output -> a COMMAND, or None if it is not one (size, non-finite, out of range).

    Values within 1e-6 of the vehicle's command range are clipped into it.
    """
    c = np.asarray(cmd, dtype=np.float64).reshape(-1)
    if c.size != 5 or not np.isfinite(c).all():
        return None
    lo, hi = amap.command_low, amap.command_high
    if ((c < lo - 1e-6) | (c > hi + 1e-6)).any():
        return None
    c = np.clip(c, lo, hi)
    return Command((float(c[0]), float(c[1]), float(c[2])), (float(c[3]), float(c[4])))


class ReferencePlayer:
    """``controller`` chasing the targets of ``planner``, whose time 0 is flight time ``t0`` (s)."""

    def __init__(self, controller: Controller, planner: BalancePlanner) -> None:
        self.controller = controller
        self.planner = planner
        self.t0 = 0.0
        self.ctrl_t: float | None = None  # flight time of the controller's last call
        self.caught_up = 0  # control periods run for lost frames, in all

    def restart(self) -> None:
        """A new flight: the schedule from its start at flight time 0, no controller call yet."""
        self.planner.reset()
        self.t0 = 0.0
        self.ctrl_t = None

    def follow(self, planner: BalancePlanner, t0: float) -> None:
        """Fly ``planner`` from flight time ``t0`` on (the controller keeps its state: no target jump)."""
        self.planner = planner
        self.t0 = float(t0)

    def step(self, t: float, state: FlightState) -> tuple[np.ndarray, np.ndarray, bool]:
        """The controller's output at flight time ``t`` (s) -> (command (5,), target (3,) m NED, done)."""
        self._catch_up(t, state)
        tgt, done = self.planner.target(t - self.t0, state.pos[0])
        cmd = np.asarray(self.controller.command(state, tgt[None, :]), dtype=np.float64).reshape(-1)
        self.ctrl_t = t
        return cmd, tgt, bool(done)

    def _catch_up(self, t: float, state: FlightState) -> None:
        """Call the controller for the control periods lost TELEMETRY frames skipped since its last call.

        The controllers are discrete-time at their period ``dt`` (10 ms): each call advances their
        integrators and differences the targets over one period. A lost frame would otherwise make the
        next call see two periods of target motion as one: at 12 m/s, a 24 m/s target velocity kick.
        The skipped periods are therefore run with the newest estimate and the targets of their own
        times, their commands discarded. A gap over ``CATCH_UP_MAX`` periods (1 s: the vehicle's
        failsafe has held it for most of that) resets the controller instead. (A 0.1 s limit reset the
        PID mid-cruise, its feed-forward with it, whenever a loaded machine delayed a few frames.)
        """
        dt = float(self.controller.dt)
        if self.ctrl_t is None or not dt > 0:
            return
        missed = int(round((t - self.ctrl_t) / dt)) - 1
        if missed <= 0:
            return
        if missed > CATCH_UP_MAX:
            self.controller.reset(1)
            return
        self.caught_up += missed
        for j in range(1, missed + 1):
            tgt, _ = self.planner.target(self.ctrl_t + j * dt - self.t0, state.pos[0])
            self.controller.command(state, tgt[None, :])
