"""The link's round trip, its jitter and its loss, measured from the frames the ground station sees.

The round trip of COMMAND ``s`` is measured on the vehicle's clock: from the
TELEMETRY instant the command answers (the state it was computed from) to
the instant of the first TELEMETRY whose ``last_cmd_seq`` is ``s`` (the first
state that shows it applied). That is the delay the control loop lives with,
whatever the speed of the simulation or the wall clock: downlink + ground
compute + uplink, rounded up to the next telemetry period (10 ms at 100 Hz).

* sequence numbers are u16 and wrap; a command is remembered until
  ``max_age_us`` of vehicle time, then forgotten;
* a TELEMETRY that repeats an acknowledgment (no new command arrived) or
  acknowledges a seq we did not send (an ARM frame, another ground station)
  gives no sample;
* a command never acknowledged itself was lost, rejected, or overtaken by a
  later one applied in the same telemetry period: it counts in ``unacked``;
* uplink loss is the vehicle's count of good frames (STATUS ``frames_ok``)
  against the frames sent (to within the frames in flight);
* downlink loss is counted from the seq gaps of the vehicle's frames
  (TELEMETRY and STATUS share one counter; wrap-aware, duplicates and old
  frames ignored).

Figures over the last ``window`` samples: the median round trip, its jitter
(the standard deviation) and the largest. Pure: times are arguments.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np

__all__ = ["RttMeter", "RttFigures", "seq_diff16"]


def seq_diff16(a: int, b: int) -> int:
    """Signed ``a - b`` of two wrapping u16 sequence numbers."""
    d = (a - b) & 0xFFFF
    return d - 0x10000 if d >= 0x8000 else d


def _u32_diff(a: int, b: int) -> int:
    d = (a - b) & 0xFFFFFFFF
    return d - (1 << 32) if d >= (1 << 31) else d


@dataclass(frozen=True)
class RttFigures:
    """The meter's figures: round trip median, jitter (std) and max over the window, ms; losses as shares."""

    rtt_ms: float  # nan: no sample yet
    jitter_ms: float
    max_ms: float
    samples: int  # round-trip samples in all
    unacked: float  # share of the commands sent that were never acknowledged themselves
    down_loss: float  # share of TELEMETRY frames missing (seq gaps)
    up_loss: float = 0.0  # share of the frames sent the vehicle did not receive intact (STATUS)

    def text(self) -> str:
        """The status line's part: ``rtt 62 ms +-8 (max 90) | loss up 1.2% down 4.9%``."""
        loss = f"loss up {100 * self.up_loss:.1f}% down {100 * self.down_loss:.1f}%"
        if math.isnan(self.rtt_ms):
            return f"rtt -- | {loss}"
        return f"rtt {self.rtt_ms:.0f} ms +-{self.jitter_ms:.0f} (max {self.max_ms:.0f}) | {loss}"

    def record(self) -> dict[str, float | int]:
        """For the flight log (``link`` records and the ``end`` record)."""
        return {
            "rtt_ms": self.rtt_ms,
            "rtt_jitter_ms": self.jitter_ms,
            "rtt_max_ms": self.max_ms,
            "rtt_samples": self.samples,
            "unacked": self.unacked,
            "up_loss": self.up_loss,
            "down_loss": self.down_loss,
        }


class RttMeter:
    """Round-trip meter (see the module docstring).

    window: samples the figures are taken over; max_age_us: how long (vehicle clock) a
    sent command waits for its acknowledgment; max_pending: commands remembered at most.
    """

    def __init__(self, window: int = 200, max_age_us: int = 2_000_000, max_pending: int = 1024) -> None:
        self.window = window
        self.max_age_us = max_age_us
        self.max_pending = max_pending
        self._pending: OrderedDict[int, int] = OrderedDict()  # seq -> t_us of the telemetry it answers
        self._samples: deque[int] = deque(maxlen=window)
        self.samples = 0
        self.sent_n = 0
        self.acked = 0
        self.expired = 0
        self._last_tel_seq: int | None = None
        self.tel_frames = 0
        self.tel_missing = 0
        self.frames_out = 0  # every frame sent (COMMAND, ARM)
        self._up: tuple[int, int] | None = None  # (vehicle frames_ok, frames_out) at the first STATUS
        self.up_loss = 0.0

    def frame_out(self) -> None:
        """Any frame was sent to the vehicle."""
        self.frames_out += 1

    def status(self, frames_ok: int) -> None:
        """A STATUS frame: the vehicle's count of good frames gives the uplink loss since the first one."""
        if self._up is None:
            self._up = (frames_ok, self.frames_out)
            return
        sent = self.frames_out - self._up[1]
        got = frames_ok - self._up[0]
        if sent > 0:
            self.up_loss = min(1.0, max(0.0, 1.0 - got / sent))

    def sent(self, seq: int, answers_t_us: int) -> None:
        """COMMAND ``seq`` was sent in answer to the TELEMETRY of vehicle time ``answers_t_us``."""
        s = seq & 0xFFFF
        if s in self._pending:  # 65536 sends ago: long forgotten
            del self._pending[s]
            self.expired += 1
        self._pending[s] = answers_t_us & 0xFFFFFFFF
        self.sent_n += 1
        while len(self._pending) > self.max_pending:
            self._pending.popitem(last=False)
            self.expired += 1

    def downlink(self, seq: int) -> None:
        """Any other valid frame from the vehicle (STATUS): its seq shares the counter with TELEMETRY's."""
        self._count_downlink(seq & 0xFFFF)

    def telemetry(self, tel_seq: int, t_us: int, last_cmd_seq: int) -> int | None:
        """A TELEMETRY frame: returns the new round-trip sample (us) if it acknowledges a pending command."""
        self._count_downlink(tel_seq & 0xFFFF)
        self._expire(t_us)
        t0 = self._pending.pop(last_cmd_seq & 0xFFFF, None)
        if t0 is None:
            return None
        rtt = _u32_diff(t_us, t0)
        if rtt < 0:  # a telemetry older than the command's: not an acknowledgment of it
            return None
        self.acked += 1
        self.samples += 1
        self._samples.append(rtt)
        # commands sent before it can no longer be acknowledged (the vehicle applies them in order)
        while self._pending:
            s, t = next(iter(self._pending.items()))
            if _u32_diff(t, t0) > 0 or s == (last_cmd_seq & 0xFFFF):
                break
            self._pending.popitem(last=False)
            self.expired += 1
        return rtt

    def _expire(self, t_us: int) -> None:
        while self._pending:
            s, t = next(iter(self._pending.items()))
            if _u32_diff(t_us, t) <= self.max_age_us:
                break
            self._pending.popitem(last=False)
            self.expired += 1

    def _count_downlink(self, s: int) -> None:
        last = self._last_tel_seq
        if last is None:
            self._last_tel_seq = s
            self.tel_frames = 1
            return
        d = seq_diff16(s, last)
        if d <= 0:  # a duplicate or an old frame
            return
        if d > 1000:  # the device restarted its counter, or a long cut: do not count it as loss
            d = 1
        self.tel_frames += d
        self.tel_missing += d - 1
        self._last_tel_seq = s

    def figures(self) -> RttFigures:
        """The current figures (see :class:`RttFigures`)."""
        x = np.asarray(self._samples, dtype=np.float64) / 1000.0
        done = self.acked + self.expired
        unacked = self.expired / done if done else 0.0
        down = self.tel_missing / self.tel_frames if self.tel_frames else 0.0
        if x.size == 0:
            return RttFigures(math.nan, math.nan, math.nan, 0, unacked, down, self.up_loss)
        med = float(np.median(x))
        return RttFigures(med, float(x.std()), float(x.max()), self.samples, unacked, down, self.up_loss)

    def horizon_us(self) -> int | None:
        """The round trip to predict over: the median of the window (None: no sample yet)."""
        if not self._samples:
            return None
        return int(np.median(np.asarray(self._samples)))
