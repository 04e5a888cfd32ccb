"""The ground station's live status line (rich) and its loop statistics.

On a terminal one line is redrawn four times a second::

    FLY t=12.3s ARMED | loop 100.0 Hz jitter p99 0.21 ms | link 100 tel/s, rx err 0 crc 0 frm |
    rtt 62 ms +-8 (max 90) | loss up 1.2% down 4.9% | vehicle: 1021 ok 0 crc 0 frm 0 rej |
    pos err 0.42 m | st3m

(the round trip, its jitter and the loss: :mod:`st3m.link.rtt`, measured by the supervisor).

Elsewhere (a pipe, a test) events are printed as lines and the status every
five seconds. Events (link lost, armed, ...) are always printed.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import numpy as np

__all__ = ["LoopStats", "StatusLine"]


class LoopStats:
    """Telemetry inter-arrival times (wall) against the vehicle clock, and per-tick compute."""

    def __init__(self, window: int = 200) -> None:
        self.window = window
        self._arrivals: deque[tuple[float, int]] = deque(maxlen=window)
        self.jitter_us: list[float] = []  # every interval: |d_wall - d_vehicle / speed|
        self.compute_us: dict[str, list[float]] = {
            "decode": [],
            "estimate": [],
            "policy": [],
            "encode": [],
            "total": [],
        }
        # the same ticks' CPU time of this thread (not inflated by preemption on a busy machine):
        # the controller stage, and the whole control tick (estimate + policy + encode)
        self.cpu_us: dict[str, list[float]] = {"policy": [], "control": []}
        self.speed = 1.0

    def arrival(self, wall: float, t_us: int) -> None:
        a = self._arrivals
        if a:
            w_prev, t_prev = a[-1]
            dt_v = ((t_us - t_prev) & 0xFFFFFFFF) * 1e-6
            if len(a) >= 20:
                span_w = wall - a[0][0]
                span_v = ((t_us - a[0][1]) & 0xFFFFFFFF) * 1e-6
                if span_w > 0 and span_v > 0:
                    self.speed = span_v / span_w
            if 0 < dt_v < 1.0:
                self.jitter_us.append(abs((wall - w_prev) - dt_v / self.speed) * 1e6)
        a.append((wall, t_us))

    def tick(self, decode: float, est: float, policy: float, encode: float,
             cpu: tuple[float, float] | None = None) -> None:  # fmt: skip
        """One control tick's wall us per stage; ``cpu``: its CPU us (policy, control) when measured."""
        if cpu is not None:
            self.cpu_us["policy"].append(cpu[0])
            self.cpu_us["control"].append(cpu[1])
        c = self.compute_us
        c["decode"].append(decode)
        c["estimate"].append(est)
        c["policy"].append(policy)
        c["encode"].append(encode)
        c["total"].append(decode + est + policy + encode)

    @property
    def rate_hz(self) -> float:
        a = self._arrivals
        if len(a) < 2 or a[-1][0] <= a[0][0]:
            return 0.0
        return (len(a) - 1) / (a[-1][0] - a[0][0])

    def recent_jitter_p99_ms(self) -> float:
        j = self.jitter_us[-self.window :]
        return float(np.percentile(j, 99)) / 1000 if j else 0.0

    def summary(self, skip: int = 0) -> dict[str, Any]:
        """min/p50/p99/max of jitter, of each compute stage (wall) and of the CPU time (``cpu_*``), us
        (skipping the first ``skip`` samples)."""

        def pct(v: list[float]) -> dict[str, float]:
            x = np.asarray(v[skip:] if len(v) > skip else v, dtype=np.float64)
            if x.size == 0:
                return {"min": float("nan"), "p50": float("nan"), "p99": float("nan"), "max": float("nan"),
                        "n": 0}  # fmt: skip
            return {
                "min": float(x.min()),
                "p50": float(np.percentile(x, 50)),
                "p99": float(np.percentile(x, 99)),
                "max": float(x.max()),
                "n": int(x.size),
            }

        return {"jitter_us": pct(self.jitter_us), **{f"{k}_us": pct(v) for k, v in self.compute_us.items()},
                **{f"cpu_{k}_us": pct(v) for k, v in self.cpu_us.items()}}  # fmt: skip


class StatusLine:
    """Prints events; redraws a status line on a terminal (or every 5 s elsewhere)."""

    def __init__(self, enabled: bool = True, stream=None) -> None:
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = enabled and self.stream.isatty()
        self._live = None
        self._last = 0.0
        self._period = 0.25 if self.tty else 5.0
        if self.tty:
            from rich.console import Console
            from rich.live import Live

            self._console = Console(file=self.stream)
            self._live = Live("", console=self._console, auto_refresh=False, transient=False)
            self._live.start()

    def event(self, msg: str) -> None:
        if not self.enabled:
            return
        if self._live is not None:  # plain text: a message's "[...]" is data, not rich markup
            from rich.text import Text

            self._live.console.print(Text.assemble(("link:", "bold"), " ", msg), highlight=False)
        else:
            print(f"link: {msg}", file=self.stream, flush=True)

    def due(self) -> bool:
        return self.enabled and time.monotonic() - self._last >= self._period

    def show(self, text: str) -> None:
        self._last = time.monotonic()
        if not self.enabled:
            return
        if self._live is not None:
            from rich.text import Text

            self._live.update(Text(text), refresh=True)
        else:
            print(f"link: {text}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
