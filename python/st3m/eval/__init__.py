"""Evaluation: batched flights through a trajectory, metrics, the hover acceptance and Fig. 7."""

from st3m.eval.controllers import Controller, FlightState, ST3MController
from st3m.eval.metrics import METRIC_KEYS, flight_metrics, summarize
from st3m.eval.sim import FlightLog, World, fly

__all__ = [
    "Controller",
    "FlightState",
    "ST3MController",
    "FlightLog",
    "World",
    "fly",
    "flight_metrics",
    "summarize",
    "METRIC_KEYS",
]
