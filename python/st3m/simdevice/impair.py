"""Link impairments of the sim-device: latency with jitter, frame drops (independent and in
bursts), byte corruption and a cut.

Each direction of the link is a :class:`Channel`. Bytes are split into frames
at the 0x00 delimiter (a frame is its COBS run plus the delimiter); each frame
is lost in a burst (the two-state chain of :mod:`st3m.simdevice.radio`, mean
loss ``burst_loss``, mean burst ``burst_len`` frames) or dropped on its own
with probability ``drop``, then each of its bytes is corrupted (XOR with a
random non-zero byte) with probability ``corrupt``, and what is left is
delivered ``latency_us`` plus an exponential jitter of mean ``jitter_us`` of
simulation time later, never before the frame in front of it (a FIFO). A cut is not done
here: the device closes its ports for the cut (the port vanishes, as when a
Bluetooth link drops) and :meth:`Channel.clear` loses the bytes in flight.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError
from st3m.simdevice.radio import BurstState, GilbertElliott, Jitter, delivery_time

__all__ = ["Impairments", "Channel", "FrameFate"]

_PENDING_MAX = 96  # a run longer than the longest frame (75, authenticated TELEMETRY) is passed on as it is


@dataclass(frozen=True)
class Impairments:
    """Per-direction link impairments (both directions get the same ones).

    latency_us: one-way delay, us of simulation time.
    drop: probability that a whole frame is lost.
    corrupt: probability that a byte is corrupted.
    cut_at_us / cut_for_us: the link is cut (ports closed) from ``cut_at_us`` for
        ``cut_for_us`` (None: for the rest of the run); times in simulation us.
    """

    latency_us: int = 0
    drop: float = 0.0
    corrupt: float = 0.0
    cut_at_us: int | None = None
    cut_for_us: int | None = None
    jitter_us: int = 0  # mean of the exponential extra delay, us (st3m.simdevice.radio.Jitter)
    burst_loss: float = 0.0  # mean share of frames lost in bursts (st3m.simdevice.radio.GilbertElliott)
    burst_len: float = 4.0  # mean burst length, frames

    def __post_init__(self) -> None:
        Jitter(self.latency_us, self.jitter_us)  # checks both
        GilbertElliott.from_mean(self.burst_loss, self.burst_len)  # checks both
        for name in ("drop", "corrupt"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise St3mError(f"--{name} is a probability in [0, 1), got {p}")
        if self.cut_for_us is not None and self.cut_at_us is None:
            raise St3mError("--cut-for needs --cut-at")
        if self.cut_for_us is not None and self.cut_for_us <= 0:
            raise St3mError("--cut-for must be > 0 s")

    @property
    def delay(self) -> Jitter:
        return Jitter(self.latency_us, self.jitter_us)

    @property
    def bursts(self) -> GilbertElliott:
        return GilbertElliott.from_mean(self.burst_loss, self.burst_len)

    def cut(self, t_us: int) -> bool:
        """Whether the link is cut at simulation time ``t_us``."""
        if self.cut_at_us is None or t_us < self.cut_at_us:
            return False
        return self.cut_for_us is None or t_us < self.cut_at_us + self.cut_for_us


@dataclass(frozen=True, slots=True)
class FrameFate:
    """What happened to one frame pushed into a channel."""

    length: int  # bytes, delimiter included
    dropped: bool
    corrupted: int  # number of corrupted bytes
    delimiter_intact: bool  # the frame still ends with its 0x00 (the receiver sees it end)
    due_us: int | None = None  # when it is delivered (None: dropped)


class Channel:
    """One direction of the impaired link (see the module docstring)."""

    def __init__(self, imp: Impairments, rng: np.random.Generator) -> None:
        self.imp = imp
        self.rng = rng
        self._pending = b""
        self._queue: deque[tuple[int, bytes]] = deque()
        self._delay = imp.delay
        self._burst = BurstState(imp.bursts, rng)
        self._last_due: int | None = None
        self.frames = 0
        self.frames_dropped = 0
        self.frames_corrupted = 0
        self.bytes_in = 0
        self.bytes_corrupted = 0
        self.bytes_lost = 0

    def push(self, data: bytes, t_us: int) -> list[FrameFate]:
        """Bytes entering the channel at ``t_us``; returns the fate of each frame they complete."""
        fates: list[FrameFate] = []
        if not data:
            return fates
        self.bytes_in += len(data)
        buf = self._pending + data
        start = 0
        while True:
            end = buf.find(0, start)
            if end < 0:
                break
            fates.append(self._frame(buf[start : end + 1], t_us))
            start = end + 1
        self._pending = buf[start:]
        if len(self._pending) > _PENDING_MAX:  # no delimiter in sight: garbage, pass it on
            fates.append(self._frame(self._pending, t_us))
            self._pending = b""
        return fates

    def _frame(self, frame: bytes, t_us: int) -> FrameFate:
        self.frames += 1
        imp = self.imp
        in_burst = self._burst.lost()
        if in_burst or (imp.drop > 0.0 and self.rng.random() < imp.drop):
            self.frames_dropped += 1
            self.bytes_lost += len(frame)
            return FrameFate(len(frame), True, 0, False)
        n_bad = 0
        if imp.corrupt > 0.0:
            hit = self.rng.random(len(frame)) < imp.corrupt
            n_bad = int(hit.sum())
            if n_bad:
                arr = np.frombuffer(frame, dtype=np.uint8).copy()
                arr[hit] ^= self.rng.integers(1, 256, n_bad, dtype=np.uint8)
                frame = arr.tobytes()
                self.frames_corrupted += 1
                self.bytes_corrupted += n_bad
        due = delivery_time(t_us, self._delay.delay_us(self.rng), self._last_due)
        self._last_due = due
        self._queue.append((due, frame))
        return FrameFate(len(frame), False, n_bad, frame[-1:] == b"\x00", due)

    def pop_due(self, t_us: int) -> bytes:
        """All bytes whose delivery time is at or before ``t_us``."""
        q = self._queue
        if not q or q[0][0] > t_us:
            return b""
        out = []
        while q and q[0][0] <= t_us:
            out.append(q.popleft()[1])
        return b"".join(out)

    def clear(self) -> None:
        """Lose everything in flight (a cut)."""
        self.bytes_lost += len(self._pending) + sum(len(b) for _, b in self._queue)
        self._pending = b""
        self._queue.clear()
        self._last_due = None

    def counters(self) -> dict[str, int]:
        return {
            "frames": self.frames,
            "frames_dropped": self.frames_dropped,
            "frames_corrupted": self.frames_corrupted,
            "bytes": self.bytes_in,
            "bytes_corrupted": self.bytes_corrupted,
            "bytes_lost": self.bytes_lost,
        }
