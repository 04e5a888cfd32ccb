"""State estimate of the ground station: attitude and rates from TELEMETRY, position and velocity
from the position source, as the :class:`st3m.sim.plant.FlightState` every controller takes.

* ``"aided"`` (the default) is not here: the whole state (position, velocity,
  attitude, gyro bias) comes from the navigation filter ``st3m_nav`` run on the
  TELEMETRY IMU and the position samples (:class:`st3m.link.navstate.GroundNav`),
  which aids the attitude with the accelerometer against its own velocity
  model; nothing differentiates a raw velocity.
* ``"onboard"`` (:func:`estimate`): the attitude is the on-board Mahony filter's
  (TELEMETRY ``quat``). It can only assume a specific force ``f = -g e_z``, so
  during a sustained acceleration it leans towards the apparent gravity (the
  transition's 3.75 m/s^2 is 21 deg of pitch).
* body rates: the gyro (TELEMETRY ``gyro``);
* position: the newest position sample, moved to the TELEMETRY instant with its velocity
  when both carry the vehicle's clock (at most 100 ms apart), else taken as it is;
* body velocity: the sample's NED velocity rotated into the body frame by the attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.link.position import PositionSample
from st3m.protocol import Telemetry
from st3m.sim.plant import FlightState

__all__ = ["Estimate", "estimate", "u32_diff_us", "ATTITUDE_SOURCES"]

ATTITUDE_SOURCES = ("aided", "onboard")

_MAX_EXTRAPOLATE_US = 100_000


def u32_diff_us(a: int, b: int) -> int:
    """Signed ``a - b`` of two wrapping u32 microsecond clocks."""
    d = (a - b) & 0xFFFFFFFF
    return d - (1 << 32) if d >= (1 << 31) else d


@dataclass(frozen=True, slots=True)
class Estimate:
    state: FlightState  # arrays (1, ...)
    vel_ned: np.ndarray  # (3,)
    rotmat: np.ndarray  # (3, 3)
    sample_lag_us: int  # telemetry time - position sample time (0 if unknown)


def _rot(q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """Row-major R(q), body -> NED (as st3m.sim.frames.rotmat), in plain floats (this runs every tick)."""
    return (
        1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2),
        2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1),
        2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2),
    )  # fmt: skip


def estimate(tel: Telemetry, sample: PositionSample) -> Estimate | None:
    """None when the telemetry attitude or rates are unusable (non-finite, zero quaternion)."""
    q0, q1, q2, q3 = tel.quat
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if not math.isfinite(n) or n < 0.5 or not all(map(math.isfinite, tel.gyro)):
        return None
    q = (q0 / n, q1 / n, q2 / n, q3 / n)
    r = _rot(*q)
    R = np.array(r).reshape(3, 3)
    lag = 0
    pos = sample.pos
    if sample.vehicle_clock and sample.t_us is not None:
        lag = u32_diff_us(tel.time_us, sample.t_us)
        if abs(lag) <= _MAX_EXTRAPOLATE_US:
            pos = pos + sample.vel * (lag * 1e-6)
    v_body = R.T @ sample.vel
    st = FlightState(pos=pos[None, :], vel_body=v_body[None, :], quat=np.array([q]),
                     omega=np.array([tel.gyro], dtype=np.float64))  # fmt: skip
    return Estimate(st, sample.vel.copy(), R, lag)
