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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError

__all__ = ["SourceQuality", "SourceSample", "PRESETS", "preset", "impair_source"]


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
    """One delivered sample: times in s, NED m and m/s, and the reported 1-sigma accuracy."""

    t_meas_s: float
    t_arrival_s: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    sigma_h_m: float
    sigma_v_m: float
    sigma_vel_m_s: float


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


def impair_source(
    t: np.ndarray, pos: np.ndarray, vel: np.ndarray, quality: SourceQuality, seed: int
) -> list[SourceSample]:
    """The samples a ``quality`` source delivers from the truth (t (K,) s, pos/vel (K, 3) NED).

    Samples are taken at multiples of 1/rate_hz from t[0] (truth linearly
    interpolated); same inputs and seed, same samples.
    """
    t = np.asarray(t, dtype=float)
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    if t.ndim != 1 or pos.shape != (len(t), 3) or vel.shape != (len(t), 3) or len(t) < 2:
        raise St3mError("impair_source needs t (K,) and pos, vel (K, 3) with K >= 2")
    q = quality
    rng = np.random.default_rng(seed)
    period = 1.0 / q.rate_hz
    ts = np.arange(t[0], t[-1] + 1e-9, period)
    sig = np.array([q.sigma_h_m, q.sigma_h_m, q.sigma_v_m])
    phi = float(np.exp(-period / q.corr_time_s)) if q.corr_time_s > 0 else 0.0
    e = rng.normal(size=3) * sig
    out: list[SourceSample] = []
    drop_left = 0.0
    for tk in ts:
        p_true = np.array([np.interp(tk, t, pos[:, i]) for i in range(3)])
        v_true = np.array([np.interp(tk, t, vel[:, i]) for i in range(3)])
        e = phi * e + np.sqrt(1.0 - phi * phi) * sig * rng.normal(size=3)
        v_noise = rng.normal(size=3) * q.sigma_vel_m_s
        if drop_left > 0.0:
            drop_left -= period
            continue
        if q.dropout_rate_hz > 0 and rng.random() < q.dropout_rate_hz * period:
            drop_left = rng.exponential(q.dropout_mean_s) - period
            continue
        out.append(
            SourceSample(
                float(tk),
                float(tk + q.delay_s),
                p_true + e,
                v_true + v_noise,
                q.sigma_h_m,
                q.sigma_v_m,
                q.sigma_vel_m_s,
            )
        )
    return out
