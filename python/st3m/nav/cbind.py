"""``st3m_nav`` from the host build of the firmware core, through ctypes.

The filter struct is held as opaque bytes of ``st3m_nav_sizeof()``; only the
configuration (16 floats, ``st3m_nav_config_t``) is mirrored here, and the
state and diagnostics come out through ``st3m_nav_get_state`` / ``_get_diag``,
so this module does not depend on the struct's layout. Clock arguments are
u32 microseconds (wrapped modulo 2**32, as ``micros()``).
"""

from __future__ import annotations

import ctypes
from dataclasses import fields

import numpy as np

from st3m.firmware.hostlib import load_core
from st3m.nav.reference import NavConfig

__all__ = ["CNav", "NavOutput", "c_default_config"]

_F3 = ctypes.c_float * 3
_DIAG_NAMES = ("fused_pos", "fused_vel", "rej_pos", "rej_vel", "late", "full", "bad_input", "resets")
_DIAG2_NAMES = (
    "fused_baro",
    "fused_rng",
    "rej_baro",
    "rej_rng",
    "rng_resets",
    "baro_valid",
    "fused_hgt",
    "rej_hgt",
)
_N = 19


class _Config(ctypes.Structure):
    _fields_ = [(f.name, ctypes.c_float) for f in fields(NavConfig)]


class NavOutput(ctypes.Structure):
    """st3m_nav_output_t; shared by every binding of st3m_nav_output (ctypes argtypes are per library)."""

    _fields_ = [("p", ctypes.c_float * 3), ("v", ctypes.c_float * 3), ("q", ctypes.c_float * 4)]


_bound: ctypes.CDLL | None = None


def _lib() -> ctypes.CDLL:
    global _bound
    if _bound is None:
        lib = load_core()
        lib.st3m_nav_sizeof.restype = ctypes.c_uint32
        lib.st3m_nav_default_config.argtypes = [ctypes.POINTER(_Config)]
        lib.st3m_nav_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Config)]
        lib.st3m_nav_predict.argtypes = [ctypes.c_void_p, _F3, _F3, ctypes.c_float]
        lib.st3m_nav_predict.restype = ctypes.c_bool
        for name in ("st3m_nav_fuse_pos", "st3m_nav_fuse_vel"):
            fn = getattr(lib, name)
            fn.argtypes = [ctypes.c_void_p, _F3, _F3, ctypes.c_uint32, ctypes.c_uint32]
            fn.restype = ctypes.c_bool
        for name in ("st3m_nav_fuse_baro", "st3m_nav_fuse_range", "st3m_nav_fuse_height"):
            fn = getattr(lib, name)
            fn.argtypes = [ctypes.c_void_p, ctypes.c_float, ctypes.c_float, ctypes.c_uint32, ctypes.c_uint32]
            fn.restype = ctypes.c_bool
        lib.st3m_nav_fuse_pos_corr.argtypes = [
            ctypes.c_void_p, _F3, _F3, ctypes.c_float, ctypes.c_uint32, ctypes.c_uint32
        ]  # fmt: skip
        lib.st3m_nav_fuse_pos_corr.restype = ctypes.c_bool
        lib.st3m_nav_output.argtypes = [ctypes.c_void_p, ctypes.POINTER(NavOutput)]
        lib.st3m_nav_get_state.argtypes = [ctypes.c_void_p, ctypes.c_float * 20]
        lib.st3m_nav_get_cov.argtypes = [ctypes.c_void_p, ctypes.c_float * (_N * _N)]
        lib.st3m_nav_get_diag.argtypes = [ctypes.c_void_p, ctypes.c_float * 20]
        _bound = lib
    return _bound


def c_default_config() -> NavConfig:
    """The C defaults (``st3m_nav_default_config``) as a :class:`NavConfig`."""
    c = _Config()
    _lib().st3m_nav_default_config(ctypes.byref(c))
    return NavConfig(**{f.name: float(getattr(c, f.name)) for f in fields(NavConfig)})


class CNav:
    """The C filter, with the same calls as :class:`st3m.nav.reference.NavReference`."""

    def __init__(self, cfg: NavConfig | None = None):
        lib = _lib()
        self._lib = lib
        self._buf = ctypes.create_string_buffer(int(lib.st3m_nav_sizeof()))
        cfg = cfg or c_default_config()
        c = _Config(**{f.name: getattr(cfg, f.name) for f in fields(NavConfig)})
        lib.st3m_nav_init(self._buf, ctypes.byref(c))

    def predict(self, accel_frd, gyro_frd, dt: float) -> bool:
        return bool(self._lib.st3m_nav_predict(self._buf, _F3(*accel_frd), _F3(*gyro_frd), dt))

    def fuse_pos(self, pos_ned, sigma, t_meas_us: int, now_us: int, corr_time_s: float = 0.0) -> bool:
        """A position sample; ``corr_time_s`` > 0: its error is correlated (the bias state), s."""
        return bool(
            self._lib.st3m_nav_fuse_pos_corr(
                self._buf, _F3(*pos_ned), _F3(*sigma), float(corr_time_s),
                int(t_meas_us) % 2**32, int(now_us) % 2**32,
            )
        )  # fmt: skip

    def fuse_vel(self, vel_ned, sigma, t_meas_us: int, now_us: int) -> bool:
        return bool(
            self._lib.st3m_nav_fuse_vel(
                self._buf, _F3(*vel_ned), _F3(*sigma), int(t_meas_us) % 2**32, int(now_us) % 2**32
            )
        )

    def _fuse1(self, fn, z: float, sigma: float, t_meas_us: int, now_us: int) -> bool:
        return bool(fn(self._buf, float(z), float(sigma), int(t_meas_us) % 2**32, int(now_us) % 2**32))

    def fuse_baro(self, alt_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A barometer sample: altitude up above its reference, m, 1-sigma m."""
        return self._fuse1(self._lib.st3m_nav_fuse_baro, alt_m, sigma_m, t_meas_us, now_us)

    def fuse_range(self, range_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A downward range finder sample: slant range to the ground, m, 1-sigma m."""
        return self._fuse1(self._lib.st3m_nav_fuse_range, range_m, sigma_m, t_meas_us, now_us)

    def fuse_height(self, pos_d_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A direct height sample, NED down m (resting on the ground at take-off: 0), 1-sigma m."""
        return self._fuse1(self._lib.st3m_nav_fuse_height, pos_d_m, sigma_m, t_meas_us, now_us)

    def state(self) -> np.ndarray:
        """The delayed state as 20 numbers: p, v, q, ba, bg, bb (the baro offset, m), bp (source bias, m)."""
        x = (ctypes.c_float * 20)()
        self._lib.st3m_nav_get_state(self._buf, x)
        return np.array(x, dtype=float)

    def output(self):
        """(p, v, q) at the newest IMU sample."""
        o = NavOutput()
        self._lib.st3m_nav_output(self._buf, ctypes.byref(o))
        return np.array(o.p, dtype=float), np.array(o.v, dtype=float), np.array(o.q, dtype=float)

    def diag(self) -> dict:
        """nis_pos, nis_vel and the counters (fused_pos, rej_pos, late, resets, ...)."""
        d = (ctypes.c_float * 20)()
        self._lib.st3m_nav_get_diag(self._buf, d)
        out = {
            "nis_pos": float(d[0]),
            "nis_vel": float(d[1]),
            "nis_baro": float(d[10]),
            "nis_rng": float(d[11]),
        }
        out.update({n: int(d[2 + i]) for i, n in enumerate(_DIAG_NAMES)})
        out.update({n: int(d[12 + i]) for i, n in enumerate(_DIAG2_NAMES)})
        return out

    def covariance(self) -> np.ndarray:
        """P (19 x 19) of the delayed state: dp, dv, dtheta, dba, dbg, dbb, dbp."""
        P = (ctypes.c_float * (_N * _N))()
        self._lib.st3m_nav_get_cov(self._buf, P)
        return np.array(P, dtype=float).reshape(_N, _N)
