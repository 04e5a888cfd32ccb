"""The side channel: true position and velocity over UDP, standing in for motion capture or GPS.

The sim-device sends one UDP datagram per sample (100 Hz of simulation time,
just before the TELEMETRY frame of the same instant) to the address given as
``--side-channel udp://127.0.0.1:PORT``. The datagram is one UTF-8 JSON
object, the *st3m position sample v1* (``docs/position-source.md``), the same
format a motion-capture or GPS bridge sends to ``st3m link --position-source``::

    {"v": 1, "seq": 812, "t_us": 8120000, "clock": "vehicle",
     "pos_ned": [0.01, -0.002, -9.98], "vel_ned": [0.12, 0.0, -0.05]}

``t_us`` is the sample time on the vehicle's clock (the one TELEMETRY
``time_us`` reports), so the ground station can align the sample with the
telemetry frame; ``clock`` says so.

With a :class:`~st3m.simdevice.source_quality.SourceQuality`
(``st3m sim-device --source gps|rtk|mocap``) the truth is impaired like that
source (rate, delay, correlated error, dropouts; seeded): each sample is sent
when it *arrives*, with ``t_us`` its measurement time, and carries the
accuracy fields ``sigma_h_m``, ``sigma_v_m``, ``sigma_vel_m_s``, its age
``age_ms`` and the correlation time of its position error ``corr_time_s``
(the preset's). Without one (``--source truth``) the truth goes out at 100 Hz
without accuracy fields.
"""

from __future__ import annotations

import json
import socket
from urllib.parse import urlparse

from st3m.errors import St3mError
from st3m.simdevice.source_quality import SourceImpairer, SourceQuality

__all__ = ["SideChannel", "parse_udp_url", "encode_sample"]


def parse_udp_url(spec: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> (host, port)."""
    u = urlparse(spec)
    try:
        port = u.port  # raises ValueError for a port that is not a number in 0-65535
    except ValueError:
        port = None
    if u.scheme != "udp" or not u.hostname or port is None or not 1 <= port <= 65535:
        raise St3mError(
            f"expected udp://HOST:PORT with PORT in 1-65535 (e.g. udp://127.0.0.1:14560), got {spec!r}"
        )
    return u.hostname, int(port)


def encode_sample(
    seq: int,
    t_us: int,
    pos,
    vel,
    accuracy: tuple[float, float, float, float] | None = None,
    corr_time_s: float | None = None,
) -> bytes:
    """One position sample v1 datagram; ``accuracy`` = (sigma_h m, sigma_v m, sigma_vel m/s, age ms),
    ``corr_time_s`` the correlation time of the position error, s (0: white; None: not sent)."""
    d = {
        "v": 1,
        "seq": seq,
        "t_us": int(t_us) & 0xFFFFFFFF,
        "clock": "vehicle",
        "pos_ned": [round(float(x), 6) for x in pos],
        "vel_ned": [round(float(x), 6) for x in vel],
    }
    if accuracy is not None:
        for name, x in zip(("sigma_h_m", "sigma_v_m", "sigma_vel_m_s", "age_ms"), accuracy, strict=True):
            d[name] = round(float(x), 6)
    if corr_time_s is not None:
        d["corr_time_s"] = round(float(corr_time_s), 6)
    return json.dumps(d, separators=(",", ":")).encode()


class SideChannel:
    """Sends position samples to ``udp://HOST:PORT`` (nobody listening is fine).

    ``quality``: impair the truth like that source, seeded with ``seed``
    (module docstring); None sends the truth.
    """

    def __init__(self, spec: str, quality: SourceQuality | None = None, seed: int = 0) -> None:
        self.spec = spec
        self.quality = quality
        self._imp = SourceImpairer(quality, seed) if quality is not None else None
        self.addr = parse_udp_url(spec)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.seq = 0
        self.sent = 0
        self.errors = 0

    def publish(self, t_us: int, pos, vel) -> None:
        """The truth at ``t_us`` (vehicle clock): sent, or the impaired samples that have arrived by then."""
        if self._imp is None:
            self._send(encode_sample(self.seq, t_us, pos, vel))
            return
        t = t_us * 1e-6
        for s in self._imp.push(t, pos, vel):
            age_ms = (t - s.t_meas_s) * 1e3
            acc = (s.sigma_h_m, s.sigma_v_m, s.sigma_vel_m_s, age_ms)
            t_meas_us = int(round(s.t_meas_s * 1e6))
            self._send(encode_sample(self.seq, t_meas_us, s.pos_ned, s.vel_ned, acc, s.corr_time_s))

    def _send(self, data: bytes) -> None:
        self.seq += 1
        try:
            self._sock.sendto(data, self.addr)
            self.sent += 1
        except OSError:  # ECONNREFUSED from an earlier datagram, buffer full: a lost sample
            self.errors += 1

    def close(self) -> None:
        self._sock.close()
