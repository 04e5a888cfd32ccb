"""The supervisor's vocabulary: its phases, the operator's inputs, what it outputs, and its options.

:class:`st3m.link.supervisor.Supervisor` takes these in and gives them out;
the shell (:mod:`st3m.link.loop`) sends the :class:`Frame` s, shows the
:class:`Event` s and writes the records of an :class:`Output`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

from st3m.link.landing import LandConfig
from st3m.link.prearm import PrearmLimits
from st3m.link.prearm_nav import NavLimits
from st3m.protocol.messages import Message, VehicleState

__all__ = ["Phase", "Operator", "Frame", "Event", "Output", "SupervisorConfig", "state_name"]


class Phase(enum.Enum):
    WAIT = "wait"  # pre-arm checks
    CONFIRM = "confirm"  # asking the operator
    ARM = "arm"  # ARM(1) until ARMED
    FLY = "fly"  # the trajectory
    HOLD = "hold"  # at the last point of a trajectory that ends in the air
    LAND = "land"  # the controlled landing
    DISARM = "disarm"  # ARM(0) until DISARMED
    WATCH = "watch"  # no commands; watching the vehicle (failsafe or after a kill)
    DONE = "done"


class Operator(enum.Enum):
    INTERRUPT = "interrupt"  # Ctrl-C or SIGTERM
    LAND = "land"
    KILL = "kill"  # the emergency motor stop
    CONFIRM_YES = "yes"
    CONFIRM_NO = "no"


def state_name(state: int | None) -> str:
    """A TELEMETRY state byte's name (``?`` for none, ``STATE n`` for an unknown value)."""
    if state is None:
        return "?"
    try:
        return VehicleState(state).name
    except ValueError:
        return f"STATE {state}"


@dataclass(frozen=True)
class Frame:
    seq: int
    msg: Message
    why: str | None  # logged as a "cmd" record when set (control commands are in the tick record)


@dataclass(frozen=True)
class Event:
    what: str
    msg: str


@dataclass
class Output:
    """What one input leads to; the shell sends ``frames``, shows ``events``, logs ``records``."""

    frames: list[Frame] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    records: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    done: str | None = None  # the run is over, for this reason
    error: str | None = None  # ... and ends with this error (St3mError in the shell)
    ask: bool = False  # start the arm prompt (its answer comes back as CONFIRM_YES / CONFIRM_NO)

    def extend(self, other: Output) -> Output:
        self.frames += other.frames
        self.events += other.events
        self.records += other.records
        self.done = self.done or other.done
        self.error = self.error or other.error
        self.ask = self.ask or other.ask
        return self


@dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor's options (times in the names' units; ``_s`` wall unless said)."""

    yes: bool = False  # arm without asking
    healthy_frames: int = 20  # pre-arm checks pass this many TELEMETRY frames in a row
    arm_timeout_frames: int = 300  # give up arming after 3 s of telemetry
    tail_s: float = 15.0  # flight time after the planned path's end (as st3m eval), then land
    finish_hold_s: float = 1.0  # keep flying this long after the finish condition
    max_resends: int = 3
    max_flight_s: float | None = None  # benchmarks: stop commanding and end after this much flight time
    attitude: str = "aided"
    kill_on_interrupt: bool = False  # Ctrl-C stops the motors (the vehicle falls) instead of landing
    land_at_end: bool | None = None  # a trajectory ending in the air: land (True) or hold; None: = yes
    prearm: PrearmLimits = field(default_factory=PrearmLimits)
    landing: LandConfig = field(default_factory=LandConfig)
    position_source: str = "the position source"
    nav: NavLimits = field(default_factory=NavLimits)  # pre-arm limits of the navigation filter (aided)
