"""Replay a recorded state sequence through the ground station's control tick, off line.

The supervisor's control stage (:class:`st3m.link.control_tick.ReferencePlayer`: BalancePath's
target, then the controller) is a pure function of the flight times and the estimated states it is
given. :func:`replay_commands` feeds it a recorded sequence (a flight log's ``tick`` records) exactly
as the supervisor does, with the same trajectory (a climb in front when it starts in the air) and
the controller's own BalancePath settings. It answers two questions without a sim-device or a
real-time clock: does a change to the hot path give the same commands (tests/test_tick_replay.py),
and how much CPU does one tick cost (each call is timed with the thread's CPU clock).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from st3m.control.interface import Controller
from st3m.errors import St3mError
from st3m.link.control_tick import ReferencePlayer
from st3m.link.landing import with_takeoff
from st3m.planning.balancepath import BalancePlanner, config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim.plant import FlightState

__all__ = ["RecordedTicks", "load_ticks", "replay_commands"]


class RecordedTicks:
    """A recorded control sequence: flight times ``t`` (K,) s and the states the controller saw,
    ``pos`` (K, 3) m NED, ``vel_body`` (K, 3) m/s, ``quat`` (K, 4) wxyz, ``omega`` (K, 3) rad/s."""

    def __init__(self, t: np.ndarray, pos: np.ndarray, vel_body: np.ndarray, quat: np.ndarray,
                 omega: np.ndarray) -> None:  # fmt: skip
        self.t = np.asarray(t, dtype=np.float64)
        self.pos = np.asarray(pos, dtype=np.float64)
        self.vel_body = np.asarray(vel_body, dtype=np.float64)
        self.quat = np.asarray(quat, dtype=np.float64)
        self.omega = np.asarray(omega, dtype=np.float64)
        k = self.t.shape[0]
        shapes = {"pos": 3, "vel_body": 3, "quat": 4, "omega": 3}
        for name, w in shapes.items():
            if getattr(self, name).shape != (k, w):
                raise St3mError(
                    f"recorded ticks: {name} has shape {getattr(self, name).shape}, expected ({k}, {w})"
                )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def state(self, i: int) -> FlightState:
        """The state of tick ``i`` as the supervisor hands it to the controller (arrays (1, ...))."""
        s = slice(i, i + 1)
        return FlightState(self.pos[s], self.vel_body[s], self.quat[s], self.omega[s])


def load_ticks(log: str | Path, phase: str = "fly") -> RecordedTicks:
    """The ``tick`` records of a ``st3m link`` JSONL log that were flown in ``phase`` (default FLY)."""
    rows = []
    with open(log) as f:
        for line in f:
            if '"k":"tick"' not in line and '"k": "tick"' not in line:
                continue
            r = json.loads(line)
            if r.get("phase") == phase and r.get("cmd") is not None:
                rows.append(r)
    if not rows:
        raise St3mError(f"{log} holds no commanded tick records in phase {phase!r}; is it a `st3m link` log?")
    col = lambda k: np.array([r[k] for r in rows], dtype=np.float64)  # noqa: E731
    return RecordedTicks(col("t"), col("pos"), col("vel_body"), col("quat"), col("omega"))


def replay_commands(
    controller: Controller, trajectory: Trajectory, ticks: RecordedTicks
) -> tuple[np.ndarray, np.ndarray]:
    """Play ``ticks`` through a fresh control stage -> (commands (K, 5), CPU time of each tick (K,) us).

    The stage is the supervisor's: ``controller`` (reset for one vehicle) chasing BalancePath's
    targets on ``trajectory`` (with the climb in front when it starts in the air), with the
    controller's own planner settings; lost ticks are caught up as in flight.
    """
    planner = BalancePlanner.plan(with_takeoff(trajectory), config_for(controller))
    player = ReferencePlayer(controller, planner)
    controller.reset(1)
    player.restart()
    cmds = np.empty((len(ticks), 5))
    cpu_us = np.empty(len(ticks))
    clock = time.thread_time_ns
    for i in range(len(ticks)):
        state = ticks.state(i)
        c0 = clock()
        cmd, _, _ = player.step(float(ticks.t[i]), state)
        cpu_us[i] = (clock() - c0) / 1000
        cmds[i] = cmd
    return cmds, cpu_us
