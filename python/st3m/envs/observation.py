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

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM

__all__ = [
    "OBS_DIM",
    "OBS_LAYOUT",
    "OBS_LOW",
    "OBS_HIGH",
    "build_observation",
    "softclip",
    "V_CLIP",
    "W_CLIP",
    "DP_CLIP",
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


@nb.njit(cache=True, error_model="numpy")  # NaN in, NaN out (as numpy), never an exception
def _build(R, v, w, dp, prev, out):
    """The layout of the module docstring, row by row (compiled: one pass, no temporaries)."""
    for i in range(R.shape[0]):
        for j in range(3):
            out[i, j] = R[i, j, 0]
            out[i, 3 + j] = R[i, j, 2]
            out[i, 6 + j] = 0.25 * V_CLIP * FM.tanh(v[i, j] / V_CLIP)
            out[i, 9 + j] = W_CLIP * FM.tanh(w[i, j] / W_CLIP)
            out[i, 12 + j] = 0.25 * DP_CLIP * FM.tanh(dp[i, j] / DP_CLIP)
        for j in range(5):
            out[i, 15 + j] = prev[i, j]
