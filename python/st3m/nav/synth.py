"""Synthetic truth and IMU for the navigation filter: a reference flown kinematically.

:func:`kinematic_truth` turns a :class:`~st3m.planning.trajectories.Trajectory`
(e.g. the built-in ``transition``) into a 1 kHz truth that is exactly
consistent with its own IMU: the reference's acceleration (second
differences of its 100 Hz samples, linearly interpolated) is integrated into
velocity and position, and the attitude is the one a multirotor needs to
produce it: thrust (body -z) along ``g - a``, yaw held at ``yaw_rad``. The
gyro is the rotation between consecutive attitudes over dt, the
accelerometer the specific force ``R' (a - g)``. This is not the tilt-rotor's
own attitude in forward flight (the wing carries it there), but it spans the
same accelerations (3.75 m/s^2 peak in ``transition``) and tilts, which is
what the filter has to follow; it needs no controller and no plant.

:func:`imu_samples` adds the vehicle file's IMU errors: a turn-on bias drawn
once and white noise. The ``[imu]`` noise levels are per sample at 100 Hz,
so per sample at ``rate_hz`` they are scaled by ``sqrt(rate_hz / 100)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError
from st3m.sim.params import Imu

__all__ = ["Truth", "kinematic_truth", "imu_samples", "GRAVITY"]

GRAVITY = 9.80665


@dataclass(frozen=True)
class Truth:
    """Truth at ``rate_hz``: t (K,) s, pos/vel/acc (K, 3) NED, q (K, 4) body->NED,
    f_body (K, 3) specific force m/s^2 and w_body (K, 3) rad/s over [t_k, t_k+1]."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    q: np.ndarray
    f_body: np.ndarray
    w_body: np.ndarray
    rate_hz: float


def _rot_to_quat(R: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotation matrices -> (K, 4) quaternions (w >= 0), Shepperd's method via w."""
    w = 0.5 * np.sqrt(np.maximum(1.0 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2], 1e-12))
    x = (R[:, 2, 1] - R[:, 1, 2]) / (4 * w)
    y = (R[:, 0, 2] - R[:, 2, 0]) / (4 * w)
    z = (R[:, 1, 0] - R[:, 0, 1]) / (4 * w)
    q = np.stack([w, x, y, z], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _quat_conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """conj(a) * b, row-wise."""
    w1, x1, y1, z1 = a[:, 0], -a[:, 1], -a[:, 2], -a[:, 3]
    w2, x2, y2, z2 = b.T
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=1,
    )


def kinematic_truth(traj, rate_hz: float = 1000.0, yaw_rad: float = 0.0, t_end: float | None = None) -> Truth:
    """The trajectory flown kinematically at ``rate_hz`` (see the module docstring)."""
    if not 100.0 <= rate_hz <= 10000.0:
        raise St3mError(f"IMU rate must be 100-10000 Hz, got {rate_hz}")
    t_end = traj.duration if t_end is None else min(float(t_end), traj.duration)
    dt = 1.0 / rate_hz
    h = 0.01
    tr = np.arange(0.0, t_end + 2 * h, h)
    pr = traj.at(tr)
    ar = np.zeros_like(pr)
    ar[1:-1] = (pr[2:] - 2 * pr[1:-1] + pr[:-2]) / h**2
    t = np.arange(int(round(t_end * rate_hz))) * dt
    acc = np.stack([np.interp(t, tr, ar[:, i]) for i in range(3)], axis=1)
    vel = np.zeros_like(acc)
    vel[1:] = np.cumsum(acc[:-1], axis=0) * dt
    pos = np.zeros_like(acc)
    pos[1:] = np.cumsum(vel[:-1] * dt + 0.5 * acc[:-1] * dt * dt, axis=0)
    pos += pr[0]
    # attitude: body z (down) along a - g, body x towards yaw_rad in the horizontal plane
    f_n = acc - np.array([0.0, 0.0, GRAVITY])
    zb = -f_n / np.linalg.norm(f_n, axis=1, keepdims=True)
    head = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    xb = head - (zb @ head)[:, None] * zb
    xb /= np.linalg.norm(xb, axis=1, keepdims=True)
    yb = np.cross(zb, xb)
    R = np.stack([xb, yb, zb], axis=2)  # columns: body axes in NED
    q = _rot_to_quat(R)
    dq = _quat_conj_mul(q[:-1], q[1:])
    dq *= np.sign(dq[:, :1] + 1e-300)
    s = np.linalg.norm(dq[:, 1:], axis=1)
    ang = 2.0 * np.arctan2(s, dq[:, 0])
    k = np.where(s > 1e-12, ang / np.maximum(s, 1e-300), 2.0)
    w = np.zeros_like(acc)
    w[:-1] = dq[:, 1:] * k[:, None] / dt
    f_body = np.einsum("kji,kj->ki", R, f_n)
    return Truth(t, pos, vel, acc, q, f_body, w, rate_hz)


def imu_samples(truth: Truth, imu: Imu, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(accel, gyro, accel_bias, gyro_bias): the truth read by the vehicle file's IMU."""
    scale = np.sqrt(truth.rate_hz / 100.0)
    ba = rng.normal(size=3) * imu.accel_bias_m_s2
    bg = rng.normal(size=3) * imu.gyro_bias_rad_s
    k = len(truth.t)
    accel = truth.f_body + ba + rng.normal(size=(k, 3)) * imu.accel_noise_m_s2 * scale
    gyro = truth.w_body + bg + rng.normal(size=(k, 3)) * imu.gyro_noise_rad_s * scale
    return accel, gyro, ba, bg
