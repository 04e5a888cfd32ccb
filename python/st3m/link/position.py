"""Position sources for the ground station: where the vehicle is and how fast it moves (NED).

``udp://HOST:PORT``: the ground station listens for *st3m position sample v1*
datagrams (``docs/position-source.md``), one UTF-8 JSON object each::

    {"v": 1, "seq": 812, "t_us": 8120000, "clock": "vehicle",
     "pos_ned": [x, y, z], "vel_ned": [vx, vy, vz]}

``st3m sim-device --side-channel`` sends them from the simulator's truth; a
motion-capture or GPS bridge sends the same. Malformed datagrams are counted
and ignored; the newest valid sample wins.
"""

from __future__ import annotations

import json
import math
import socket
import struct
import sys
import time
from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError
from st3m.simdevice.sidechannel import parse_udp_url

__all__ = [
    "PositionSample",
    "UdpPositionSource",
    "check_position_source",
    "open_position_source",
    "parse_sample",
]


@dataclass(frozen=True, slots=True)
class PositionSample:
    seq: int
    t_us: int | None  # sample time, vehicle clock (when clock == "vehicle")
    vehicle_clock: bool
    pos: np.ndarray  # (3,) m NED
    vel: np.ndarray  # (3,) m/s NED
    received: float  # time.monotonic() at arrival


def parse_sample(data: bytes, received: float) -> PositionSample | None:
    """One datagram -> a sample, or None if it is not a valid v1 sample."""
    try:
        d = json.loads(data)
        if not isinstance(d, dict) or d.get("v") != 1:
            return None
        pos = [float(x) for x in d["pos_ned"]]
        vel = [float(x) for x in d.get("vel_ned", (math.nan,) * 3)]
        if len(pos) != 3 or len(vel) != 3 or not all(map(math.isfinite, pos + vel)):
            return None
        t = d.get("t_us")
        clock = d.get("clock") == "vehicle" and isinstance(t, int)
        return PositionSample(
            int(d.get("seq", 0)),
            int(t) if isinstance(t, int) else None,
            clock,
            np.array(pos),
            np.array(vel),
            received,
        )
    except (ValueError, TypeError, KeyError):
        return None


# SO_TIMESTAMP (= SCM_TIMESTAMP): Python names it on some systems only; Linux's is 29 (asm-generic/socket.h)
_SO_TIMESTAMP = getattr(socket, "SO_TIMESTAMP", 29 if sys.platform.startswith("linux") else None)
_TIMEVAL = struct.Struct("@ll")  # struct timeval: seconds, microseconds


class UdpPositionSource:
    """Listens on ``udp://HOST:PORT`` (bind) and keeps the newest valid sample.

    A sample's :attr:`PositionSample.received` is when its datagram reached
    this host, not when :meth:`poll` read it: the kernel stamps each datagram
    on arrival (``SO_TIMESTAMP``), so a sample that sat in the socket buffer
    (the ground station was busy, reconnecting, or not yet polling) is as old
    as it is. Without kernel stamps (another OS) the poll time is used.
    """

    def __init__(self, spec: str) -> None:
        self.spec = spec
        host, port = parse_udp_url(spec)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise St3mError(
                f"cannot listen for positions on {spec}: {exc}; is another ground station running? "
                "choose another port (and the same one for the sim-device's --side-channel)"
            ) from exc
        self.kernel_stamps = False
        if _SO_TIMESTAMP is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMP, 1)
                self.kernel_stamps = True
            except OSError:
                pass
        sock.setblocking(False)
        self._sock = sock
        self._anc = socket.CMSG_SPACE(_TIMEVAL.size)
        self.latest: PositionSample | None = None
        self.received = 0
        self.invalid = 0

    def _recv(self) -> tuple[bytes, float | None]:
        """One datagram and its arrival (time.time() clock, None if unknown); raises BlockingIOError."""
        if not self.kernel_stamps:
            return self._sock.recv(2048), None
        data, anc, flags, _ = self._sock.recvmsg(2048, self._anc)
        if flags & socket.MSG_TRUNC:
            data = b""  # longer than the format allows: invalid
        for level, kind, payload in anc:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMP and len(payload) >= _TIMEVAL.size:
                sec, usec = _TIMEVAL.unpack_from(payload)
                return data, sec + usec * 1e-6
        return data, None

    def poll(self) -> PositionSample | None:
        """Drain the socket; returns the newest valid sample so far."""
        now = time.monotonic()
        wall = time.time()
        while True:
            try:
                data, arrived = self._recv()
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            # the kernel's stamp is wall-clock time: its age moves onto the monotonic clock
            received = now if arrived is None else now - max(wall - arrived, 0.0)
            s = parse_sample(data, received)
            if s is None:
                self.invalid += 1
                continue
            self.received += 1
            self.latest = s
        return self.latest

    def age_s(self) -> float:
        """Wall seconds since the newest sample arrived (inf if none)."""
        return math.inf if self.latest is None else time.monotonic() - self.latest.received

    def close(self) -> None:
        self._sock.close()


def check_position_source(spec: str) -> None:
    """Refuse a position source that :func:`open_position_source` could not open, without opening it."""
    if spec.startswith("udp://"):
        parse_udp_url(spec)
        return
    raise St3mError(
        f"unknown position source {spec!r}; use udp://HOST:PORT (the sim-device's --side-channel, "
        "or a motion-capture/GPS bridge sending the format of docs/position-source.md)"
    )


def open_position_source(spec: str) -> UdpPositionSource:
    check_position_source(spec)
    return UdpPositionSource(spec)
