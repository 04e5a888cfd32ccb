"""Tilt-aware mixer: body force and moments -> the five actuators (3 throttles, 2 tilts).

Inverts the simulator's rotor model (:mod:`st3m.sim.dynamics`, correct
rigid-body model with reaction torques) for small differential tilt. Inputs
per vehicle: rotor thrust ``T`` (N) along the direction ``gamma`` (rad,
tilted forward from body -z in the body x-z plane) and body moments
``M = (Mx, My, Mz)`` (N m). With thrusts ``t_i = K_F Omega_i^2``, common rear
tilt ``mu``, sum and difference of the rear thrusts ``S = t2 + t3``,
``D = t2 - t3`` and differential tilt ``delta`` (``mu_1 = mu + delta``,
``mu_2 = mu - delta``)::

    Fx = S sin mu                    = T sin gamma
    Fu = t1 + S cos mu               = T cos gamma     (upward)
    My = l1 t1 - l2 S cos mu
    Mx = -c sin mu q S + (-l3 cos mu - c h sin mu) D + (l3 sin mu - c h cos mu) S delta
    Mz = c s1 t1 + c q cos mu S + (-l3 sin mu + c h cos mu) D - (l3 cos mu + c h sin mu) S delta

with ``c = K_M / K_F``, spins ``s_i``, ``h = (s2 - s3)/2``, ``q = (s2 + s3)/2``.
The first three give ``t1``, ``S`` and ``mu`` in closed form; the last two are
a 2x2 linear system in ``(D, delta)`` whose determinant is
``-S (l3^2 + c^2)`` for opposite rear spins, so it is never singular in flight:
at mu = 0 roll comes from D and yaw from delta, at mu = 90 deg the roles swap.
This is the tilt-awareness: one allocation valid from hover to cruise.
Thrusts are clipped at >= 0 and throttles at [0, 1], tilts to the servo travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.sim.params import VehicleParams

__all__ = ["MixerGeometry", "mix", "mix_row", "geo_array"]


@dataclass(frozen=True)
class MixerGeometry:
    """Vehicle constants the mixer needs (from the vehicle file; SI units)."""

    l1_m: float
    l2_m: float
    l3_m: float
    k_f: float  # N s^2 / rad^2
    c_m: float  # K_M / K_F, m
    spin: tuple[int, int, int]
    omega_max_rad_s: float
    mu_min: float  # rad
    mu_max: float  # rad
    max_delta_rad: float = 0.5

    @classmethod
    def from_vehicle(cls, v: VehicleParams) -> MixerGeometry:
        g = v.geometry
        return cls(g.l1_m, g.l2_m, g.l3_m, v.k_f, v.rotor.k_m_over_k_f_m, v.rotor.spins,
                   v.rotor.omega_max_rad_s, v.servo.mu_min, v.servo.mu_max)  # fmt: skip

    @property
    def gamma_max(self) -> float:
        """rad, the largest thrust-direction tilt reachable with balanced pitch moment (mu = 85 deg)."""
        mu = min(self.mu_max, math.radians(85.0))
        return math.atan(math.tan(mu) * self.l2_m / (self.l1_m + self.l2_m) * (self.l1_m / self.l2_m))


def mix(thrust_n: np.ndarray, gamma: np.ndarray, moments: np.ndarray, geo: MixerGeometry) -> np.ndarray:
    """(N,) N, (N,) rad, (N, 3) N m -> (N, 5) commands (throttle 0..1 x3, tilt rad x2)."""
    T = np.ascontiguousarray(thrust_n, dtype=np.float64).reshape(-1)
    g = np.ascontiguousarray(np.broadcast_to(np.asarray(gamma, dtype=np.float64), T.shape))
    M = np.ascontiguousarray(np.broadcast_to(np.asarray(moments, dtype=np.float64), (T.shape[0], 3)))
    out = np.empty((T.shape[0], 5))
    _mix(T, g, M, geo_array(geo), out)
    return out


@nb.njit(cache=True)
def _mix(T, g, M, geo, out):
    for i in range(T.shape[0]):
        mix_row(T[i], g[i], M[i, 0], M[i, 1], M[i, 2], geo, out[i])


def geo_array(geo: MixerGeometry) -> np.ndarray:
    """The geometry as the kernel's float64 array: l1, l2, l3, c, s1, s2, s3, t_max, mu_min, mu_max,
    max_delta."""
    t_max = geo.k_f * geo.omega_max_rad_s**2
    return np.array([geo.l1_m, geo.l2_m, geo.l3_m, geo.c_m, *map(float, geo.spin), t_max, geo.mu_min,
                     geo.mu_max, geo.max_delta_rad])  # fmt: skip


@nb.njit(cache=True)
def _clip(x, lo, hi):
    """np.clip of one float (NaN stays NaN)."""
    return lo if x < lo else (hi if x > hi else x)


@nb.njit(cache=True)
def _max(x, lo):
    """np.maximum of one float and a bound (NaN stays NaN)."""
    return lo if x < lo else x


@nb.njit(cache=True)
def mix_row(T, g, mx, my, mz, geo, out):
    """One vehicle of :func:`mix` (compiled; the PID's kernel calls it): writes out[0:5]."""
    l1, l2, l3, c = geo[0], geo[1], geo[2], geo[3]
    s1, s2, s3 = geo[4], geo[5], geo[6]
    h, q = 0.5 * (s2 - s3), 0.5 * (s2 + s3)
    fx = T * math.sin(g)
    fu = T * math.cos(g)
    t1 = _max((l2 * fu + my) / (l1 + l2), 0.0)
    cz = _max((l1 * fu - my) / (l1 + l2), 1e-3 * abs(fx) + 1e-6)  # S cos mu > 0
    S = math.hypot(cz, fx)
    mu = math.atan2(fx, cz)
    sm, cm = math.sin(mu), math.cos(mu)
    a11 = -l3 * cm - c * h * sm
    a12 = (l3 * sm - c * h * cm) * S
    a21 = -l3 * sm + c * h * cm
    a22 = -(l3 * cm + c * h * sm) * S
    b1 = mx + c * sm * q * S
    b2 = mz - c * s1 * t1 - c * q * cm * S
    det = a11 * a22 - a12 * a21
    if abs(det) < 1e-12:
        det = 1e-12
    D = (b1 * a22 - a12 * b2) / det
    delta = (a11 * b2 - a21 * b1) / det
    D = _clip(D, -S, S)
    delta = _clip(delta, -geo[10], geo[10])
    tmax = geo[7]
    out[0] = math.sqrt(_clip(t1 / tmax, 0.0, 1.0))
    out[1] = math.sqrt(_clip(0.5 * (S + D) / tmax, 0.0, 1.0))
    out[2] = math.sqrt(_clip(0.5 * (S - D) / tmax, 0.0, 1.0))
    out[3] = _clip(mu + delta, geo[8], geo[9])
    out[4] = _clip(mu - delta, geo[8], geo[9])
