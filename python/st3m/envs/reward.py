"""The HRM step reward (paper Sec. IV-B, Algorithm 1), as a pure batched function.

Paper: ``R_step = proj_{z_e}(z_b) R_proj - W_V R_V - W_omega R_omega``, given
``if t Delta P <= 1`` (Algorithm 1, line 10). Our reading, and why:

* ``up = z_b . z_e`` - the projection of the body z axis on the earth z axis,
  i.e. cos(tilt): 1 level, 0 on its side, -1 inverted.
* ``R_V = |tanh(V / 5 m/s)|^2 / 3`` and ``R_omega = |tanh(omega / 2 rad/s)|^2 / 3``:
  bounded in [0, 1], so the weights W_V = 0.2 and W_omega = 0.1 keep the
  meaning they have in the paper (relative importance) whatever the speed.
* The line ``if t Delta P <= 1`` is read as a gate on the velocity term only:
  within 1 m of the target the vehicle is asked to be still; away from it,
  it must move, and penalising its speed would make it crawl between far
  targets. Uprightness and the angular-rate term count everywhere (without
  them the policy learnt pitch oscillations on the way to the target).
* Reaching: ``exp(-|Delta P| / 1 m)`` plus ``0.5 (1 - min(|Delta P|, 20 m) / 20 m)``
  (a gentle slope that still pulls from 10 m away) plus a precision term
  ``0.5 exp(-|Delta P| / 0.2 m)`` (without it the policy settled 0.3 m off the
  target: the 1 m term is too flat there). The paper implies a target term
  (the policy must reach targets) but does not write it.

So ``r = exp(-d) + 0.5 (1 - min(d, 20) / 20) + 0.5 exp(-d / 0.2) + up - 0.1 R_omega
- [d <= 1 m] 0.2 R_V`` with d = |Delta P| in metres, bounded by ``MAX_STEP_REWARD``
= 3.0; the task adds a small heading term within 1 m and ``CRASH_PENALTY``
once on a crash. A 1000-step episode spent on the target scores about 2,950.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM

__all__ = [
    "hover_reward",
    "step_reward",
    "W_V",
    "W_OMEGA",
    "REACH_RADIUS",
    "CRASH_PENALTY",
    "MAX_STEP_REWARD",
]

W_V = 0.2
W_OMEGA = 0.1
REACH_RADIUS = 1.0  # m, the paper's "Delta P <= 1"
APPROACH_WEIGHT = 0.5
APPROACH_RANGE = 20.0  # m
CRASH_PENALTY = -10.0
PRECISION_WEIGHT = 0.5
PRECISION_RADIUS = 0.2  # m
MAX_STEP_REWARD = 2.0 + APPROACH_WEIGHT + PRECISION_WEIGHT


@nb.njit(inline="always", cache=True, error_model="numpy")
def step_reward(up, vx, vy, vz, wx, wy, wz, dx, dy, dz):
    """The step reward of one vehicle (the module docstring's formula): ``up`` = cos(tilt), body
    velocity (m/s), body rates (rad/s) and Delta P (m, NED) as scalars. The one copy of the formula:
    :func:`hover_reward` and the task's compiled step call it."""
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    r_v = FM.tanh(vx / 5.0) ** 2 + FM.tanh(vy / 5.0) ** 2 + FM.tanh(vz / 5.0) ** 2
    r_w = FM.tanh(wx / 2.0) ** 2 + FM.tanh(wy / 2.0) ** 2 + FM.tanh(wz / 2.0) ** 2
    r = math.exp(-d / REACH_RADIUS) + APPROACH_WEIGHT * (1.0 - min(d, APPROACH_RANGE) / APPROACH_RANGE)
    r += PRECISION_WEIGHT * math.exp(-d / PRECISION_RADIUS)
    r += up - W_OMEGA * r_w / 3.0
    if d <= REACH_RADIUS:
        r -= W_V * r_v / 3.0
    return r


@nb.njit(cache=True, error_model="numpy")  # NaN in, NaN out (as numpy), never an exception
def hover_reward(up: np.ndarray, v_body: np.ndarray, omega: np.ndarray, delta_p: np.ndarray) -> np.ndarray:
    """(N,), (N, 3), (N, 3), (N, 3) -> (N,) step rewards (compiled; the module docstring's formula)."""
    n = up.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = step_reward(up[i], v_body[i, 0], v_body[i, 1], v_body[i, 2], omega[i, 0], omega[i, 1],
                             omega[i, 2], delta_p[i, 0], delta_p[i, 1], delta_p[i, 2])  # fmt: skip
    return out
