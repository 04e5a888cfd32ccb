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

import numpy as np

from st3m.sim.params import VehicleParams

__all__ = ["MixerGeometry", "mix"]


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
    T = np.asarray(thrust_n, dtype=np.float64)
    g = np.asarray(gamma, dtype=np.float64)
    M = np.asarray(moments, dtype=np.float64)
    l1, l2, l3, c = geo.l1_m, geo.l2_m, geo.l3_m, geo.c_m
    s1, s2, s3 = geo.spin
    h, q = 0.5 * (s2 - s3), 0.5 * (s2 + s3)
    fx = T * np.sin(g)
    fu = T * np.cos(g)
    t1 = np.maximum((l2 * fu + M[:, 1]) / (l1 + l2), 0.0)
    cz = np.maximum((l1 * fu - M[:, 1]) / (l1 + l2), 1e-3 * np.abs(fx) + 1e-6)  # S cos mu > 0
    S = np.hypot(cz, fx)
    mu = np.arctan2(fx, cz)
    sm, cm = np.sin(mu), np.cos(mu)
    a11 = -l3 * cm - c * h * sm
    a12 = (l3 * sm - c * h * cm) * S
    a21 = -l3 * sm + c * h * cm
    a22 = -(l3 * cm + c * h * sm) * S
    b1 = M[:, 0] + c * sm * q * S
    b2 = M[:, 2] - c * s1 * t1 - c * q * cm * S
    det = a11 * a22 - a12 * a21
    det = np.where(np.abs(det) < 1e-12, 1e-12, det)
    D = (b1 * a22 - a12 * b2) / det
    delta = (a11 * b2 - a21 * b1) / det
    D = np.clip(D, -S, S)
    delta = np.clip(delta, -geo.max_delta_rad, geo.max_delta_rad)
    t = np.stack([t1, 0.5 * (S + D), 0.5 * (S - D)], axis=1)
    tmax = geo.k_f * geo.omega_max_rad_s**2
    out = np.empty((T.shape[0], 5))
    out[:, 0:3] = np.sqrt(np.clip(t / tmax, 0.0, 1.0))
    out[:, 3] = np.clip(mu + delta, geo.mu_min, geo.mu_max)
    out[:, 4] = np.clip(mu - delta, geo.mu_min, geo.mu_max)
    return out
