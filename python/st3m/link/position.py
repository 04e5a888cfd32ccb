"""Position sources for the ground station: where the vehicle is and how fast it moves (NED).

``udp://HOST:PORT``: the ground station listens for *st3m position sample v1*
datagrams (``docs/position-source.md``), one UTF-8 JSON object each::

    {"v": 1, "seq": 812, "t_us": 8120000, "clock": "vehicle",
     "pos_ned": [x, y, z], "vel_ned": [vx, vy, vz],
     "sigma_h_m": 0.5, "sigma_v_m": 0.8, "sigma_vel_m_s": 0.1, "age_ms": 100,
     "corr_time_s": 5.0}

The five accuracy fields are optional (a source that does not report its
accuracy is taken to be as good as :data:`DEFAULT_SIGMA`). ``st3m sim-device
--side-channel`` sends them from the simulator's truth (impaired with
``--source``); a motion-capture or GPS bridge sends the same. Malformed
datagrams are counted and ignored (the last one's reason is kept, one
line); the newest valid sample wins.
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
    "DEFAULT_SIGMA",
    "PositionSample",
    "SampleError",
    "UdpPositionSource",
    "check_position_source",
    "open_position_source",
    "parse_sample",
]


# accuracy assumed for a source that does not report it: (horizontal m, vertical m, velocity m/s), 1-sigma
DEFAULT_SIGMA = (0.05, 0.05, 0.1)
_SIGMA_MAX = 1000.0  # m or m/s: anything larger is a unit mistake
_AGE_MAX_MS = 10_000.0
_CORR_MAX_S = 3600.0  # the filter's bound (ST3M_NAV_GM_TAU_MAX_S)


class SampleError(St3mError):
    """A datagram that is not a valid position sample v1 (the message says which field and why)."""


@dataclass(frozen=True, slots=True)
class PositionSample:
    """One position sample (docs/position-source.md); sigmas 1-sigma, ``None`` when not reported."""

    seq: int
    t_us: int | None  # sample time, vehicle clock (when clock == "vehicle")
    vehicle_clock: bool
    pos: np.ndarray  # (3,) m NED
    vel: np.ndarray  # (3,) m/s NED
    received: float  # time.monotonic() at arrival
    sigma_h_m: float | None = None  # horizontal position, per axis
    sigma_v_m: float | None = None  # vertical position
    sigma_vel_m_s: float | None = None  # velocity, per axis
    age_s: float = 0.0  # the sample's age when it was sent (time of measurement to sending)
    corr_time_s: float | None = None  # correlation time of the position error, s (0 or None: white)

    def sigmas(self) -> tuple[float, float, float]:
        """(horizontal m, vertical m, velocity m/s): the reported ones, :data:`DEFAULT_SIGMA` for the rest."""
        d = DEFAULT_SIGMA
        return (
            d[0] if self.sigma_h_m is None else self.sigma_h_m,
            d[1] if self.sigma_v_m is None else self.sigma_v_m,
            d[2] if self.sigma_vel_m_s is None else self.sigma_vel_m_s,
        )


def _vec3(d: dict, name: str) -> list[float]:
    v = d.get(name)
    if not isinstance(v, list) or len(v) != 3:
        raise SampleError(f"{name} must be a list of 3 numbers, got {v!r:.60}")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise SampleError(f"{name} must hold numbers, got {v!r:.60}")
    out = [float(x) for x in v]
    if not all(map(math.isfinite, out)):
        raise SampleError(f"{name} must be finite, got {v!r:.60}")
    return out


def _opt_number(d: dict, name: str, lo: float, hi: float, lo_open: bool) -> float | None:
    if name not in d or d[name] is None:
        return None
    x = d[name]
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        raise SampleError(f"{name} must be a finite number, got {x!r:.40}")
    x = float(x)
    if (x <= lo if lo_open else x < lo) or x > hi:
        rng = f"{'>' if lo_open else '>='} {lo:g} and <= {hi:g}"
        raise SampleError(f"{name} must be {rng}, got {x:g}")
    return x


def decode_sample(data: bytes, received: float) -> PositionSample:
    """One datagram -> a sample; raises :class:`SampleError` (one line: which field, why) if it is not one."""
    try:
        d = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise SampleError(
            f"not UTF-8 JSON ({type(exc).__name__}): send one JSON object per datagram"
        ) from None
    if not isinstance(d, dict):
        raise SampleError(f"a sample is a JSON object, got {type(d).__name__}")
    if d.get("v") != 1:
        raise SampleError(f"format version v must be 1, got {d.get('v')!r:.20}")
    if "pos_ned" not in d:
        raise SampleError("pos_ned is missing (3 numbers, m NED)")
    pos = _vec3(d, "pos_ned")
    if "vel_ned" not in d:
        raise SampleError("vel_ned is missing (3 numbers, m/s NED); a bridge without one must differentiate")
    vel = _vec3(d, "vel_ned")
    t = d.get("t_us")
    if t is not None and (isinstance(t, bool) or not isinstance(t, int) or t < 0):
        raise SampleError(f"t_us must be an integer >= 0 (us), got {t!r:.30}")
    seq = d.get("seq", 0)
    if isinstance(seq, bool) or not isinstance(seq, int):
        raise SampleError(f"seq must be an integer, got {seq!r:.30}")
    sh = _opt_number(d, "sigma_h_m", 0.0, _SIGMA_MAX, True)
    sv = _opt_number(d, "sigma_v_m", 0.0, _SIGMA_MAX, True)
    svel = _opt_number(d, "sigma_vel_m_s", 0.0, _SIGMA_MAX, True)
    age = _opt_number(d, "age_ms", 0.0, _AGE_MAX_MS, False)
    corr = _opt_number(d, "corr_time_s", 0.0, _CORR_MAX_S, False)
    clock = d.get("clock") == "vehicle" and t is not None
    return PositionSample(
        seq,
        t,
        clock,
        np.array(pos),
        np.array(vel),
        received,
        sh,
        sv,
        svel,
        0.0 if age is None else age * 1e-3,
        corr,
    )


def parse_sample(data: bytes, received: float) -> PositionSample | None:
    """One datagram -> a sample, or None if it is not a valid v1 sample (:func:`decode_sample` says why)."""
    try:
        return decode_sample(data, received)
    except SampleError:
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
        self.last_invalid: str | None = None  # why the newest invalid datagram was refused (one line)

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
            try:
                s = decode_sample(data, received)
            except SampleError as exc:
                self.invalid += 1
                self.last_invalid = str(exc)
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
