"""6-DOF dynamics of the tri-rotor tilt VTOL: one batched implementation.

Frame convention (the whole project uses it)
-------------------------------------------
* Earth frame **NED**: x north (forward), y east, z down; altitude = -z.
  Ground is the plane z = 0.
* Body frame **FRD**: x forward (nose), y right, z down; origin at the CG.
* Attitude quaternion ``q = (w, x, y, z)``, scalar first, rotating body
  vectors into NED: ``v_ned = R(q) v_body``.
* Angles are radians everywhere inside the code (degrees only in files and
  printed tables, with ``_deg`` in the name).

Airframe (paper, Fig. 3): rotor 1 is the fixed front lift rotor at
``(l1, 0, 0)``; rotors 2 and 3 are the rear tilt rotors at ``(-l2, +l3, 0)``
(right) and ``(-l2, -l3, 0)`` (left), tilted by ``mu_1`` and ``mu_2`` from
vertical towards the nose. Rotor i pushes along ``d_i``: ``d_1 = (0, 0, -1)``,
``d_2 = (sin mu_1, 0, -cos mu_1)``, ``d_3 = (sin mu_2, 0, -cos mu_2)``, with
thrust ``F_i = K_F Omega_i^2`` and reaction torque ``-s_i K_M Omega_i^2 d_i``.

State vector, shape ``(N, 18)`` (:data:`STATE_DIM`)::

    0:3   p      position, NED, m
    3:6   v      velocity in the body frame (u, v, w), m/s
    6:10  q      attitude quaternion (w, x, y, z), body -> NED
    10:13 omega  body rates (p, q, r), rad/s
    13:16 Omega  rotor speeds, rad/s
    16:18 mu     rotor tilts (mu_1, mu_2), rad

Command, shape ``(N, 5)``: throttle_1..3 (fraction 0..1 of ``omega_max``;
the motor model is linear in speed) and tilt_1..2 (rad) - the units of the
protocol's COMMAND message.

Equations (each ``f_*`` switch is a column of the parameter table, see
:class:`st3m.sim.ptable.SimOptions`)::

    m (dv/dt + omega x v) = F_rotors + F_aero + F_ground + m R^T g e_z
    J domega/dt + omega x (J omega + h_rotors) = M_rotors + M_aero + M_ground
    dp/dt = R v,   dq/dt = 1/2 q (x) (0, omega)

The paper drops ``omega x v`` and the gyroscopic ``omega x h_rotors`` and
integrates Euler angles (singular at 90 deg pitch); here they are kept and
attitude is a quaternion, renormalised after each step. With ``f_paper`` the
rotor forces and moments are the paper's equations verbatim (including its
tilt-induced yaw term), which the closed-form trim assumes.

Integration: classic RK4 over ``n_sub`` physics substeps per control step
(4 substeps at 100 Hz control = 400 Hz physics by default). Actuators are
advanced exactly once per substep (first-order motor lag solved exactly,
servo slew limited to ``servo_rate``) and held constant within it.

The IMU's specific force (what an accelerometer reads: all non-gravitational
force over mass, in the body frame) is returned for the end of the step.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM
from st3m.sim import ptable as T

__all__ = [
    "STATE_DIM",
    "CMD_DIM",
    "step",
    "step_inplace",
    "derivative",
    "forces_moments",
    "hover_state",
]

STATE_DIM = 18
CMD_DIM = 5

_JIT = dict(cache=True, fastmath=True, error_model="numpy")


# The kernel keeps every per-vehicle quantity in local scalars and tuples (the state, the RK4 stages,
# R(q)), never in scratch arrays: a store into an array the compiler cannot prove unaliased forces it to
# reload everything else from memory, which cost about half the kernel's time.


@nb.njit(inline="always", **_JIT)
def _rotmat(q0, q1, q2, q3):
    """R(q) as a 9-tuple, row-major: v_ned = R v_body."""
    return (
        1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2),
        2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1),
        2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2),
    )  # fmt: skip


@nb.njit(inline="always", **_JIT)
def _fm(x, act, P, wind, R, F):
    """Body-frame force (excluding gravity) and moment for one vehicle, as a 6-tuple (F, M).

    ``x``: rigid-body state 13-tuple (0:13 of the state vector), ``act``: (Omega_1, Omega_2, Omega_3,
    sin mu_1, cos mu_1, sin mu_2, cos mu_2) (the actuators, held within a substep), ``P``: parameter
    row (tuple), ``wind``: NED wind 3-tuple, ``R``: R(q) 9-tuple (row-major), ``F``: the model
    switches (:func:`_flags`).
    """
    u, v, w = x[3], x[4], x[5]
    p, q, r = x[10], x[11], x[12]
    kf = P[T.C_K_F]
    km = P[T.C_K_M]
    l1 = P[T.C_L1]
    l2 = P[T.C_L2]
    l3 = P[T.C_L3]
    w1, w2, w3 = act[0], act[1], act[2]
    s1m, c1m, s2m, c2m = act[3], act[4], act[5], act[6]
    t1 = kf * w1 * w1
    t2 = kf * w2 * w2
    t3 = kf * w3 * w3
    if F[6]:
        # the paper's equations, rotor 2 tilted by mu_1 and rotor 3 by mu_2
        fx = t2 * s1m + t3 * s2m
        fy = 0.0
        fz = -(t2 * c1m + t3 * c2m + t1)
        mx = -l3 * (t2 * c1m - t3 * c2m)
        my = -l2 * (t2 * c1m + t3 * c2m) + l1 * t1
        mz = l3 * (t2 * s1m + t3 * s2m) - km * w1 * w1 + km * (w2 * w2 * c1m - w3 * w3 * c2m)
    else:
        # r_i x (T_i d_i) with r_1 = (l1,0,0), r_2 = (-l2,l3,0), r_3 = (-l2,-l3,0)
        fx = t2 * s1m + t3 * s2m
        fy = 0.0
        fz = -(t1 + t2 * c1m + t3 * c2m)
        mx = -l3 * t2 * c1m + l3 * t3 * c2m
        my = l1 * t1 - l2 * (t2 * c1m + t3 * c2m)
        mz = -l3 * t2 * s1m + l3 * t3 * s2m
        # reaction torques -s_i K_M Omega_i^2 d_i
        r1 = -P[T.C_SPIN1] * km * w1 * w1
        r2 = -P[T.C_SPIN2] * km * w2 * w2
        r3 = -P[T.C_SPIN3] * km * w3 * w3
        mx += r2 * s1m + r3 * s2m
        mz += -(r1 + r2 * c1m + r3 * c2m)
    if F[5]:
        # h = J_r sum s_i Omega_i d_i ; M -= omega x h
        jr = P[T.C_J_ROTOR]
        a1 = jr * P[T.C_SPIN1] * w1
        a2 = jr * P[T.C_SPIN2] * w2
        a3 = jr * P[T.C_SPIN3] * w3
        hx = a2 * s1m + a3 * s2m
        hy = 0.0
        hz = -(a1 + a2 * c1m + a3 * c2m)
        mx -= q * hz - r * hy
        my -= r * hx - p * hz
        mz -= p * hy - q * hx
    if F[2] or F[3]:
        # air-relative velocity in the body frame: v - R^T wind
        ua = u - (R[0] * wind[0] + R[3] * wind[1] + R[6] * wind[2])
        va = v - (R[1] * wind[0] + R[4] * wind[1] + R[7] * wind[2])
        wa = w - (R[2] * wind[0] + R[5] * wind[1] + R[8] * wind[2])
        rho = P[T.C_RHO]
        if F[2]:
            fx -= 0.5 * rho * P[T.C_CDA_X] * abs(ua) * ua
            fy -= 0.5 * rho * P[T.C_CDA_Y] * abs(va) * va
            fz -= 0.5 * rho * P[T.C_CDA_Z] * abs(wa) * wa
        if F[3]:
            vxz2 = ua * ua + wa * wa
            vxz = math.sqrt(vxz2)
            if vxz > 1e-3:
                alpha = FM.atan2(wa, ua)
                qbar_s = 0.5 * rho * vxz2 * P[T.C_WING_S]
                # lift: linear below stall, flat plate above, blended smoothly
                # stall blend: logistic in |alpha| around alpha_stall, width 1/50 rad (beyond 40 widths
                # from the stall it is 0 or 1 to double precision: no exp)
                zs = -50.0 * (abs(alpha) - P[T.C_ALPHA_STALL])
                if zs > 40.0:
                    sig = 0.0
                elif zs < -40.0:
                    sig = 1.0
                else:
                    sig = 1.0 / (1.0 + math.exp(zs))
                sa = wa / vxz
                ca = ua / vxz
                cl_lin = P[T.C_CL0] + P[T.C_CL_ALPHA] * alpha
                cl = (1.0 - sig) * cl_lin + sig * 2.0 * sa * abs(sa) * ca
                cd = P[T.C_CD0] + (1.0 - sig) * P[T.C_K_IND] * cl_lin * cl_lin + sig * P[T.C_CD_FP] * sa * sa
                lift = qbar_s * cl
                drag = qbar_s * cd
                # drag opposes (ua, wa); lift is perpendicular, (wa, -ua) / |.|
                fax = (-drag * ua + lift * wa) / vxz
                faz = (-drag * wa - lift * ua) / vxz
                fx += fax
                fz += faz
                my += -P[T.C_X_AC] * faz
            vair = math.sqrt(vxz2 + va * va)
            if vair > 1e-3:
                k = 0.25 * rho * vair * P[T.C_WING_S]
                c = P[T.C_CHORD]
                b = P[T.C_SPAN]
                mx += k * b * b * P[T.C_CL_P] * p
                my += k * c * c * P[T.C_CM_Q] * q
                mz += k * b * b * P[T.C_CN_R] * r
    # no contact point can reach the ground when the CG is higher than the airframe is large
    if F[4] and x[2] + l1 + l2 + l3 + P[T.C_GEAR_H] > 0.0:
        h = P[T.C_GEAR_H]
        kg = P[T.C_K_GROUND]
        cg = P[T.C_C_GROUND]
        muf = P[T.C_MU_FRICTION]
        pz = x[2]
        for i in range(3):
            if i == 0:
                rx, ry = l1, 0.0
            elif i == 1:
                rx, ry = -l2, l3
            else:
                rx, ry = -l2, -l3
            rz = h
            zc = pz + R[6] * rx + R[7] * ry + R[8] * rz
            if zc <= 0.0:
                continue
            # contact point velocity: v + omega x r (body), to NED
            cvx = u + q * rz - r * ry
            cvy = v + r * rx - p * rz
            cvz = w + p * ry - q * rx
            ex = R[0] * cvx + R[1] * cvy + R[2] * cvz
            ey = R[3] * cvx + R[4] * cvy + R[5] * cvz
            ez = R[6] * cvx + R[7] * cvy + R[8] * cvz
            fn = kg * zc + cg * ez
            if fn <= 0.0:
                continue
            # tangential: viscous up to the Coulomb limit
            vt = math.sqrt(ex * ex + ey * ey)
            ft = 30.0 * vt
            if ft > muf * fn:
                ft = muf * fn
            gx = 0.0
            gy = 0.0
            if vt > 1e-9:
                gx = -ft * ex / vt
                gy = -ft * ey / vt
            gz = -fn
            # NED force -> body
            bx = R[0] * gx + R[3] * gy + R[6] * gz
            by = R[1] * gx + R[4] * gy + R[7] * gz
            bz = R[2] * gx + R[5] * gy + R[8] * gz
            fx += bx
            fy += by
            fz += bz
            mx += ry * bz - rz * by
            my += rz * bx - rx * bz
            mz += rx * by - ry * bx
    return (fx, fy, fz, mx, my, mz)


@nb.njit(inline="always", **_JIT)
def _deriv(x, act, P, wind, F):
    """Time derivative (13-tuple) of the rigid-body part (0:13) of the state, and F, M (6-tuple)."""
    u, v, w = x[3], x[4], x[5]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    R = _rotmat(q0, q1, q2, q3)
    fm = _fm(x, act, P, wind, R, F)
    m = P[T.C_MASS]
    g = P[T.C_G]
    ixx = P[T.C_IXX]
    iyy = P[T.C_IYY]
    izz = P[T.C_IZZ]
    dx = (
        # dp/dt = R v
        R[0] * u + R[1] * v + R[2] * w,
        R[3] * u + R[4] * v + R[5] * w,
        R[6] * u + R[7] * v + R[8] * w,
        # dv/dt = F/m + R^T (0,0,g) - omega x v
        fm[0] / m + R[6] * g - (q * w - r * v),
        fm[1] / m + R[7] * g - (r * u - p * w),
        fm[2] / m + R[8] * g - (p * v - q * u),
        # dq/dt = 1/2 q (x) (0, omega)
        0.5 * (-q1 * p - q2 * q - q3 * r),
        0.5 * (q0 * p + q2 * r - q3 * q),
        0.5 * (q0 * q - q1 * r + q3 * p),
        0.5 * (q0 * r + q1 * q - q2 * p),
        # Euler's equations (principal axes)
        (fm[3] - (izz - iyy) * q * r) / ixx,
        (fm[4] - (ixx - izz) * p * r) / iyy,
        (fm[5] - (iyy - ixx) * p * q) / izz,
    )
    return dx, fm


@nb.njit(inline="always", **_JIT)
def _axpy(x, h, k):
    """x + h k for 13-tuples."""
    return (
        x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3], x[4] + h * k[4],
        x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7], x[8] + h * k[8], x[9] + h * k[9],
        x[10] + h * k[10], x[11] + h * k[11], x[12] + h * k[12],
    )  # fmt: skip


@nb.njit(inline="always", **_JIT)
def _rk4_sum(x, h6, k1, k2, k3, k4):
    """x + h/6 (k1 + 2 k2 + 2 k3 + k4) for 13-tuples, ``h6`` = h / 6."""
    return (
        x[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        x[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        x[3] + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        x[4] + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        x[5] + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        x[6] + h6 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
        x[7] + h6 * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
        x[8] + h6 * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
        x[9] + h6 * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
        x[10] + h6 * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
        x[11] + h6 * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
        x[12] + h6 * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12]),
    )


@nb.njit(inline="always", **_JIT)
def _load13(X, i):
    return (X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5], X[i, 6], X[i, 7], X[i, 8], X[i, 9],
            X[i, 10], X[i, 11], X[i, 12])  # fmt: skip


@nb.njit(inline="always", **_JIT)
def _row(P, i):
    """Row ``i`` of the parameter table as a tuple (the kernel reads its constants from registers)."""
    return (
        P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5], P[i, 6], P[i, 7], P[i, 8], P[i, 9],
        P[i, 10], P[i, 11], P[i, 12], P[i, 13], P[i, 14], P[i, 15], P[i, 16], P[i, 17], P[i, 18],
        P[i, 19], P[i, 20], P[i, 21], P[i, 22], P[i, 23], P[i, 24], P[i, 25], P[i, 26], P[i, 27],
        P[i, 28], P[i, 29], P[i, 30], P[i, 31], P[i, 32], P[i, 33], P[i, 34], P[i, 35], P[i, 36],
        P[i, 37], P[i, 38], P[i, 39], P[i, 40], P[i, 41], P[i, 42], P[i, 43], P[i, 44], P[i, 45],
        P[i, 46],
    )  # fmt: skip


@nb.njit(inline="always", **_JIT)
def _act(w1, w2, w3, mu1, mu2):
    return (w1, w2, w3, math.sin(mu1), math.cos(mu1), math.sin(mu2), math.cos(mu2))


@nb.njit(inline="always", **_JIT)
def step_one(X, CMD, PT, WIND, SF, i, dt, n_sub, F):
    """Advance vehicle ``i``: its state row ``X[i]`` (of (N, 18)) in place by ``dt`` under ``CMD[i]``
    (of (N, 5)), parameters ``PT[i]`` and wind ``WIND[i]``; writes the specific force at the end of
    the step into ``SF[i]`` (of (N, 3)); ``F``: the row's model switches (:func:`_flags`).

    The one step of the physics: the batched :func:`step_inplace` and the fused task kernel inline
    it. It takes whole arrays and an index, not row views: a view per vehicle costs reference
    counting."""
    P = _row(PT, i)
    h = dt / n_sub
    h6 = h / 6.0
    omax = P[T.C_OMEGA_MAX]
    lag = F[0]
    servo = F[1]
    dmu = P[T.C_SERVO_RATE] * h
    mu_lo = P[T.C_MU_MIN]
    mu_hi = P[T.C_MU_MAX]
    wd = (WIND[i, 0], WIND[i, 1], WIND[i, 2])
    x = _load13(X, i)
    w1, w2, w3, mu1, mu2 = X[i, 13], X[i, 14], X[i, 15], X[i, 16], X[i, 17]
    t1, t2, t3 = CMD[i, 0] * omax, CMD[i, 1] * omax, CMD[i, 2] * omax
    m1, m2 = CMD[i, 3], CMD[i, 4]
    alpha_m = 1.0
    if lag:
        alpha_m = 1.0 - math.exp(-h / P[T.C_TAU_MOTOR])
    if servo:
        m1 = min(max(m1, mu_lo), mu_hi)
        m2 = min(max(m2, mu_lo), mu_hi)
    # instantaneous actuators (no motor lag, no servo): at the command in every substep
    instant = not lag and not servo
    if instant:
        w1, w2, w3, mu1, mu2 = t1, t2, t3, m1, m2
        act = _act(w1, w2, w3, mu1, mu2)
    else:
        act = (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    mu1_c, mu2_c = np.nan, np.nan  # the tilts act's sin and cos are of
    for _s in range(n_sub):
        # actuators: advance once per substep, hold during RK4
        if not instant:
            if lag:
                w1 += (t1 - w1) * alpha_m
                w2 += (t2 - w2) * alpha_m
                w3 += (t3 - w3) * alpha_m
            else:
                w1, w2, w3 = t1, t2, t3
            if servo:
                mu1 += min(max(m1 - mu1, -dmu), dmu)
                mu2 += min(max(m2 - mu2, -dmu), dmu)
            else:
                mu1, mu2 = m1, m2
            if mu1 == mu1_c and mu2 == mu2_c:  # tilts held (at their command): the same sin, cos
                act = (w1, w2, w3, act[3], act[4], act[5], act[6])
            else:
                act = _act(w1, w2, w3, mu1, mu2)
                mu1_c, mu2_c = mu1, mu2
        k1, _ = _deriv(x, act, P, wd, F)
        k2, _ = _deriv(_axpy(x, 0.5 * h, k1), act, P, wd, F)
        k3, _ = _deriv(_axpy(x, 0.5 * h, k2), act, P, wd, F)
        k4, _ = _deriv(_axpy(x, h, k3), act, P, wd, F)
        x = _rk4_sum(x, h6, k1, k2, k3, k4)
        n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        x = (x[0], x[1], x[2], x[3], x[4], x[5], x[6] / n, x[7] / n, x[8] / n, x[9] / n, x[10], x[11], x[12])
    # specific force at the end of the step (the actuators of the last substep)
    fm = _fm(x, act, P, wd, _rotmat(x[6], x[7], x[8], x[9]), F)
    m = P[T.C_MASS]
    SF[i, 0] = fm[0] / m
    SF[i, 1] = fm[1] / m
    SF[i, 2] = fm[2] / m
    X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5] = x[0], x[1], x[2], x[3], x[4], x[5]
    X[i, 6], X[i, 7], X[i, 8], X[i, 9] = x[6], x[7], x[8], x[9]
    X[i, 10], X[i, 11], X[i, 12] = x[10], x[11], x[12]
    X[i, 13], X[i, 14], X[i, 15], X[i, 16], X[i, 17] = w1, w2, w3, mu1, mu2


@nb.njit(inline="always", **_JIT)
def _flags(PT, i):
    """The model switches of row ``i``: (motor lag, servo, drag, wing, ground, gyroscopic, paper)."""
    return (PT[i, T.C_F_MOTOR_LAG] > 0.5, PT[i, T.C_F_SERVO] > 0.5, PT[i, T.C_F_DRAG] > 0.5,
            PT[i, T.C_F_WING] > 0.5, PT[i, T.C_F_GROUND] > 0.5, PT[i, T.C_F_GYRO] > 0.5,
            PT[i, T.C_F_PAPER] > 0.5)  # fmt: skip


@nb.njit(inline="always", **_JIT)
def step_row(X, CMD, PT, WIND, SF, i, dt, n_sub):
    """:func:`step_one` for row ``i`` with the row's own model switches."""
    step_one(X, CMD, PT, WIND, SF, i, dt, n_sub, _flags(PT, i))


@nb.njit(**_JIT)
def _step_batch(X, CMD, P, WIND, dt, n_sub, SF):
    for i in range(X.shape[0]):
        step_row(X, CMD, P, WIND, SF, i, dt, n_sub)


# The two models the project runs most, compiled with their switches as constants (the compiler drops
# the branches and the code of the effects they leave out): :func:`step_inplace` takes them when every
# row of the table has their switches, and :func:`_step_batch` (the switches read per row) otherwise.
# The same step_one, so the same answers.
_FULL = (True, True, True, True, True, True, False)  # SimOptions()
_PAPER = (False, False, False, False, False, False, True)  # SimOptions.paper()


@nb.njit(**_JIT)
def _step_batch_full(X, CMD, P, WIND, dt, n_sub, SF):
    for i in range(X.shape[0]):
        step_one(X, CMD, P, WIND, SF, i, dt, n_sub, _FULL)


@nb.njit(**_JIT)
def _step_batch_paper(X, CMD, P, WIND, dt, n_sub, SF):
    for i in range(X.shape[0]):
        step_one(X, CMD, P, WIND, SF, i, dt, n_sub, _PAPER)


@nb.njit(cache=True)
def _model(P):
    """1 when every row of the table has :data:`_FULL`'s switches, 2 :data:`_PAPER`'s, else 0."""
    full = paper = True
    for i in range(P.shape[0]):
        f = _flags(P, i)
        full = full and f == _FULL
        paper = paper and f == _PAPER
        if not (full or paper):
            return 0
    return 1 if full else (2 if paper else 0)


_BATCH = (_step_batch, _step_batch_full, _step_batch_paper)


@nb.njit(**_JIT)
def _deriv_batch(X, P, WIND, DX, FM):
    for i in range(X.shape[0]):
        act = _act(X[i, 13], X[i, 14], X[i, 15], X[i, 16], X[i, 17])
        dx, fm = _deriv(_load13(X, i), act, _row(P, i), (WIND[i, 0], WIND[i, 1], WIND[i, 2]), _flags(P, i))
        for j in range(13):
            DX[i, j] = dx[j]
        for j in range(6):
            FM[i, j] = fm[j]


def _check(state: np.ndarray, ptable: np.ndarray, wind: np.ndarray | None):
    n = state.shape[0]
    if state.ndim != 2 or state.shape[1] != STATE_DIM:
        raise ValueError(f"state must have shape (N, {STATE_DIM}), got {state.shape}")
    if ptable.shape != (n, T.NP):
        raise ValueError(f"ptable must have shape ({n}, {T.NP}), got {ptable.shape}")
    if wind is None:
        wind = np.zeros((n, 3))
    elif wind.shape != (n, 3):
        raise ValueError(f"wind must have shape ({n}, 3), got {wind.shape}")
    return np.ascontiguousarray(wind, dtype=np.float64)


def step_inplace(
    state: np.ndarray,
    command: np.ndarray,
    ptable: np.ndarray,
    dt: float,
    n_sub: int = 4,
    wind: np.ndarray | None = None,
    specific_force: np.ndarray | None = None,
) -> np.ndarray:
    """Advance ``state`` (N, 18) by one control step ``dt`` under ``command`` (N, 5), in place.

    Returns the specific force (N, 3) in the body frame at the end of the step
    (written into ``specific_force`` when given). Arrays must be C-contiguous
    float64; this is the hot path used by the environments.
    """
    wind = _check(state, ptable, wind)
    if command.shape != (state.shape[0], CMD_DIM):
        raise ValueError(f"command must have shape ({state.shape[0]}, {CMD_DIM}), got {command.shape}")
    if n_sub < 1:
        raise ValueError("n_sub must be >= 1")
    if specific_force is None:
        specific_force = np.empty((state.shape[0], 3))
    _BATCH[_model(ptable)](state, np.ascontiguousarray(command, dtype=np.float64), ptable, wind,
                           float(dt), int(n_sub), specific_force)  # fmt: skip
    return specific_force


def step(
    state: np.ndarray,
    command: np.ndarray,
    ptable: np.ndarray,
    dt: float,
    n_sub: int = 4,
    wind: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pure version of :func:`step_inplace`: returns ``(new_state, specific_force)``."""
    x = np.array(state, dtype=np.float64, order="C", copy=True)
    sf = step_inplace(x, command, np.ascontiguousarray(ptable, dtype=np.float64), dt, n_sub, wind)
    return x, sf


def derivative(
    state: np.ndarray, ptable: np.ndarray, wind: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Rigid-body state derivative (N, 13) and body force/moment (N, 6) with actuators as in ``state``."""
    state = np.ascontiguousarray(state, dtype=np.float64)
    ptable = np.ascontiguousarray(ptable, dtype=np.float64)
    wind = _check(state, ptable, wind)
    dx = np.empty((state.shape[0], 13))
    fm = np.empty((state.shape[0], 6))
    _deriv_batch(state, ptable, wind, dx, fm)
    return dx, fm


def forces_moments(state: np.ndarray, ptable: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
    """Body-frame force (excluding gravity) and moment, (N, 6): F_x, F_y, F_z, M_x, M_y, M_z."""
    return derivative(state, ptable, wind)[1]


def hover_state(n: int, position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(n, 18) states at rest, level, at ``position`` (NED), actuators at zero."""
    x = np.zeros((n, STATE_DIM))
    x[:, 0:3] = position
    x[:, 6] = 1.0
    return x
