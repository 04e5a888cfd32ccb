"""Height sensors: a barometer (BMP388 / BMP280 class) and a downward range finder (VL53L1X class).

Both are pure functions of the truth, batched over N vehicles, plus a small
stateful model each (random numbers and the baro's drifting offset), like
:class:`st3m.sim.imu.ImuModel`.

**Barometer.** It reads the altitude *up* (m) above its own reference
pressure, i.e. ``-pos_d + offset + noise``: the offset is unknown (the
reference pressure set at boot, the weather, the temperature drift) and
walks slowly; the noise is white at the sensor's output rate. Near the
ground the downwash can raise the static pressure under the vehicle, so the
baro reads low (ArduPilot compensates it on take-off and touch-down:
``ArduCopter/baro_ground_effect.cpp``); it is modelled as
``-ge_amp_m * max(0, 1 - h / ge_height_m)`` while the rotors thrust, and is
off by default (its size depends on the airframe and the sensor's port).

**Range finder.** It points along body +z (down) and reads the slant range
to flat ground at NED down = 0 (the flight frame's ground level): ``(h +
mount_m) / cos(tilt)``, ``h = -pos_d`` the height of the vehicle's reference
point (its centre of gravity, which stands ``gear_height_m`` above the
ground when landed), ``mount_m`` the height of the sensor's zero above that
point, ``cos(tilt)`` the body z axis' NED down component (R33). A reading is invalid (NaN, ``valid``
False) beyond ``range_max_m``, below ``range_min_m``, when the tilt exceeds
``tilt_max_rad`` (the 27 deg field of view no longer sees the ground below)
or when the sensor points up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from st3m.errors import St3mError

__all__ = [
    "BaroParams",
    "RangefinderParams",
    "baro_offset_step",
    "baro_read",
    "range_read",
    "BaroModel",
    "RangefinderModel",
]


@dataclass(frozen=True)
class BaroParams:
    """A BMP388 / BMP280 class barometer as an altimeter.

    rate_hz: output rate, Hz (BMP388 ODR 25 Hz at x8 pressure oversampling,
        datasheet BST-BMP388-DS001 table 10; BMP280 26 Hz "standard
        resolution"). noise_m: white altitude noise per sample, m (the
        datasheet's RMS noise is millimetres at rest; in flight propwash and
        airflow dominate: 0.1-0.3 m is what flight logs show, PX4 and
        ArduPilot default to far larger, 3.5 m ``EKF2_BARO_NOISE`` and 2 m
        ``EK3_ALT_M_NSE``, to cover every airframe). offset0_m: 1-sigma of the
        offset at start, m (the reference pressure; the filter estimates it).
    offset_rw_m_sqrt_s: random walk of the offset, m/sqrt(s) (temperature
        coefficient of offset 0.75 Pa/K, about 6 cm/K, for the BMP388: a few
        kelvin over minutes of flight; 0.01 m/sqrt(s) is 0.08 m in a minute).
    ge_amp_m / ge_height_m: ground effect (module docstring), m; 0 is none.
    """

    rate_hz: float = 25.0
    noise_m: float = 0.15
    offset0_m: float = 1.0
    offset_rw_m_sqrt_s: float = 0.01
    ge_amp_m: float = 0.0
    ge_height_m: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise St3mError(f"BaroParams.{f.name} must be finite and >= 0, got {v!r}")
        if not 1.0 <= self.rate_hz <= 200.0:
            raise St3mError(f"BaroParams.rate_hz must be 1-200 Hz, got {self.rate_hz}")
        if self.ge_amp_m > 0 and not self.ge_height_m > 0:
            raise St3mError("BaroParams.ge_height_m must be > 0 when ge_amp_m > 0")


@dataclass(frozen=True)
class RangefinderParams:
    """A VL53L1X class time-of-flight range finder looking down (ST datasheet DS12385).

    rate_hz: ranging rate, Hz (30 Hz at the 33 ms timing budget of long
        distance mode). range_min_m / range_max_m: valid slant range, m
        (4 cm; 4 m in long distance mode in the dark, less in sunlight).
    noise_m: 1-sigma ranging noise, m (the datasheet's ranging error is
        +-20 mm at 1.3 m; 0.02 m plus ``noise_frac`` of the range covers 4 m).
    noise_frac: range-proportional part of the noise (0.5 %).
    tilt_max_rad: largest tilt with a valid reading, rad (30 deg).
    mount_m: height of the sensor's zero above the vehicle's reference point, m
        (level on the ground it reads gear height + mount_m).
    """

    rate_hz: float = 30.0
    range_min_m: float = 0.04
    range_max_m: float = 4.0
    noise_m: float = 0.02
    noise_frac: float = 0.005
    tilt_max_rad: float = math.radians(30.0)
    mount_m: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise St3mError(f"RangefinderParams.{f.name} must be finite and >= 0, got {v!r}")
        if not 1.0 <= self.rate_hz <= 200.0:
            raise St3mError(f"RangefinderParams.rate_hz must be 1-200 Hz, got {self.rate_hz}")
        if not self.range_max_m > self.range_min_m:
            raise St3mError("RangefinderParams needs range_max_m > range_min_m")
        if not 0 < self.tilt_max_rad < math.pi / 2:
            raise St3mError(f"RangefinderParams.tilt_max_rad must be in (0, pi/2), got {self.tilt_max_rad}")


def baro_offset_step(offset_m: np.ndarray, dt_s: float, p: BaroParams, z: np.ndarray) -> np.ndarray:
    """The offset (N,) m after dt_s s of random walk; z (N,) standard normal draws."""
    return offset_m + p.offset_rw_m_sqrt_s * math.sqrt(max(dt_s, 0.0)) * z


def baro_read(
    pos_d_m: np.ndarray,
    offset_m: np.ndarray,
    z: np.ndarray,
    p: BaroParams,
    thrusting: np.ndarray | bool = True,
) -> np.ndarray:
    """Altitude (N,) m the baro reads: ``-pos_d + offset + noise_m z`` less the ground effect.

    pos_d_m (N,) NED down of the vehicle, m (ground at 0); offset_m (N,) m; z (N,)
    standard normal draws; thrusting: whether the rotors blow (ground effect only then).
    """
    alt = -np.asarray(pos_d_m, dtype=float)
    out = alt + offset_m + p.noise_m * z
    if p.ge_amp_m > 0:
        ge = p.ge_amp_m * np.clip(1.0 - alt / p.ge_height_m, 0.0, 1.0)
        out = out - ge * np.asarray(thrusting, dtype=float)
    return out


def range_read(
    pos_d_m: np.ndarray, cos_tilt: np.ndarray, z: np.ndarray, p: RangefinderParams
) -> tuple[np.ndarray, np.ndarray]:
    """(range (N,) m, valid (N,) bool): the slant range to the ground, NaN where invalid.

    pos_d_m (N,) NED down, m; cos_tilt (N,) the body z axis' NED down component;
    z (N,) standard normal draws. See the module docstring for the geometry.
    """
    h = -np.asarray(pos_d_m, dtype=float) + p.mount_m
    c = np.asarray(cos_tilt, dtype=float)
    ok_tilt = c >= math.cos(p.tilt_max_rad)
    slant = np.where(ok_tilt, h / np.where(ok_tilt, c, 1.0), -1.0)
    valid = ok_tilt & (slant >= p.range_min_m) & (slant <= p.range_max_m)
    r = slant + (p.noise_m + p.noise_frac * np.abs(slant)) * z
    return np.where(valid, r, np.nan), valid


class BaroModel:
    """A barometer on N vehicles: the offset drawn at start, walked at every read."""

    def __init__(self, p: BaroParams, n: int, rng: np.random.Generator) -> None:
        self.p, self.n, self.rng = p, n, rng
        self.offset = rng.normal(size=n) * p.offset0_m
        self._t: float | None = None

    def read(self, t_s: float, pos_d_m: np.ndarray, thrusting: np.ndarray | bool = True) -> np.ndarray:
        """Altitude (N,) m at t_s (s, increasing); the offset walks over the time since the last read."""
        dt = 0.0 if self._t is None else t_s - self._t
        if dt < 0:
            raise St3mError(f"baro model: time went back from {self._t} to {t_s}")
        self._t = t_s
        self.offset = baro_offset_step(self.offset, dt, self.p, self.rng.normal(size=self.n))
        return baro_read(pos_d_m, self.offset, self.rng.normal(size=self.n), self.p, thrusting)


class RangefinderModel:
    """A downward range finder on N vehicles."""

    def __init__(self, p: RangefinderParams, n: int, rng: np.random.Generator) -> None:
        self.p, self.n, self.rng = p, n, rng

    def read(self, pos_d_m: np.ndarray, cos_tilt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(range (N,) m, valid (N,)): see :func:`range_read`."""
        return range_read(pos_d_m, cos_tilt, self.rng.normal(size=self.n), self.p)
