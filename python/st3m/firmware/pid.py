"""``st3m_pid``, the on-board dual-loop PID, from the host build of the firmware core (ctypes).

The C port (``firmware/lib/st3m_core/src/st3m_pid.h``) of
:class:`st3m.control.pid.DualLoopPID` for one vehicle, in float32, is what the
vehicle flies in on-board mode when ``cfg.onboard_controller`` is ``pid``. This
binding runs it on the host for the parity test against the Python controller
and for the known-answer tests. :class:`PIDConfig` mirrors
``st3m_pid_config_t``; :func:`config_struct` fills it from the same table the
generated header is written from (:func:`st3m.firmware.pid_header.pid_config_values`).

:class:`CorePID` has the Python controller's call, ``command(state, targets)
-> (1, 5)``, so the two can be flown on the same states.
"""

from __future__ import annotations

import ctypes

import numpy as np

from st3m.control.pid import PIDGains
from st3m.errors import St3mError
from st3m.firmware.hostlib import load_core
from st3m.firmware.pid_header import FIELDS, pid_config_values
from st3m.sim.frames import rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import FlightState

__all__ = ["PIDConfig", "CorePID", "config_struct", "c_default_pid_config", "c_pid_config_valid"]

_F3 = ctypes.c_float * 3


class PIDConfig(ctypes.Structure):
    """Mirror of ``st3m_pid_config_t`` (every field a float, in :data:`~st3m.firmware.pid_header.FIELDS`
    order)."""

    _fields_ = [(name, ctypes.c_float) for name in FIELDS]


class _State(ctypes.Structure):
    _fields_ = [("pos", _F3), ("vel", _F3), ("q", ctypes.c_float * 4), ("omega", _F3)]


_bound: ctypes.CDLL | None = None


def _lib() -> ctypes.CDLL:
    global _bound
    if _bound is None:
        lib = load_core()
        lib.st3m_pid_sizeof.argtypes = [ctypes.c_int]
        lib.st3m_pid_sizeof.restype = ctypes.c_uint32
        if lib.st3m_pid_sizeof(1) != ctypes.sizeof(PIDConfig):
            raise St3mError(
                f"st3m_pid_config_t is {lib.st3m_pid_sizeof(1)} bytes, PIDConfig {ctypes.sizeof(PIDConfig)}; "
                "update FIELDS in python/st3m/firmware/pid_header.py to match st3m_pid.h"
            )
        lib.st3m_pid_default_config.argtypes = [ctypes.POINTER(PIDConfig)]
        lib.st3m_pid_config_valid.argtypes = [ctypes.POINTER(PIDConfig)]
        lib.st3m_pid_config_valid.restype = ctypes.c_bool
        lib.st3m_pid_reset.argtypes = [ctypes.c_void_p]
        lib.st3m_pid_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(PIDConfig), ctypes.POINTER(_State),
                                      _F3, ctypes.c_float, ctypes.c_float * 5,
                                      ctypes.POINTER(ctypes.c_bool)]  # fmt: skip
        lib.st3m_pid_step.restype = ctypes.c_bool
        _bound = lib
    return _bound


def config_struct(vehicle: VehicleParams, gains: PIDGains | None = None) -> PIDConfig:
    """The config the generated header would hold for ``vehicle`` and ``gains`` (default: the shipped
    gains file), refused with a clear error when the C core finds it invalid."""
    vals = pid_config_values(vehicle, gains)
    c = PIDConfig(*(vals[n] for n in FIELDS))
    if not c_pid_config_valid(c):
        raise St3mError(
            "st3m_pid_config_valid refused the PID config; check the gains file and the vehicle file"
        )
    return c


def c_default_pid_config() -> dict[str, float]:
    """The C defaults (``st3m_pid_default_config``: the generated header) by field name."""
    c = PIDConfig()
    _lib().st3m_pid_default_config(ctypes.byref(c))
    return {n: float(getattr(c, n)) for n in FIELDS}


def c_pid_config_valid(c: PIDConfig) -> bool:
    """``st3m_pid_config_valid``."""
    return bool(_lib().st3m_pid_config_valid(ctypes.byref(c)))


class CorePID:
    """The C PID for one vehicle: ``command(state, targets) -> (1, 5)`` as :class:`DualLoopPID`.

    Args:
        vehicle: the vehicle file's parameters (geometry, inertia, trim).
        gains: the gains (default: the shipped ``pid_gains.toml``).
        dt: the control period, s (the Python controller's 0.01).
    """

    name = "pid-c"

    def __init__(self, vehicle: VehicleParams, gains: PIDGains | None = None, dt: float = 0.01) -> None:
        lib = _lib()
        self._lib = lib
        self.config = config_struct(vehicle, gains)
        self.dt = float(dt)
        size = int(lib.st3m_pid_sizeof(0))
        self._mem = (ctypes.c_uint64 * ((size + 7) // 8))()
        self._p = ctypes.cast(self._mem, ctypes.c_void_p)
        self._state = _State()
        self._out = (ctypes.c_float * 5)()
        self._landed = ctypes.c_bool(False)
        self.landed = False
        self.reset(1)

    def reset(self, n: int = 1) -> None:
        """A fresh flight (one vehicle only)."""
        if n != 1:
            raise St3mError(f"the C PID flies one vehicle, not a batch of {n}")
        self._lib.st3m_pid_reset(self._p)

    def step(self, pos, vel_ned, quat, omega, target) -> np.ndarray:
        """One period on NED position (m), NED velocity (m/s), quaternion wxyz, body rates (rad/s) and
        the target (m NED) -> (5,) command; :attr:`landed` says whether the land detector idled it."""
        s = self._state
        for k in range(3):
            s.pos[k], s.vel[k], s.omega[k] = float(pos[k]), float(vel_ned[k]), float(omega[k])
        for k in range(4):
            s.q[k] = float(quat[k])
        tgt = _F3(*(float(x) for x in np.asarray(target, dtype=np.float64).reshape(3)))
        ok = self._lib.st3m_pid_step(self._p, ctypes.byref(self.config), ctypes.byref(s), tgt, self.dt,
                                     self._out, ctypes.byref(self._landed))  # fmt: skip
        if not ok:
            raise St3mError("st3m_pid_step refused its input (a non-finite state or target)")
        self.landed = bool(self._landed.value)
        return np.array(self._out[:], dtype=np.float64)

    def command(self, state: FlightState, targets: np.ndarray) -> np.ndarray:
        """:meth:`DualLoopPID.command` for one vehicle (the velocity turned to NED in float64)."""
        q = np.asarray(state.quat, dtype=np.float64).reshape(4)
        v_ned = rotmat(q) @ np.asarray(state.vel_body, dtype=np.float64).reshape(3)
        pos = np.asarray(state.pos, dtype=np.float64).reshape(3)
        w = np.asarray(state.omega, dtype=np.float64).reshape(3)
        return self.step(pos, v_ned, q, w, np.asarray(targets, dtype=np.float64).reshape(3))[None, :]
