"""The observation O the policy sees: built here and only here.

Used by the training environments and by the ground station (from telemetry
plus the position source), so the policy flies on exactly what it trained on.

``O = [I, 0.25 sigma(V), sigma(omega), 0.25 sigma(Delta P), S_prev]`` (paper, Sec. IV-B), 20 floats:

=======  ======================================================  =====
index    quantity                                                units
=======  ======================================================  =====
0:3      I, body x axis expressed in NED (first column of R)     -
3:6      I, body z axis expressed in NED (third column of R)     -
6:9      0.25 * sigma_30(V), V = body-frame velocity (u, v, w)   m/s
9:12     sigma_10(omega), body rates (p, q, r)                   rad/s
12:15    0.25 * sigma_10(Delta P), Delta P = P_target - P, NED   m
15:20    S_prev, the previous action in [-1, 1]                  -
=======  ======================================================  =====

Attitude ``I``: two columns of the rotation matrix (a continuous
representation; Euler angles jump at +-180 deg and are singular at 90 deg
pitch, a quaternion has a sign ambiguity). ``sigma_c(x) = c * tanh(x / c)``
is a soft clip: the identity near zero, saturating at +-c, so an outlier
(a gust, a far target) never drives the network outside what it trained on.
The paper scales V by 0.25; we scale Delta P the same way, and clip it at the
curriculum's range of 10 m.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM

__all__ = [
    "OBS_DIM",
    "OBS_LAYOUT",
    "OBS_LOW",
    "OBS_HIGH",
    "build_observation",
    "write_observation",
    "softclip",
    "V_CLIP",
    "W_CLIP",
    "DP_CLIP",
    "OBS2_DIM",
    "OBS2_LAYOUT",
    "OBS2_LOW",
    "OBS2_HIGH",
    "TrackMemory",
    "track_update",
    "build_observation_track",
]

OBS_DIM = 20
V_CLIP = 30.0  # m/s
W_CLIP = 10.0  # rad/s
DP_CLIP = 10.0  # m
_BOUND = np.array([1.0] * 6 + [0.25 * V_CLIP] * 3 + [W_CLIP] * 3 + [0.25 * DP_CLIP] * 3 + [1.0] * 5)
OBS_LOW = (-_BOUND).astype(np.float32)  # every observation lies within these (soft clips saturate)
OBS_HIGH = _BOUND.astype(np.float32)
# Stable names of the layout; the ONNX metadata carries this string and the
# ground station refuses a model whose layout differs.
OBS_LAYOUT = (
    "st3m-obs-v1:R[:,0](3),R[:,2](3),0.25*sc30(v_body)(3),sc10(omega_body)(3),"
    "0.25*sc10(p_target-p)(3),prev_action(5)"
)


def softclip(x: np.ndarray, c: float) -> np.ndarray:
    return c * np.tanh(np.asarray(x) / c)


def build_observation(
    rotmat: np.ndarray,
    v_body: np.ndarray,
    omega_body: np.ndarray,
    delta_p: np.ndarray,
    prev_action: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3, 3), (N, 3), (N, 3), (N, 3), (N, 5) -> (N, 20) float32 observations."""
    n = rotmat.shape[0]
    if out is None:
        out = np.empty((n, OBS_DIM), dtype=np.float32)
    f = np.ascontiguousarray
    _build(f(rotmat, dtype=np.float64), f(v_body, dtype=np.float64), f(omega_body, dtype=np.float64),
           f(delta_p, dtype=np.float64), f(prev_action, dtype=np.float64), out)  # fmt: skip
    return out


@nb.njit(inline="always", cache=True, error_model="numpy")
def write_observation(out, i, R, v, w, dp, prev, k):
    """Row ``i`` of ``out`` (N, 20): the layout of the module docstring for one vehicle. ``R``: the
    rotation matrix as a row-major 9-tuple, ``v``, ``w``, ``dp``: 3-tuples (m/s, rad/s, m), ``prev``:
    (M, 5) previous actions, whose row ``k`` is this vehicle's. The one copy of the layout: the batched
    :func:`build_observation` and the task's compiled step call it."""
    out[i, 0] = R[0]
    out[i, 1] = R[3]
    out[i, 2] = R[6]
    out[i, 3] = R[2]
    out[i, 4] = R[5]
    out[i, 5] = R[8]
    for j in range(3):
        out[i, 6 + j] = 0.25 * V_CLIP * FM.tanh(v[j] / V_CLIP)
        out[i, 9 + j] = W_CLIP * FM.tanh(w[j] / W_CLIP)
        out[i, 12 + j] = 0.25 * DP_CLIP * FM.tanh(dp[j] / DP_CLIP)
    for j in range(5):
        out[i, 15 + j] = prev[k, j]


@nb.njit(cache=True, error_model="numpy")  # NaN in, NaN out (as numpy), never an exception
def _build(R, v, w, dp, prev, out):
    """The layout of the module docstring, row by row (compiled: one pass, no temporaries)."""
    for i in range(R.shape[0]):
        Ri = (R[i, 0, 0], R[i, 0, 1], R[i, 0, 2], R[i, 1, 0], R[i, 1, 1], R[i, 1, 2],
              R[i, 2, 0], R[i, 2, 1], R[i, 2, 2])  # fmt: skip
        write_observation(out, i, Ri, (v[i, 0], v[i, 1], v[i, 2]), (w[i, 0], w[i, 1], w[i, 2]),
                          (dp[i, 0], dp[i, 1], dp[i, 2]), prev, i)  # fmt: skip


# ---------------------------------------------------------------------------------------------------
# Observation v2: the tracking controller's (``--controller track``).
#
# The paper's observation above only knows where the target *is*; a tracking policy also needs where
# the reference is *going*. v2 adds the reference's velocity and acceleration, the velocity error and
# a bounded position-error integral, and expresses everything that depends on heading in the yaw
# frame the vehicle should fly in (heading ``psi``), so one policy flies every heading alike.
#
# ``O2``, 32 floats; ``Rpsi`` = rotation about down by ``psi`` (yaw frame -> NED), ``^T`` its inverse:
#
# =======  ========================================================================  =====
# index    quantity                                                                   units
# =======  ========================================================================  =====
# 0:3      Rpsi^T R[:,0], the body x axis in the yaw frame                            -
# 3:6      Rpsi^T R[:,2], the body z axis in the yaw frame                            -
# 6:9      0.25 * sigma_30(v_body)                                                    m/s
# 9:12     sigma_10(omega_body)                                                       rad/s
# 12:15    0.25 * sigma_10(Rpsi^T (p_ref - p))                                        m
# 15:18    0.1 * sigma_30(Rpsi^T v_ref)                                               m/s
# 18:21    0.25 * sigma_10(Rpsi^T (v_ref - v))                                        m/s
# 21:24    0.25 * sigma_10(Rpsi^T a_ref)                                              m/s^2
# 24:27    0.5 * Rpsi^T I, I the bounded error integral (NED, |I_j| <= I_MAX)         m s
# 27:32    S_prev, the previous action in [-1, 1]                                     -
# =======  ========================================================================  =====
#
# The controller's memory is part of this builder, so the exported ONNX plus :func:`track_update`
# is the whole controller (no wrapper): :class:`TrackMemory` holds, per vehicle, the last reference
# position, the reference velocity and acceleration (filtered differences of the reference positions
# it is given each tick, the same in training, evaluation and on the ground station, which only know
# the positions), the heading ``psi`` (turns towards the reference's horizontal velocity above
# ``PSI_SPEED_LO`` m/s, held below) and the integral ``I += dt * clip(p_ref - p, +-I_ERR_CLIP)``,
# clipped to ``+-I_MAX``. The update rule is :func:`track_update`; the observation is
# :func:`build_observation_track`.
# ---------------------------------------------------------------------------------------------------

OBS2_DIM = 32
VREF_CLIP = 20.0  # m/s per axis, a raw reference difference beyond this is a jump, not a speed
AREF_CLIP = 10.0  # m/s^2 per axis
TAU_V = 0.05  # s, low-pass of the reference velocity
TAU_A = 0.10  # s, low-pass of the reference acceleration
PSI_SPEED_LO = 1.0  # m/s: below this the heading holds
PSI_SPEED_HI = 3.0  # m/s: above this the heading follows at its full rate
TAU_PSI = 0.3  # s, time constant of the heading follow
I_ERR_CLIP = 1.0  # m per axis, the error the integral sees
I_MAX = 2.0  # m s per axis
_BOUND2 = np.array(
    [1.0] * 6 + [0.25 * V_CLIP] * 3 + [W_CLIP] * 3 + [0.25 * DP_CLIP] * 3 + [0.1 * V_CLIP] * 3
    + [0.25 * DP_CLIP] * 3 + [0.25 * DP_CLIP] * 3 + [0.5 * I_MAX] * 3 + [1.0] * 5
)  # fmt: skip
OBS2_LOW = (-_BOUND2).astype(np.float32)
OBS2_HIGH = _BOUND2.astype(np.float32)
OBS2_LAYOUT = (
    "st3m-obs-v2:yaw(psi);Rpsi^T R[:,0](3),Rpsi^T R[:,2](3),0.25*sc30(v_body)(3),sc10(omega_body)(3),"
    "0.25*sc10(p_ref-p)(3),0.1*sc30(v_ref)(3),0.25*sc10(v_ref-v)(3),0.25*sc10(a_ref)(3),"
    "0.5*I(3),prev_action(5);mem:v_ref=lp(d p_ref/dt,0.05s,clip20),a_ref=lp(d v_ref/dt,0.1s,clip10),"
    "psi->atan2(v_ref) above 1-3m/s tau0.3s,I+=dt*clip(e,1) clip2"
)


class TrackMemory:
    """The tracking observation's memory for N vehicles (see the v2 table above); arrays (N, ...).

    Start it with :meth:`reset` (reference position and heading at the start, and the reference's
    velocity when it is already moving; else zero).
    """

    def __init__(self, n: int) -> None:
        self.ref = np.zeros((n, 3))  # m NED, the last reference position
        self.v = np.zeros((n, 3))  # m/s NED
        self.a = np.zeros((n, 3))  # m/s^2 NED
        self.psi = np.zeros(n)  # rad, heading of the yaw frame
        self.integral = np.zeros((n, 3))  # m s NED

    def reset(self, idx, ref: np.ndarray, psi: np.ndarray, v: np.ndarray | None = None) -> None:
        self.ref[idx] = ref
        self.v[idx] = 0.0 if v is None else v
        self.a[idx] = 0.0
        self.psi[idx] = psi
        self.integral[idx] = 0.0


def track_update(mem: TrackMemory, ref: np.ndarray, pos: np.ndarray, dt: float) -> None:
    """Advance ``mem`` one tick of ``dt`` s with the new reference positions ``ref`` (N, 3) m NED and
    the vehicles' (estimated) positions ``pos`` (N, 3) m NED (in place; the rule of the v2 table)."""
    f = np.ascontiguousarray
    _track_update(mem.ref, mem.v, mem.a, mem.psi, mem.integral, f(ref, dtype=np.float64),
                  f(pos, dtype=np.float64), float(dt))  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _track_update(last, v, a, psi, integ, ref, pos, dt):
    av = dt / (TAU_V + dt)
    aa = dt / (TAU_A + dt)
    ap = min(1.0, dt / TAU_PSI)
    for i in range(ref.shape[0]):
        for j in range(3):
            raw = min(max((ref[i, j] - last[i, j]) / dt, -VREF_CLIP), VREF_CLIP)
            v_new = v[i, j] + av * (raw - v[i, j])
            acc = min(max((v_new - v[i, j]) / dt, -AREF_CLIP), AREF_CLIP)
            a[i, j] += aa * (acc - a[i, j])
            v[i, j] = v_new
            last[i, j] = ref[i, j]
            e = min(max(ref[i, j] - pos[i, j], -I_ERR_CLIP), I_ERR_CLIP)
            integ[i, j] = min(max(integ[i, j] + dt * e, -I_MAX), I_MAX)
        s = math.sqrt(v[i, 0] ** 2 + v[i, 1] ** 2)
        w = min(max((s - PSI_SPEED_LO) / (PSI_SPEED_HI - PSI_SPEED_LO), 0.0), 1.0)
        if w > 0.0:
            d = math.atan2(v[i, 1], v[i, 0]) - psi[i]
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
            psi[i] = (psi[i] + w * ap * d + math.pi) % (2.0 * math.pi) - math.pi


def build_observation_track(
    rotmat: np.ndarray,
    v_body: np.ndarray,
    omega_body: np.ndarray,
    pos: np.ndarray,
    mem: TrackMemory,
    prev_action: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3, 3), (N, 3) m/s body, (N, 3) rad/s, (N, 3) m NED, memory, (N, 5) -> (N, 32) float32.

    Call :func:`track_update` with this tick's reference first; this reads ``mem`` only."""
    n = rotmat.shape[0]
    if out is None:
        out = np.empty((n, OBS2_DIM), dtype=np.float32)
    f = np.ascontiguousarray
    _build2(f(rotmat, dtype=np.float64), f(v_body, dtype=np.float64), f(omega_body, dtype=np.float64),
            f(pos, dtype=np.float64), mem.ref, mem.v, mem.a, mem.psi, mem.integral,
            f(prev_action, dtype=np.float64), out)  # fmt: skip
    return out


@nb.njit(cache=True, error_model="numpy")
def _build2(R, vb, w, pos, ref, vr, ar, psi, integ, prev, out):
    for i in range(R.shape[0]):
        c, s = math.cos(psi[i]), math.sin(psi[i])
        # v in NED: R v_body
        vn = np.empty(3)
        for j in range(3):
            vn[j] = R[i, j, 0] * vb[i, 0] + R[i, j, 1] * vb[i, 1] + R[i, j, 2] * vb[i, 2]
        # yaw-frame rotation of an NED vector (x, y, z): (c x + s y, -s x + c y, z)
        out[i, 0] = c * R[i, 0, 0] + s * R[i, 1, 0]
        out[i, 1] = -s * R[i, 0, 0] + c * R[i, 1, 0]
        out[i, 2] = R[i, 2, 0]
        out[i, 3] = c * R[i, 0, 2] + s * R[i, 1, 2]
        out[i, 4] = -s * R[i, 0, 2] + c * R[i, 1, 2]
        out[i, 5] = R[i, 2, 2]
        for j in range(3):
            out[i, 6 + j] = 0.25 * V_CLIP * FM.tanh(vb[i, j] / V_CLIP)
            out[i, 9 + j] = W_CLIP * FM.tanh(w[i, j] / W_CLIP)
        e = np.empty((5, 3))
        for j in range(3):
            e[0, j] = ref[i, j] - pos[i, j]
            e[1, j] = vr[i, j]
            e[2, j] = vr[i, j] - vn[j]
            e[3, j] = ar[i, j]
            e[4, j] = integ[i, j]
        for k in range(5):
            x = c * e[k, 0] + s * e[k, 1]
            y = -s * e[k, 0] + c * e[k, 1]
            e[k, 0] = x
            e[k, 1] = y
        for j in range(3):
            out[i, 12 + j] = 0.25 * DP_CLIP * FM.tanh(e[0, j] / DP_CLIP)
            out[i, 15 + j] = 0.1 * V_CLIP * FM.tanh(e[1, j] / V_CLIP)
            out[i, 18 + j] = 0.25 * DP_CLIP * FM.tanh(e[2, j] / DP_CLIP)
            out[i, 21 + j] = 0.25 * DP_CLIP * FM.tanh(e[3, j] / DP_CLIP)
            out[i, 24 + j] = 0.5 * e[4, j]
        for j in range(5):
            out[i, 27 + j] = prev[i, j]


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
_R0 = np.eye(3)[None]
build_observation(_R0, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 5)))
track_update(TrackMemory(1), np.zeros((1, 3)), np.zeros((1, 3)), 0.01)
build_observation_track(
    _R0, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), TrackMemory(1), np.zeros((1, 5))
)
del _R0
