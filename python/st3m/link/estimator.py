"""State estimate of the ground station: attitude and rates from TELEMETRY, position and velocity
from the position source, as the :class:`st3m.eval.controllers.FlightState` every controller takes.

* attitude, ``"aided"`` (the default): a complementary filter on the ground
  (:class:`AidedAttitude`) that integrates the TELEMETRY gyro and corrects the
  tilt with the TELEMETRY accelerometer against the specific force the
  position source implies, ``f = dv/dt - g e_z`` (NED). The on-board Mahony
  filter (``"onboard"``: TELEMETRY ``quat``) can only assume ``f = -g e_z``, so
  during a sustained acceleration it leans towards the apparent gravity (the
  transition's 3.75 m/s^2 is 21 deg of pitch); with the velocity known the
  ground station does not have to. Started from the on-board quaternion.
* body rates: the gyro (TELEMETRY ``gyro``);
* position: the newest position sample, moved to the TELEMETRY instant with its velocity
  when both carry the vehicle's clock (at most 100 ms apart), else taken as it is;
* body velocity: the sample's NED velocity rotated into the body frame by the attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.eval.controllers import FlightState
from st3m.link.position import PositionSample
from st3m.protocol import Telemetry
from st3m.sim.frames import rotmat

__all__ = ["Estimate", "estimate", "u32_diff_us", "AidedAttitude", "ATTITUDE_SOURCES"]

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


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])  # fmt: skip


class AidedAttitude:
    """Velocity-aided complementary filter at the telemetry rate (see the module docstring).

    Gains: ``kp`` (rad/s per unit direction error) pulls the tilt to the aided
    reference, ``ki`` (rad/s^2) learns the gyro bias. The accelerometer is
    trusted only while the reference specific force is at least 2 m/s^2.
    """

    def __init__(self, kp: float = 2.0, ki: float = 0.1, g: float = 9.80665) -> None:
        self.kp, self.ki, self.g = kp, ki, g
        self.q: np.ndarray | None = None
        self.bias = np.zeros(3)
        self._t_us: int | None = None
        self._v: np.ndarray | None = None
        self._v_t_us: int | None = None
        self._a = np.zeros(3)

    def reset(self) -> None:
        self.q = None
        self._t_us = None
        self._v = None

    def update(self, tel: Telemetry, sample: PositionSample, q_onboard: np.ndarray) -> np.ndarray:
        if self.q is None or self._t_us is None:
            self.q = q_onboard.copy()
            self._t_us = tel.time_us
            self._v, self._v_t_us = sample.vel.copy(), sample.t_us
            return self.q
        dt = u32_diff_us(tel.time_us, self._t_us) * 1e-6
        self._t_us = tel.time_us
        if not 0.0 < dt <= 0.1:
            return self.q
        # acceleration from the position source's velocity (its own clock when it has one)
        if self._v is not None and sample.t_us is not None and self._v_t_us is not None:
            dv_t = u32_diff_us(sample.t_us, self._v_t_us) * 1e-6
            if dv_t > 0:
                self._a = (sample.vel - self._v) / dv_t
                self._v, self._v_t_us = sample.vel.copy(), sample.t_us
        elif self._v is not None:
            self._a = (sample.vel - self._v) / dt
            self._v = sample.vel.copy()
        f_n = self._a - np.array([0.0, 0.0, self.g])
        f_b = np.array(tel.accel, dtype=np.float64)
        w = np.array(tel.gyro, dtype=np.float64)
        q = self.q
        nf, nb = float(np.linalg.norm(f_n)), float(np.linalg.norm(f_b))
        corr = np.zeros(3)
        if nf > 2.0 and nb > 2.0 and math.isfinite(nb):
            R = rotmat(q[None, :])[0]
            p_b = R.T @ (f_n / nf)  # where the estimate expects the specific force, body
            e = np.cross(f_b / nb, p_b)
            self.bias += self.ki * e * dt
            corr = self.kp * e + self.bias
        wc = w + corr
        q = _qmul(q, np.array([1.0, 0.5 * wc[0] * dt, 0.5 * wc[1] * dt, 0.5 * wc[2] * dt]))
        self.q = q / np.linalg.norm(q)
        return self.q


def estimate(tel: Telemetry, sample: PositionSample, aided: AidedAttitude | None = None) -> Estimate | None:
    """None when the telemetry attitude is unusable (non-finite or zero quaternion)."""
    q = np.array(tel.quat, dtype=np.float64)
    n = float(np.sqrt(q @ q))
    if not math.isfinite(n) or n < 0.5:
        return None
    q /= n
    if aided is not None:
        q = aided.update(tel, sample, q)
    gyro = np.array(tel.gyro, dtype=np.float64)
    if not np.isfinite(gyro).all():
        return None
    R = rotmat(q[None, :])[0]
    lag = 0
    pos = sample.pos
    if sample.vehicle_clock and sample.t_us is not None:
        lag = u32_diff_us(tel.time_us, sample.t_us)
        if abs(lag) <= _MAX_EXTRAPOLATE_US:
            pos = pos + sample.vel * (lag * 1e-6)
    v_body = R.T @ sample.vel
    st = FlightState(pos=pos[None, :], vel_body=v_body[None, :], quat=q[None, :], omega=gyro[None, :])
    return Estimate(st, sample.vel.copy(), R, lag)
