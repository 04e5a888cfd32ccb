"""The tracking task's step reward, as one pure batched function (``st3m train --task track``).

``r = W_POS exp(-d / 1 m) + W_PREC exp(-d / 0.2 m) + W_VEL exp(-e_v / 1 m/s) + W_UP up
- W_RATE R_omega - W_SMOOTH R_da - W_HEAD (1 - cos(heading error))``, and ``CRASH_PENALTY`` once on a
crash, where

* ``d = |p_ref - p|`` (m) and ``e_v = |v_ref - v|`` (m/s, NED): position and velocity tracking. The
  1 m term pulls from afar, the 0.2 m term buys precision, the velocity term asks the vehicle to move
  *with* the reference (what a hover chaser lacks: it only learns to be somewhere);
* ``up = z_b . z_e`` = cos(tilt): attitude economy, the paper's point (a smooth transition at low
  pitch; the tilt rotors, not the body, should carry the forward force);
* ``R_omega = sum_j tanh(omega_j / 2 rad/s)^2 / 3`` in [0, 1]: no attitude-rate chatter;
* ``R_da = sum_j (a_j - a_prev_j)^2 / 20`` in [0, 1] (actions in [-1, 1], 5 channels, each step at
  most 2): smoothness of the action;
* heading: the body x axis against the yaw frame's (``psi`` of the observation's memory), projected
  on the horizontal, so the wing faces the way the reference goes.

All terms are bounded, so a step scores at most ``MAX_STEP_REWARD`` = W_POS + W_PREC + W_VEL + W_UP.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM

__all__ = ["track_reward", "W_POS", "W_PREC", "W_VEL", "W_UP", "W_RATE", "W_SMOOTH", "W_HEAD",
           "CRASH_PENALTY", "MAX_STEP_REWARD"]  # fmt: skip

W_POS = 1.0
W_PREC = 0.5
W_VEL = 0.5
W_UP = 0.5
W_RATE = 0.2
W_SMOOTH = 0.3
W_HEAD = 0.2
POS_SCALE = 1.0  # m
PREC_SCALE = 0.2  # m
VEL_SCALE = 1.0  # m/s
RATE_SCALE = 2.0  # rad/s
CRASH_PENALTY = -20.0
MAX_STEP_REWARD = W_POS + W_PREC + W_VEL + W_UP


@nb.njit(cache=True, error_model="numpy")  # NaN in, NaN out, never an exception
def track_reward(e_pos, e_vel, up, omega, action, prev_action, cos_heading):
    """(N, 3) m, (N, 3) m/s, (N,), (N, 3) rad/s, (N, 5), (N, 5), (N,) -> (N,) step rewards (no crash
    term: the task adds ``CRASH_PENALTY``). ``cos_heading``: cos of the horizontal heading error."""
    n = up.shape[0]
    out = np.empty(n)
    for i in range(n):
        d = math.sqrt(e_pos[i, 0] ** 2 + e_pos[i, 1] ** 2 + e_pos[i, 2] ** 2)
        ev = math.sqrt(e_vel[i, 0] ** 2 + e_vel[i, 1] ** 2 + e_vel[i, 2] ** 2)
        rw = 0.0
        for j in range(3):
            rw += FM.tanh(omega[i, j] / RATE_SCALE) ** 2
        da = 0.0
        for j in range(5):
            da += (action[i, j] - prev_action[i, j]) ** 2
        r = W_POS * math.exp(-d / POS_SCALE) + W_PREC * math.exp(-d / PREC_SCALE)
        r += W_VEL * math.exp(-ev / VEL_SCALE) + W_UP * up[i]
        r -= W_RATE * rw / 3.0 + W_SMOOTH * da / 20.0 + W_HEAD * (1.0 - cos_heading[i])
        out[i] = r
    return out
