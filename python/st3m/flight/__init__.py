"""Shared flight records: the flight log, its metrics, what counts as a crash, the evaluation world;
the log's exports (:mod:`st3m.flight.logexport`: CSV, MCAP), the whole-flight plot (:mod:`st3m.flight.plot`).

Above the parts (``control``, ``planning``, ``envs``, ``sim``) and below the
applications (``eval``, ``train``, ``export``, ``link``, ``simdevice``), so the
evaluation and the ground station judge a flight by the same code.
"""

from st3m.flight.crash import CRASH_IMPACT_M_S, CRASH_REASONS, crash_check, crash_codes
from st3m.flight.log import FlightLog
from st3m.flight.metrics import METRIC_KEYS, flight_metrics, summarize
from st3m.flight.world import DT, N_SUB, World

__all__ = [
    "CRASH_IMPACT_M_S",
    "CRASH_REASONS",
    "crash_check",
    "crash_codes",
    "FlightLog",
    "METRIC_KEYS",
    "flight_metrics",
    "summarize",
    "DT",
    "N_SUB",
    "World",
]
