"""Position-source presets: the truth impaired like a GPS, an RTK GPS or motion capture.

:func:`impair_source` is a pure function of the truth arrays, a
:class:`SourceQuality` and a seed: it returns the samples a position source
of that quality would deliver (rate, delay, error, dropouts), each with the
accuracy a receiver would report. The presets in :data:`PRESETS` are named
after what they model; their parameters and sources are in
``docs/position-source.md`` ("Source quality presets").

Error model per sample: position = truth + a first-order Gauss-Markov error
(stationary sigma ``sigma_h_m`` per horizontal axis and ``sigma_v_m``
vertical, correlation time ``corr_time_s``; 0 means white) ; velocity =
truth + white noise ``sigma_vel_m_s`` per axis. Dropouts: outside a dropout,
one starts at each sample with probability ``dropout_rate_hz / rate_hz``,
and lasts an exponential time of mean ``dropout_mean_s``; no sample is
delivered during it (the error process keeps running). A sample measured at
``t_meas`` arrives at ``t_meas + delay_s``.

:class:`SourceImpairer` is the same process fed one truth point at a time
(the sim-device's side channel, ``st3m sim-device --source``); it draws the
same random numbers in the same order, so :func:`impair_source` is it run
over the arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError

__all__ = ["SourceQuality", "SourceSample", "SourceImpairer", "PRESETS", "SOURCES", "preset", "impair_source"]


@dataclass(frozen=True)
class SourceQuality:
    """What a position source delivers.

    rate_hz: samples per second. delay_s: age of each sample on arrival, s.
    sigma_h_m / sigma_v_m: 1-sigma position error per horizontal axis / vertical, m.
    corr_time_s: correlation time of the position error, s (0: white).
    sigma_vel_m_s: 1-sigma velocity error per axis, m/s. dropout_rate_hz: mean
    dropouts per second; dropout_mean_s: their mean length, s.
    """

    name: str
    rate_hz: float
    delay_s: float
    sigma_h_m: float
    sigma_v_m: float
    corr_time_s: float
    sigma_vel_m_s: float
    dropout_rate_hz: float = 0.0
    dropout_mean_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.5 <= self.rate_hz <= 1000.0:
            raise St3mError(f"source {self.name!r}: rate_hz must be 0.5-1000, got {self.rate_hz}")
        for f in (
            "delay_s",
            "sigma_h_m",
            "sigma_v_m",
            "corr_time_s",
            "sigma_vel_m_s",
            "dropout_rate_hz",
            "dropout_mean_s",
        ):
            v = getattr(self, f)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"source {self.name!r}: {f} must be finite and >= 0, got {v}")
        if self.delay_s > 0.18:
            raise St3mError(
                f"source {self.name!r}: delay_s {self.delay_s} exceeds the filter's 200 ms "
                "horizon minus one slot (0.19 s)"
            )


@dataclass(frozen=True, slots=True)
class SourceSample:
    """One delivered sample: times in s, NED m and m/s, the reported 1-sigma accuracy, and the
    correlation time of its position error, s (0: white), as the source reports it."""

    t_meas_s: float
    t_arrival_s: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    sigma_h_m: float
    sigma_v_m: float
    sigma_vel_m_s: float
    corr_time_s: float = 0.0


PRESETS: dict[str, SourceQuality] = {
    # u-blox M8-class receiver with SBAS at 10 Hz; sigma and correlation as in issue 22's relay
    "gps": SourceQuality(
        "gps",
        rate_hz=10.0,
        delay_s=0.10,
        sigma_h_m=0.5,
        sigma_v_m=0.8,
        corr_time_s=5.0,
        sigma_vel_m_s=0.1,
        dropout_rate_hz=0.02,
        dropout_mean_s=1.0,
    ),
    # u-blox ZED-F9P RTK fixed: 0.01 m + 1 ppm CEP horizontal, 0.01 m + 1 ppm R50 vertical
    "rtk": SourceQuality(
        "rtk",
        rate_hz=10.0,
        delay_s=0.05,
        sigma_h_m=0.015,
        sigma_v_m=0.02,
        corr_time_s=10.0,
        sigma_vel_m_s=0.05,
        dropout_rate_hz=0.01,
        dropout_mean_s=0.5,
    ),
    # optical motion capture (OptiTrack/Vicon class) at 120 Hz, 5 mm, occasional occlusion
    "mocap": SourceQuality(
        "mocap",
        rate_hz=120.0,
        delay_s=0.01,
        sigma_h_m=0.005,
        sigma_v_m=0.005,
        corr_time_s=0.0,
        sigma_vel_m_s=0.02,
        dropout_rate_hz=0.1,
        dropout_mean_s=0.2,
    ),
}


def preset(name: str) -> SourceQuality:
    """A preset by name (gps, rtk, mocap)."""
    try:
        return PRESETS[name]
    except KeyError:
        choices = ", ".join(PRESETS)
        raise St3mError(f"unknown position-source preset {name!r}; choose one of {choices}") from None


SOURCES = ("truth", *PRESETS)  # what ``st3m sim-device --source`` takes: the truth or a preset


class SourceImpairer:
    """A ``quality`` source fed the truth one point at a time (see the module docstring).

    :meth:`push` takes the truth at ``t`` (s, increasing) and returns the
    samples that have *arrived* by ``t``, oldest first: measured at multiples
    of 1/rate_hz from the first point's time (truth linearly interpolated
    between pushed points), delivered ``delay_s`` later, with dropouts.
    """

    def __init__(self, quality: SourceQuality, seed: int) -> None:
        self.q = quality
        self.rng = np.random.default_rng(seed)
        self.period = 1.0 / quality.rate_hz
        self.sig = np.array([quality.sigma_h_m, quality.sigma_h_m, quality.sigma_v_m])
        tau = quality.corr_time_s
        self.phi = float(np.exp(-self.period / tau)) if tau > 0 else 0.0
        self.e = self.rng.normal(size=3) * self.sig
        self.drop_left = 0.0
        self.k = 0  # index of the next measurement time
        self.t0: float | None = None
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.pending: list[SourceSample] = []

    def _measure(self, tk: float, p_true: np.ndarray, v_true: np.ndarray) -> None:
        q, rng = self.q, self.rng
        self.e = self.phi * self.e + np.sqrt(1.0 - self.phi * self.phi) * self.sig * rng.normal(size=3)
        v_noise = rng.normal(size=3) * q.sigma_vel_m_s
        if self.drop_left > 0.0:
            self.drop_left -= self.period
            return
        if q.dropout_rate_hz > 0 and rng.random() < q.dropout_rate_hz * self.period:
            self.drop_left = rng.exponential(q.dropout_mean_s) - self.period
            return
        self.pending.append(
            SourceSample(float(tk), float(tk + q.delay_s), p_true + self.e, v_true + v_noise,
                         q.sigma_h_m, q.sigma_v_m, q.sigma_vel_m_s, q.corr_time_s)
        )  # fmt: skip

    def measure(self, t: float, pos, vel) -> None:
        """Take the truth at ``t`` (s): every measurement time up to ``t`` is sampled (none delivered yet)."""
        pos = np.asarray(pos, dtype=float)
        vel = np.asarray(vel, dtype=float)
        if self.t0 is None:
            self.t0 = float(t)
        elif t <= self.prev[0]:
            raise St3mError(f"source impairer: truth times must increase, got {t} after {self.prev[0]}")
        while True:
            tk = self.t0 + self.k * self.period
            if tk > t + 1e-9:
                break
            if self.prev is None or tk >= t:
                p_k, v_k = pos, vel
            else:
                ta, pa, va = self.prev
                w = (tk - ta) / (t - ta)
                p_k, v_k = pa + w * (pos - pa), va + w * (vel - va)
            self._measure(tk, p_k, v_k)
            self.k += 1
        self.prev = (float(t), pos, vel)

    def deliver(self, t: float) -> list[SourceSample]:
        """The samples that have arrived by ``t`` (s), oldest first, removed from the queue."""
        n = 0
        while n < len(self.pending) and self.pending[n].t_arrival_s <= t + 1e-9:
            n += 1
        out, self.pending = self.pending[:n], self.pending[n:]
        return out

    def push(self, t: float, pos, vel) -> list[SourceSample]:
        """:meth:`measure` then :meth:`deliver` at ``t``."""
        self.measure(t, pos, vel)
        return self.deliver(t)


def impair_source(
    t: np.ndarray, pos: np.ndarray, vel: np.ndarray, quality: SourceQuality, seed: int
) -> list[SourceSample]:
    """The samples a ``quality`` source delivers from the truth (t (K,) s, pos/vel (K, 3) NED).

    Samples are taken at multiples of 1/rate_hz from t[0] (truth linearly
    interpolated); same inputs and seed, same samples (and the same as a
    :class:`SourceImpairer` pushed the same points).
    """
    t = np.asarray(t, dtype=float)
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    if t.ndim != 1 or pos.shape != (len(t), 3) or vel.shape != (len(t), 3) or len(t) < 2:
        raise St3mError("impair_source needs t (K,) and pos, vel (K, 3) with K >= 2")
    imp = SourceImpairer(quality, seed)
    for k in range(len(t)):
        imp.measure(float(t[k]), pos[k], vel[k])
    return imp.pending
