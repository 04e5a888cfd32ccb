"""State estimate of the ground station: attitude and rates from TELEMETRY, position and velocity
from the position source, as the :class:`st3m.sim.plant.FlightState` every controller takes.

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

from st3m.link.position import PositionSample
from st3m.protocol import Telemetry
from st3m.sim.plant import FlightState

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


def _rot(q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """Row-major R(q), body -> NED (as st3m.sim.frames.rotmat), in plain floats (this runs every tick)."""
    return (
        1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2),
        2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1),
        2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2),
    )  # fmt: skip


class AidedAttitude:
    """Velocity-aided complementary filter at the telemetry rate (see the module docstring).

    Gains: ``kp`` (rad/s per unit direction error) pulls the tilt to the aided
    reference, ``ki`` (rad/s^2) learns the gyro bias. The accelerometer is
    trusted only while both specific forces are at least 2 m/s^2. Plain floats:
    it runs in the 100 Hz loop.
    """

    def __init__(self, kp: float = 2.0, ki: float = 0.1, g: float = 9.80665) -> None:
        self.kp, self.ki, self.g = kp, ki, g
        self.q: tuple[float, float, float, float] | None = None
        self.bias = [0.0, 0.0, 0.0]
        self._t_us: int | None = None
        self._v: tuple[float, float, float] | None = None
        self._v_t_us: int | None = None
        self._a = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.q = None
        self._t_us = None
        self._v = None

    def update(self, tel: Telemetry, sample: PositionSample, q_onboard) -> tuple[float, float, float, float]:
        vel = (float(sample.vel[0]), float(sample.vel[1]), float(sample.vel[2]))
        if self.q is None or self._t_us is None:
            self.q = (float(q_onboard[0]), float(q_onboard[1]), float(q_onboard[2]), float(q_onboard[3]))
            self._t_us = tel.time_us
            self._v, self._v_t_us = vel, sample.t_us
            return self.q
        dt = u32_diff_us(tel.time_us, self._t_us) * 1e-6
        self._t_us = tel.time_us
        if not 0.0 < dt <= 0.1:
            return self.q
        # acceleration from the position source's velocity (on its own clock when it has one)
        if self._v is not None:
            if sample.t_us is not None and self._v_t_us is not None:
                dv_t = u32_diff_us(sample.t_us, self._v_t_us) * 1e-6
            else:
                dv_t = dt
            if dv_t > 0:
                v0 = self._v
                self._a = ((vel[0] - v0[0]) / dv_t, (vel[1] - v0[1]) / dv_t, (vel[2] - v0[2]) / dv_t)
                self._v, self._v_t_us = vel, sample.t_us
        fx, fy, fz = self._a[0], self._a[1], self._a[2] - self.g
        bx, by, bz = tel.accel
        wx, wy, wz = tel.gyro
        q0, q1, q2, q3 = self.q
        nf = math.sqrt(fx * fx + fy * fy + fz * fz)
        nb = math.sqrt(bx * bx + by * by + bz * bz)
        if nf > 2.0 and 2.0 < nb < 1e4:
            r = _rot(q0, q1, q2, q3)
            # where the estimate expects the specific force, body frame: R^T f / |f|
            px = (r[0] * fx + r[3] * fy + r[6] * fz) / nf
            py = (r[1] * fx + r[4] * fy + r[7] * fz) / nf
            pz = (r[2] * fx + r[5] * fy + r[8] * fz) / nf
            mx, my, mz = bx / nb, by / nb, bz / nb
            ex, ey, ez = my * pz - mz * py, mz * px - mx * pz, mx * py - my * px  # measured x expected
            b = self.bias
            b[0] += self.ki * ex * dt
            b[1] += self.ki * ey * dt
            b[2] += self.ki * ez * dt
            wx += self.kp * ex + b[0]
            wy += self.kp * ey + b[1]
            wz += self.kp * ez + b[2]
        hx, hy, hz = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt
        n0 = q0 - q1 * hx - q2 * hy - q3 * hz
        n1 = q1 + q0 * hx + q2 * hz - q3 * hy
        n2 = q2 + q0 * hy - q1 * hz + q3 * hx
        n3 = q3 + q0 * hz + q1 * hy - q2 * hx
        n = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
        self.q = (n0 / n, n1 / n, n2 / n, n3 / n)
        return self.q


def estimate(tel: Telemetry, sample: PositionSample, aided: AidedAttitude | None = None) -> Estimate | None:
    """None when the telemetry attitude or rates are unusable (non-finite, zero quaternion)."""
    q0, q1, q2, q3 = tel.quat
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if not math.isfinite(n) or n < 0.5 or not all(map(math.isfinite, tel.gyro)):
        return None
    q = (q0 / n, q1 / n, q2 / n, q3 / n)
    if aided is not None:
        q = aided.update(tel, sample, q)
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
