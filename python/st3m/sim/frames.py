"""Rotations for the project's one frame convention (see :mod:`st3m.sim.dynamics`).

Quaternions are ``(w, x, y, z)`` and rotate body (FRD) vectors into NED.
Euler angles are the aerospace ZYX sequence (yaw psi, pitch theta, roll phi),
in radians. All functions are batched over a leading axis.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "quat_from_euler",
    "quat_from_euler1",
    "euler_from_quat",
    "rotmat",
    "rotmat9",
    "quat_mul",
    "quat_normalize",
]


@nb.njit(inline="always", cache=True)
def quat_from_euler1(roll, pitch, yaw):
    """(w, x, y, z) of the aerospace ZYX angles (rad), body -> NED (:func:`quat_from_euler`, compiled)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@nb.njit(cache=True)
def _quat_from_euler_rows(roll, pitch, yaw, out):
    for i in range(roll.shape[0]):
        q = quat_from_euler1(roll[i], pitch[i], yaw[i])
        for j in range(4):
            out[i, j] = q[j]


def quat_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(…,) angles in rad -> (…, 4) quaternion (w, x, y, z), body -> NED."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (roll, pitch, yaw)))
    shape = r.shape
    f = np.ascontiguousarray
    out = np.empty((r.size, 4))
    _quat_from_euler_rows(f(r.ravel()), f(p.ravel()), f(y.ravel()), out)
    return out.reshape(shape + (4,))


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(…, 4) quaternion -> (…, 3) (roll, pitch, yaw) in rad; pitch clipped at +-90 deg."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


@nb.njit(inline="always", cache=True)
def rotmat9(w, x, y, z):
    """R of the unit quaternion (w, x, y, z) as a row-major 9-tuple (compiled code's :func:`rotmat`)."""
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


@nb.njit(cache=True)
def _rotmat_rows(q: np.ndarray, r: np.ndarray) -> None:
    for i in range(q.shape[0]):
        m = rotmat9(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        for j in range(3):
            for k in range(3):
                r[i, j, k] = m[3 * j + k]


def rotmat(q: np.ndarray) -> np.ndarray:
    """(…, 4) unit quaternion -> (…, 3, 3) rotation matrix R with v_ned = R v_body."""
    q = np.asarray(q, dtype=np.float64)
    flat = np.ascontiguousarray(q.reshape(-1, 4))
    r = np.empty((flat.shape[0], 3, 3))
    _rotmat_rows(flat, r)
    return r.reshape(q.shape[:-1] + (3, 3))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b, batched over the leading axes."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
rotmat(np.array([[1.0, 0.0, 0.0, 0.0]]))
