"""The link round trips a controller was trained or tuned for, and the largest it holds in each mode.

Every controller carries this in its own files, next to what it was made
from: the PID in the ``[latency]`` table of its gains file
(``control/pid_gains.toml``), the ST3M policy in the ``"latency"`` object of
its ``run_config.json``. Both hold::

    trained_round_trip_ms = [0, 30]      # the command delays of the training / tuning draws
    source = "st3m bench link --sweep-latency ..."   # what measured the figures below
    [latency.holds_round_trip_ms]        # per mode: the largest round trip it flew without a crash
    ground = 30
    "ground+predictor" = 100

The pre-arm check (:mod:`st3m.link.prearm`) refuses a link whose measured
round trip is longer than what the chosen mode holds.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from st3m.errors import St3mError

__all__ = ["LatencyRange", "parse_latency", "latency_from_toml", "latency_from_run_config"]


@dataclass(frozen=True)
class LatencyRange:
    """trained_ms: (low, high) round trip of the training or tuning, ms; holds_ms: (mode, largest
    round trip held, ms) pairs; source: what measured them."""

    trained_ms: tuple[float, float]
    holds_ms: tuple[tuple[str, float], ...]
    source: str = ""

    def holds(self, mode: str) -> float | None:
        """The largest round trip (ms) ``mode`` holds; None when nothing was measured for it."""
        return dict(self.holds_ms).get(mode)

    def best_mode(self) -> tuple[str, float] | None:
        """The mode that holds the longest round trip."""
        return max(self.holds_ms, key=lambda m: m[1]) if self.holds_ms else None


def parse_latency(table: Any, where: str) -> LatencyRange:
    """A ``latency`` table (module docstring) -> :class:`LatencyRange`; a malformed one is refused."""
    if not isinstance(table, dict):
        raise St3mError(f"{where}: the latency table must be a table/object (see st3m.control.latency)")
    tr = table.get("trained_round_trip_ms")
    ok = isinstance(tr, list) and len(tr) == 2 and all(isinstance(x, (int, float)) for x in tr)
    if not ok or not (0 <= tr[0] <= tr[1]):
        raise St3mError(f"{where}: latency trained_round_trip_ms must be [low, high] ms, 0 <= low <= high")
    holds = table.get("holds_round_trip_ms", {})
    if not isinstance(holds, dict):
        raise St3mError(f"{where}: latency holds_round_trip_ms must map a mode to ms")
    pairs = []
    for mode, v in holds.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise St3mError(f"{where}: latency holds_round_trip_ms.{mode} must be a number of ms >= 0")
        pairs.append((str(mode), float(v)))
    return LatencyRange((float(tr[0]), float(tr[1])), tuple(pairs), str(table.get("source", "")))


def latency_from_toml(path: str | Path) -> LatencyRange | None:
    """The ``[latency]`` table of a gains file (None when it has none)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise St3mError(f"{p}: cannot read its latency table: {exc}") from None
    return parse_latency(data["latency"], str(p)) if "latency" in data else None


def latency_from_run_config(policy: str | Path) -> LatencyRange | None:
    """The ``"latency"`` object of the run config beside ``policy`` (None: no file or no key).

    The run config of ``NAME_policy.onnx`` is ``NAME_run_config.json`` (the package's
    ``track_policy.onnx``), else ``run_config.json`` (an export folder, the ST3M policy).
    """
    policy = Path(policy)
    prefix = policy.name[: -len("policy.onnx")] if policy.name.endswith("_policy.onnx") else ""
    p = policy.with_name(f"{prefix}run_config.json")
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise St3mError(f"{p}: cannot read its latency object: {exc}") from None
    return parse_latency(data["latency"], str(p)) if isinstance(data, dict) and "latency" in data else None
