"""Evaluation: batched flights through a trajectory, the Table II run, the hover acceptance and Fig. 7.

The controllers it flies live in :mod:`st3m.control`; the flight records and
metrics it computes in :mod:`st3m.flight`.
"""

from st3m.eval.run import evaluate
from st3m.eval.sim import fly

__all__ = ["evaluate", "fly"]
