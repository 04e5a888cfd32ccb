"""The HRM step reward (paper Sec. IV-B, Algorithm 1), as a pure batched function.

Paper: ``R_step = proj_{z_e}(z_b) R_proj - W_V R_V - W_omega R_omega``, given
``if t Delta P <= 1`` (Algorithm 1, line 10). Our reading, and why:

* ``up = z_b . z_e`` - the projection of the body z axis on the earth z axis,
  i.e. cos(tilt): 1 level, 0 on its side, -1 inverted.
* ``R_V = |tanh(V / 5 m/s)|^2 / 3`` and ``R_omega = |tanh(omega / 2 rad/s)|^2 / 3``:
  bounded in [0, 1], so the weights W_V = 0.2 and W_omega = 0.1 keep the
  meaning they have in the paper (relative importance) whatever the speed.
* The line ``if t Delta P <= 1`` is read as: the hover-quality terms count
  only within 1 m of the target. Away from it, a dense reaching term
  ``exp(-|Delta P| / 1 m)`` pulls the vehicle towards the target without
  penalising the speed it needs to get there (penalising speed everywhere
  would make the policy crawl between far targets). The paper implies this
  term (the policy must reach targets) but does not write it.

So ``r = exp(-d) + [d <= 1 m] (up - 0.2 R_V - 0.1 R_omega)`` with d = |Delta P|,
bounded in [-0.3, 2]; a crash adds ``CRASH_PENALTY`` once.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["hover_reward", "W_V", "W_OMEGA", "REACH_RADIUS", "CRASH_PENALTY", "MAX_STEP_REWARD"]

W_V = 0.2
W_OMEGA = 0.1
REACH_RADIUS = 1.0  # m, the paper's "Delta P <= 1"
CRASH_PENALTY = -10.0
MAX_STEP_REWARD = 2.0


@nb.njit(cache=True)
def hover_reward(up: np.ndarray, v_body: np.ndarray, omega: np.ndarray, delta_p: np.ndarray) -> np.ndarray:
    """(N,), (N, 3), (N, 3), (N, 3) -> (N,) step rewards (compiled; same maths as the docstring)."""
    n = up.shape[0]
    out = np.empty(n)
    for i in range(n):
        d = math.sqrt(delta_p[i, 0] ** 2 + delta_p[i, 1] ** 2 + delta_p[i, 2] ** 2)
        r_v = 0.0
        r_w = 0.0
        for j in range(3):
            r_v += math.tanh(v_body[i, j] / 5.0) ** 2
            r_w += math.tanh(omega[i, j] / 2.0) ** 2
        r = math.exp(-d / REACH_RADIUS)
        if d <= REACH_RADIUS:
            r += up[i] - W_V * r_v / 3.0 - W_OMEGA * r_w / 3.0
        out[i] = r
    return out
