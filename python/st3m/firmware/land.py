"""``st3m_land``, the one land detector, from the host build of the firmware core (ctypes).

The detector (``firmware/lib/st3m_core/src/st3m_land.h``) decides from the
IMU whether the vehicle rests on the ground: an impact in the accelerometer,
then stillness over a sliding window (the mean and spread of |specific
force| and the RMS rate), then a throttle probe (the caller lowers the thrust;
in the air |f| falls, on the gear it stays at g). The vehicle's failsafe
descent runs it on board; the ground station and the evaluation run the same
code through this binding. Altitude is only the caller's ``hint``: false
keeps a probe from starting, true decides nothing.

The struct is held as opaque bytes of ``st3m_land_sizeof()``; only the
configuration is mirrored (:class:`LandDetectorConfig`, checked against the C
defaults by a test). Clock arguments are u32 microseconds (wrapped modulo
2**32, as ``micros()``).
"""

from __future__ import annotations

import ctypes
import enum
import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from st3m.errors import St3mError
from st3m.firmware.hostlib import load_core

__all__ = ["LandDetectorConfig", "LandVerdict", "LandDetector", "c_default_land_config"]

_F3 = ctypes.c_float * 3
_FLOATS = ("impact_m_s2", "accel_tol_m_s2", "accel_std_m_s2", "gyro_max_rad_s", "lpf_tau_s")


class LandVerdict(enum.IntEnum):
    """What ``st3m_land_step`` says (``ST3M_LAND_*``)."""

    AIRBORNE = 0  # fly as usual
    PROBING = 1  # lower the thrust to the probe level
    LANDED = 2  # resting on the ground: idle the motors and disarm


@dataclass(frozen=True)
class LandDetectorConfig:
    """``st3m_land_config_t`` (the defaults are the C ones, ``st3m_land_default_config``)."""

    impact_m_s2: float = 4.0  # |f| - g above this (sample and fast low-pass): an impact; 0: none needed
    accel_tol_m_s2: float = 1.0  # still: |window mean |f| - g| below; probe: fast |f| below g - this is air
    accel_std_m_s2: float = 1.0  # still: standard deviation of |f| over the window below this
    gyro_max_rad_s: float = 0.5  # still: RMS |gyro| over the window below this
    lpf_tau_s: float = 0.02  # time constant of the fast |f| low-pass
    bucket_us: int = 12500  # one of the window's 8 buckets (window 100 ms)
    still_us: int = 250000  # the window still this long (after an impact) before a probe
    still_noimpact_us: int = 1500000  # still this long (hint true) probes without an impact; 0: never
    probe_us: int = 300000  # the probe's length
    probe_on_impact: int = 1  # 1: the probe begins at the impact (hint true); 0: after still_us
    probe_max_us: int = 1500000  # a probe begun at the impact gives up after this without stillness

    def __post_init__(self) -> None:
        for name in _FLOATS:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise St3mError(f"land detector: {name} must be a finite number >= 0, got {v!r}")
        for name in ("accel_tol_m_s2", "accel_std_m_s2", "gyro_max_rad_s"):
            if getattr(self, name) <= 0:
                raise St3mError(f"land detector: {name} must be > 0, got {getattr(self, name)!r}")
        if self.lpf_tau_s > 10:
            raise St3mError(f"land detector: lpf_tau_s must be <= 10 s, got {self.lpf_tau_s!r}")
        for name in ("bucket_us", "still_us", "still_noimpact_us", "probe_us", "probe_max_us"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v < 2**32):
                raise St3mError(
                    f"land detector: {name} must be an integer number of us in [0, 2**32), got {v!r}"
                )
        if self.probe_on_impact not in (0, 1):
            raise St3mError(f"land detector: probe_on_impact must be 0 or 1, got {self.probe_on_impact!r}")
        if self.bucket_us == 0:
            raise St3mError("land detector: bucket_us must be > 0 (the window's bucket length)")
        if self.probe_us < 100_000 or self.probe_us * 1e-6 < 5 * self.lpf_tau_s:
            raise St3mError(
                f"land detector: probe_us must be >= 100000 us and >= 5 x lpf_tau_s, got {self.probe_us!r} "
                "(a shorter probe cannot show a fall through the low-pass)"
            )


class _Config(ctypes.Structure):
    _fields_ = [
        (f.name, ctypes.c_float if f.name in _FLOATS else ctypes.c_uint32) for f in fields(LandDetectorConfig)
    ]


_bound: ctypes.CDLL | None = None


def _lib() -> ctypes.CDLL:
    global _bound
    if _bound is None:
        lib = load_core()
        lib.st3m_land_sizeof.restype = ctypes.c_uint32
        lib.st3m_land_default_config.argtypes = [ctypes.POINTER(_Config)]
        lib.st3m_land_config_valid.argtypes = [ctypes.POINTER(_Config)]
        lib.st3m_land_config_valid.restype = ctypes.c_bool
        lib.st3m_land_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Config)]
        lib.st3m_land_init.restype = ctypes.c_bool
        lib.st3m_land_rearm.argtypes = [ctypes.c_void_p]
        lib.st3m_land_feed.argtypes = [ctypes.c_void_p, _F3, _F3, ctypes.c_uint32]
        lib.st3m_land_feed.restype = ctypes.c_bool
        lib.st3m_land_step.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_bool]
        lib.st3m_land_step.restype = ctypes.c_uint8
        lib.st3m_land_window.argtypes = [ctypes.c_void_p] + [ctypes.POINTER(ctypes.c_float)] * 3
        lib.st3m_land_info.argtypes = [ctypes.c_void_p, ctypes.c_uint32 * 4]
        _bound = lib
    return _bound


def c_default_land_config() -> LandDetectorConfig:
    """The C defaults (``st3m_land_default_config``) as a :class:`LandDetectorConfig`."""
    c = _Config()
    _lib().st3m_land_default_config(ctypes.byref(c))
    return LandDetectorConfig(
        **{
            f.name: (float(getattr(c, f.name)) if f.name in _FLOATS else int(getattr(c, f.name)))
            for f in fields(LandDetectorConfig)
        }  # fmt: skip
    )


class LandDetector:
    """One vehicle's ``st3m_land_t`` (see the module docstring)."""

    def __init__(self, config: LandDetectorConfig | None = None) -> None:
        lib = _lib()
        self._lib = lib
        self.config = config or LandDetectorConfig()
        self._buf = ctypes.create_string_buffer(int(lib.st3m_land_sizeof()))
        c = _Config(**asdict(self.config))
        if not lib.st3m_land_init(self._buf, ctypes.byref(c)):
            raise St3mError(f"land detector: the C core refused the config {self.config}")

    def rearm(self) -> None:
        """Forget the impact, the stillness timer and any probe (the window stays)."""
        self._lib.st3m_land_rearm(self._buf)

    def feed(self, accel, gyro, t_us: int) -> bool:
        """One IMU sample (body axes, m/s^2, rad/s) at ``t_us``; False (ignored) when not finite."""
        a = np.asarray(accel, dtype=np.float64).reshape(3)
        w = np.asarray(gyro, dtype=np.float64).reshape(3)
        return bool(self._lib.st3m_land_feed(self._buf, _F3(*a), _F3(*w), int(t_us) % 2**32))

    def step(self, t_us: int, hint: bool = True) -> LandVerdict:
        """The verdict at ``t_us``; ``hint``: the caller's weak altitude evidence (module docstring)."""
        return LandVerdict(int(self._lib.st3m_land_step(self._buf, int(t_us) % 2**32, bool(hint))))

    def window(self) -> tuple[float, float, float]:
        """(mean |f| - g, std |f|, RMS |gyro|) over the window; NaN until it is full."""
        m, s, g = ctypes.c_float(), ctypes.c_float(), ctypes.c_float()
        self._lib.st3m_land_window(self._buf, ctypes.byref(m), ctypes.byref(s), ctypes.byref(g))
        return float(m.value), float(s.value), float(g.value)

    def info(self) -> dict[str, int | bool]:
        """impacts, probes, probes_airborne (counts since creation); impact_seen, still, probing."""
        x = (ctypes.c_uint32 * 4)()
        self._lib.st3m_land_info(self._buf, x)
        return {
            "impacts": int(x[0]),
            "probes": int(x[1]),
            "probes_airborne": int(x[2]),
            "impact_seen": bool(x[3] & 1),
            "still": bool(x[3] & 2),
            "probing": bool(x[3] & 4),
        }
