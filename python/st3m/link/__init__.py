"""The ground station ``st3m link``: telemetry in, estimate, BalancePath, policy, COMMAND out.

:mod:`st3m.link.supervisor` decides (typed phases, pre-arm checks, stop semantics);
:mod:`st3m.link.loop` is its I/O shell (port, reconnect, prompt, status line).
"""

from st3m.link.estimator import Estimate, estimate, u32_diff_us
from st3m.link.landing import LandConfig, landing_trajectory
from st3m.link.log import LogWriter, read_log, to_flight_log
from st3m.link.loop import GroundStation, LinkConfig, LinkResult
from st3m.link.port import LinkPort, PortLost
from st3m.link.position import PositionSample, UdpPositionSource, open_position_source, parse_sample
from st3m.link.prearm import PrearmLimits, Refusal, prearm_reasons
from st3m.link.status import LoopStats, StatusLine
from st3m.link.supervisor import Operator, Output, Phase, Supervisor, SupervisorConfig

__all__ = [
    "GroundStation",
    "LinkConfig",
    "LinkResult",
    "LinkPort",
    "PortLost",
    "Estimate",
    "estimate",
    "u32_diff_us",
    "PositionSample",
    "UdpPositionSource",
    "open_position_source",
    "parse_sample",
    "LogWriter",
    "read_log",
    "to_flight_log",
    "LoopStats",
    "StatusLine",
    "PrearmLimits",
    "Refusal",
    "prearm_reasons",
    "LandConfig",
    "landing_trajectory",
    "Operator",
    "Output",
    "Phase",
    "Supervisor",
    "SupervisorConfig",
]
