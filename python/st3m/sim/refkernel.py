"""A plain numba kernel of the paper model, the yardstick ``st3m bench sim`` times the physics against.

It is written the simple way, independently of :mod:`st3m.sim.dynamics`: one airframe for all
vehicles (its constants as scalar arguments, no parameter table, no model switches), the state in
local variables, RK4 over ``n_sub`` substeps with instantaneous actuators and the paper's rotor
forces and moments (``SimOptions.paper()``). It is not used to simulate anything: it shows what the
batched, per-vehicle-parameter kernel costs over the least a kernel of the same model can do
(``tests/test_sim_refkernel.py`` checks that both compute the same states).
"""

from __future__ import annotations

import math

import numba as nb

from st3m.sim.params import G, VehicleParams

__all__ = ["paper_reference_step", "paper_constants"]


def paper_constants(vehicle: VehicleParams) -> tuple[float, ...]:
    """(m, ixx, iyy, izz, k_f, k_m, omega_max, l1, l2, l3, g) of ``vehicle`` in SI units."""
    v = vehicle
    return (v.mass.mass_kg, v.mass.ixx_kgm2, v.mass.iyy_kgm2, v.mass.izz_kgm2, v.k_f, v.k_m,
            v.rotor.omega_max_rad_s, v.geometry.l1_m, v.geometry.l2_m, v.geometry.l3_m, G)  # fmt: skip


@nb.njit(inline="always", fastmath=True)
def _f(s, t1, t2, t3, s1, c1, s2, c2, k):
    u, v, w = s[3], s[4], s[5]
    q0, q1, q2, q3 = s[6], s[7], s[8], s[9]
    p, q, r = s[10], s[11], s[12]
    m, ixx, iyy, izz, _kf, km, _om, l1, l2, l3, g = k
    r00 = 1 - 2 * (q2 * q2 + q3 * q3)
    r01 = 2 * (q1 * q2 - q0 * q3)
    r02 = 2 * (q1 * q3 + q0 * q2)
    r10 = 2 * (q1 * q2 + q0 * q3)
    r11 = 1 - 2 * (q1 * q1 + q3 * q3)
    r12 = 2 * (q2 * q3 - q0 * q1)
    r20 = 2 * (q1 * q3 - q0 * q2)
    r21 = 2 * (q2 * q3 + q0 * q1)
    r22 = 1 - 2 * (q1 * q1 + q2 * q2)
    fx = t2 * s1 + t3 * s2
    fz = -(t2 * c1 + t3 * c2 + t1)
    mx = -l3 * (t2 * c1 - t3 * c2)
    my = -l2 * (t2 * c1 + t3 * c2) + l1 * t1
    kfw = km / _kf  # K_M Omega^2 = (K_M / K_F) T
    mz = l3 * (t2 * s1 + t3 * s2) - kfw * t1 + kfw * (t2 * c1 - t3 * c2)
    return (
        r00 * u + r01 * v + r02 * w,
        r10 * u + r11 * v + r12 * w,
        r20 * u + r21 * v + r22 * w,
        fx / m + r20 * g - (q * w - r * v),
        r21 * g - (r * u - p * w),
        fz / m + r22 * g - (p * v - q * u),
        0.5 * (-q1 * p - q2 * q - q3 * r),
        0.5 * (q0 * p + q2 * r - q3 * q),
        0.5 * (q0 * q - q1 * r + q3 * p),
        0.5 * (q0 * r + q1 * q - q2 * p),
        (mx - (izz - iyy) * q * r) / ixx,
        (my - (ixx - izz) * p * r) / iyy,
        (mz - (iyy - ixx) * p * q) / izz,
    )


@nb.njit(fastmath=True)
def paper_reference_step(X, CMD, k, dt, n_sub, SF):
    """Advance states ``X`` (N, 18) in place by ``dt`` under commands ``CMD`` (N, 5), paper model.

    ``k``: :func:`paper_constants`; ``n_sub`` RK4 substeps. Rotor speeds and tilts are set to the
    command (instantaneous actuators), as ``SimOptions.paper()`` does. Writes the specific force
    (N, 3) at the end of the step into ``SF``, as :func:`st3m.sim.dynamics.step_inplace` does.
    """
    kf, om = k[4], k[6]
    h = dt / n_sub
    for i in range(X.shape[0]):
        w1, w2, w3 = CMD[i, 0] * om, CMD[i, 1] * om, CMD[i, 2] * om
        mu1, mu2 = CMD[i, 3], CMD[i, 4]
        t1, t2, t3 = kf * w1 * w1, kf * w2 * w2, kf * w3 * w3
        s1, c1, s2, c2 = math.sin(mu1), math.cos(mu1), math.sin(mu2), math.cos(mu2)
        s = (X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5], X[i, 6], X[i, 7], X[i, 8], X[i, 9],
             X[i, 10], X[i, 11], X[i, 12])  # fmt: skip
        for _ in range(n_sub):
            a = _f(s, t1, t2, t3, s1, c1, s2, c2, k)
            s2_ = (s[0] + 0.5 * h * a[0], s[1] + 0.5 * h * a[1], s[2] + 0.5 * h * a[2],
                   s[3] + 0.5 * h * a[3], s[4] + 0.5 * h * a[4], s[5] + 0.5 * h * a[5],
                   s[6] + 0.5 * h * a[6], s[7] + 0.5 * h * a[7], s[8] + 0.5 * h * a[8],
                   s[9] + 0.5 * h * a[9], s[10] + 0.5 * h * a[10], s[11] + 0.5 * h * a[11],
                   s[12] + 0.5 * h * a[12])  # fmt: skip
            b = _f(s2_, t1, t2, t3, s1, c1, s2, c2, k)
            s3_ = (s[0] + 0.5 * h * b[0], s[1] + 0.5 * h * b[1], s[2] + 0.5 * h * b[2],
                   s[3] + 0.5 * h * b[3], s[4] + 0.5 * h * b[4], s[5] + 0.5 * h * b[5],
                   s[6] + 0.5 * h * b[6], s[7] + 0.5 * h * b[7], s[8] + 0.5 * h * b[8],
                   s[9] + 0.5 * h * b[9], s[10] + 0.5 * h * b[10], s[11] + 0.5 * h * b[11],
                   s[12] + 0.5 * h * b[12])  # fmt: skip
            c = _f(s3_, t1, t2, t3, s1, c1, s2, c2, k)
            s4_ = (s[0] + h * c[0], s[1] + h * c[1], s[2] + h * c[2], s[3] + h * c[3], s[4] + h * c[4],
                   s[5] + h * c[5], s[6] + h * c[6], s[7] + h * c[7], s[8] + h * c[8], s[9] + h * c[9],
                   s[10] + h * c[10], s[11] + h * c[11], s[12] + h * c[12])  # fmt: skip
            d = _f(s4_, t1, t2, t3, s1, c1, s2, c2, k)
            e = h / 6.0
            n0 = s[6] + e * (a[6] + 2 * b[6] + 2 * c[6] + d[6])
            n1 = s[7] + e * (a[7] + 2 * b[7] + 2 * c[7] + d[7])
            n2 = s[8] + e * (a[8] + 2 * b[8] + 2 * c[8] + d[8])
            n3 = s[9] + e * (a[9] + 2 * b[9] + 2 * c[9] + d[9])
            nq = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
            s = (s[0] + e * (a[0] + 2 * b[0] + 2 * c[0] + d[0]),
                 s[1] + e * (a[1] + 2 * b[1] + 2 * c[1] + d[1]),
                 s[2] + e * (a[2] + 2 * b[2] + 2 * c[2] + d[2]),
                 s[3] + e * (a[3] + 2 * b[3] + 2 * c[3] + d[3]),
                 s[4] + e * (a[4] + 2 * b[4] + 2 * c[4] + d[4]),
                 s[5] + e * (a[5] + 2 * b[5] + 2 * c[5] + d[5]),
                 n0 / nq, n1 / nq, n2 / nq, n3 / nq,
                 s[10] + e * (a[10] + 2 * b[10] + 2 * c[10] + d[10]),
                 s[11] + e * (a[11] + 2 * b[11] + 2 * c[11] + d[11]),
                 s[12] + e * (a[12] + 2 * b[12] + 2 * c[12] + d[12]))  # fmt: skip
        for j in range(13):
            X[i, j] = s[j]
        X[i, 13], X[i, 14], X[i, 15], X[i, 16], X[i, 17] = w1, w2, w3, mu1, mu2
        SF[i, 0] = (t2 * s1 + t3 * s2) / k[0]
        SF[i, 1] = 0.0
        SF[i, 2] = -(t2 * c1 + t3 * c2 + t1) / k[0]
