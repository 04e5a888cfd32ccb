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


@nb.njit(inline="always", **_JIT)
def _rotmat(q0, q1, q2, q3, R):
    R[0, 0] = 1 - 2 * (q2 * q2 + q3 * q3)
    R[0, 1] = 2 * (q1 * q2 - q0 * q3)
    R[0, 2] = 2 * (q1 * q3 + q0 * q2)
    R[1, 0] = 2 * (q1 * q2 + q0 * q3)
    R[1, 1] = 1 - 2 * (q1 * q1 + q3 * q3)
    R[1, 2] = 2 * (q2 * q3 - q0 * q1)
    R[2, 0] = 2 * (q1 * q3 - q0 * q2)
    R[2, 1] = 2 * (q2 * q3 + q0 * q1)
    R[2, 2] = 1 - 2 * (q1 * q1 + q2 * q2)


@nb.njit(inline="always", **_JIT)
def _fm(x, P, wind, R, out_fm, tr):
    """Body-frame force (excluding gravity) and moment for one vehicle.

    ``x``: state (18,), ``P``: parameter row, ``wind``: NED wind (3,),
    ``R``: scratch (3, 3) that receives R(q), ``tr``: (sin mu_1, cos mu_1,
    sin mu_2, cos mu_2), computed once per substep since the tilts are held.
    Writes ``out_fm[0:3]`` = F, ``out_fm[3:6]`` = M.
    """
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    _rotmat(q0, q1, q2, q3, R)
    u, v, w = x[3], x[4], x[5]
    p, q, r = x[10], x[11], x[12]
    kf = P[T.C_K_F]
    km = P[T.C_K_M]
    l1 = P[T.C_L1]
    l2 = P[T.C_L2]
    l3 = P[T.C_L3]
    w1 = x[13]
    w2 = x[14]
    w3 = x[15]
    t1 = kf * w1 * w1
    t2 = kf * w2 * w2
    t3 = kf * w3 * w3
    s1m = tr[0]
    c1m = tr[1]
    s2m = tr[2]
    c2m = tr[3]
    if P[T.C_F_PAPER] > 0.5:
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
    if P[T.C_F_GYRO] > 0.5:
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
    # air-relative velocity in the body frame: v - R^T wind
    ua = u - (R[0, 0] * wind[0] + R[1, 0] * wind[1] + R[2, 0] * wind[2])
    va = v - (R[0, 1] * wind[0] + R[1, 1] * wind[1] + R[2, 1] * wind[2])
    wa = w - (R[0, 2] * wind[0] + R[1, 2] * wind[1] + R[2, 2] * wind[2])
    rho = P[T.C_RHO]
    if P[T.C_F_DRAG] > 0.5:
        fx -= 0.5 * rho * P[T.C_CDA_X] * abs(ua) * ua
        fy -= 0.5 * rho * P[T.C_CDA_Y] * abs(va) * va
        fz -= 0.5 * rho * P[T.C_CDA_Z] * abs(wa) * wa
    if P[T.C_F_WING] > 0.5:
        vxz2 = ua * ua + wa * wa
        vxz = math.sqrt(vxz2)
        if vxz > 1e-3:
            alpha = math.atan2(wa, ua)
            qbar_s = 0.5 * rho * vxz2 * P[T.C_WING_S]
            # lift: linear below stall, flat plate above, blended smoothly
            # stall blend: logistic in |alpha| around alpha_stall, width 1/50 rad
            sig = 1.0 / (1.0 + math.exp(-50.0 * (abs(alpha) - P[T.C_ALPHA_STALL])))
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
    if P[T.C_F_GROUND] > 0.5 and x[2] + l1 + l2 + l3 + P[T.C_GEAR_H] > 0.0:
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
            zc = pz + R[2, 0] * rx + R[2, 1] * ry + R[2, 2] * rz
            if zc <= 0.0:
                continue
            # contact point velocity: v + omega x r (body), to NED
            cvx = u + q * rz - r * ry
            cvy = v + r * rx - p * rz
            cvz = w + p * ry - q * rx
            ex = R[0, 0] * cvx + R[0, 1] * cvy + R[0, 2] * cvz
            ey = R[1, 0] * cvx + R[1, 1] * cvy + R[1, 2] * cvz
            ez = R[2, 0] * cvx + R[2, 1] * cvy + R[2, 2] * cvz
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
            bx = R[0, 0] * gx + R[1, 0] * gy + R[2, 0] * gz
            by = R[0, 1] * gx + R[1, 1] * gy + R[2, 1] * gz
            bz = R[0, 2] * gx + R[1, 2] * gy + R[2, 2] * gz
            fx += bx
            fy += by
            fz += bz
            mx += ry * bz - rz * by
            my += rz * bx - rx * bz
            mz += rx * by - ry * bx
    out_fm[0] = fx
    out_fm[1] = fy
    out_fm[2] = fz
    out_fm[3] = mx
    out_fm[4] = my
    out_fm[5] = mz


@nb.njit(inline="always", **_JIT)
def _tilt_trig(x, tr):
    tr[0] = math.sin(x[16])
    tr[1] = math.cos(x[16])
    tr[2] = math.sin(x[17])
    tr[3] = math.cos(x[17])


@nb.njit(inline="always", **_JIT)
def _deriv(x, P, wind, R, fm, dx, tr):
    """Time derivative of the rigid-body part (0:13) of the state; fm receives F, M."""
    _fm(x, P, wind, R, fm, tr)
    m = P[T.C_MASS]
    g = P[T.C_G]
    ixx = P[T.C_IXX]
    iyy = P[T.C_IYY]
    izz = P[T.C_IZZ]
    u, v, w = x[3], x[4], x[5]
    p, q, r = x[10], x[11], x[12]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    # dp/dt = R v
    dx[0] = R[0, 0] * u + R[0, 1] * v + R[0, 2] * w
    dx[1] = R[1, 0] * u + R[1, 1] * v + R[1, 2] * w
    dx[2] = R[2, 0] * u + R[2, 1] * v + R[2, 2] * w
    # dv/dt = F/m + R^T (0,0,g) - omega x v
    dx[3] = fm[0] / m + R[2, 0] * g - (q * w - r * v)
    dx[4] = fm[1] / m + R[2, 1] * g - (r * u - p * w)
    dx[5] = fm[2] / m + R[2, 2] * g - (p * v - q * u)
    # dq/dt = 1/2 q (x) (0, omega)
    dx[6] = 0.5 * (-q1 * p - q2 * q - q3 * r)
    dx[7] = 0.5 * (q0 * p + q2 * r - q3 * q)
    dx[8] = 0.5 * (q0 * q - q1 * r + q3 * p)
    dx[9] = 0.5 * (q0 * r + q1 * q - q2 * p)
    # Euler's equations (principal axes)
    dx[10] = (fm[3] - (izz - iyy) * q * r) / ixx
    dx[11] = (fm[4] - (ixx - izz) * p * r) / iyy
    dx[12] = (fm[5] - (iyy - ixx) * p * q) / izz


@nb.njit(**_JIT)
def _step_one(x, cmd, P, wind, dt, n_sub, sf, k1, k2, k3, k4, xt, R, fm, tr):
    h = dt / n_sub
    omax = P[T.C_OMEGA_MAX]
    lag = P[T.C_F_MOTOR_LAG] > 0.5
    servo = P[T.C_F_SERVO] > 0.5
    alpha_m = 1.0 - math.exp(-h / P[T.C_TAU_MOTOR])
    dmu = P[T.C_SERVO_RATE] * h
    mu_lo = P[T.C_MU_MIN]
    mu_hi = P[T.C_MU_MAX]
    for _s in range(n_sub):
        # actuators: advance once per substep, hold during RK4
        for i in range(3):
            tgt = cmd[i] * omax
            if lag:
                x[13 + i] += (tgt - x[13 + i]) * alpha_m
            else:
                x[13 + i] = tgt
        for i in range(2):
            tgt = cmd[3 + i]
            if servo:
                if tgt < mu_lo:
                    tgt = mu_lo
                elif tgt > mu_hi:
                    tgt = mu_hi
                d = tgt - x[16 + i]
                if d > dmu:
                    d = dmu
                elif d < -dmu:
                    d = -dmu
                x[16 + i] += d
            else:
                x[16 + i] = tgt
        for j in range(13, 18):
            xt[j] = x[j]
        _tilt_trig(x, tr)
        _deriv(x, P, wind, R, fm, k1, tr)
        for j in range(13):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _deriv(xt, P, wind, R, fm, k2, tr)
        for j in range(13):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _deriv(xt, P, wind, R, fm, k3, tr)
        for j in range(13):
            xt[j] = x[j] + h * k3[j]
        _deriv(xt, P, wind, R, fm, k4, tr)
        for j in range(13):
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        for j in range(6, 10):
            x[j] /= n
    # specific force at the end of the step
    _fm(x, P, wind, R, fm, tr)
    m = P[T.C_MASS]
    sf[0] = fm[0] / m
    sf[1] = fm[1] / m
    sf[2] = fm[2] / m


@nb.njit(**_JIT)
def _step_batch(X, CMD, P, WIND, dt, n_sub, SF):
    n = X.shape[0]
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    xt = np.empty(STATE_DIM)
    R = np.empty((3, 3))
    fm = np.empty(6)
    tr = np.empty(4)
    for i in range(n):
        _step_one(X[i], CMD[i], P[i], WIND[i], dt, n_sub, SF[i], k1, k2, k3, k4, xt, R, fm, tr)


@nb.njit(**_JIT)
def _deriv_batch(X, P, WIND, DX, FM):
    R = np.empty((3, 3))
    tr = np.empty(4)
    for i in range(X.shape[0]):
        _tilt_trig(X[i], tr)
        _deriv(X[i], P[i], WIND[i], R, FM[i], DX[i], tr)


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
    _step_batch(state, np.ascontiguousarray(command, dtype=np.float64), ptable, wind,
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
