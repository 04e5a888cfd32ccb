"""What only the critic sees in the tracking task (``TrackTrainConfig.asymmetric_critic``).

An asymmetric actor-critic gives the value function inputs the policy cannot have at run time: the
true state instead of the noisy estimate, the randomised world (wind, latency, airframe, sensor
biases) and the reference's future. The critic then judges a state by what really happens in it,
not by an average over the worlds it might be in, so its advantages are less noisy; the actor, the
only network that is exported, still sees observation v2 alone (:mod:`st3m.envs.observation`).

With the option on, the task appends these ``PRIV_DIM`` floats after the 32 of observation v2;
:class:`st3m.train.asym.AsymmetricActorCriticPolicy` feeds the first 32 to the actor and all to the
critic. Vectors are in the observation's yaw frame (heading ``psi`` of :class:`TrackMemory`):

=======  =====================================================================  =====
index    quantity                                                                units
=======  =====================================================================  =====
0:3      0.25 * sigma_10(p_ref - p), the true position error                     m
3:6      0.1 * sigma_30(v), the true NED velocity                                m/s
6:9      wind / 3 m/s, steady plus gust, the air's velocity                      m/s
9        latency / its maximum (0 .. 1; 0-30 ms)                                 -
10:17    (parameter / nominal - 1) / fraction, mass, Ixx, Iyy, Izz, k_f, k_m,   -
         tau_motor (each in [-1, 1]; :data:`st3m.sim.randomization.
         PHYSICS_COLUMNS`)
17:20    velocity-estimate bias / its 1-sigma level                              -
20:23    rate-estimate bias / its 1-sigma level                                  -
23:26    0.1 * (p_ref(t + 0.5 s) - p_ref(t)), the reference's near future        m
26:29    0.1 * (p_ref(t + 1 s) - p_ref(t))                                       m
29       time left in the episode, 1 at the start, 0 at the end                  -
30       curriculum level (0 .. 1)                                               -
=======  =====================================================================  =====

Without randomisation the world terms are zero (the nominal airframe, no wind, no latency).
"""

from __future__ import annotations

import numpy as np

from st3m.sim.frames import rotmat
from st3m.sim.randomization import PHYSICS_COLUMNS, PHYSICS_FRACTIONS

__all__ = ["PRIV_DIM", "PRIV_BOUND", "privileged_features", "PREVIEW_S"]

PRIV_DIM = 31
PREVIEW_S = (0.5, 1.0)  # s ahead, the reference's future the critic sees
PRIV_BOUND = 10.0  # the observation space's bound on every privileged entry (a Box needs one)


def _yaw(v: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 3) NED vectors in the yaw frame of headings with cos ``c``, sin ``s``."""
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def privileged_features(task) -> np.ndarray:
    """(N, PRIV_DIM) float32: the table above for every vehicle of a
    :class:`st3m.envs.track_task.TrackTask` in its current state."""
    plant, cfg = task.plant, task.cfg
    x = plant.state
    n = x.shape[0]
    c, s = np.cos(task.mem.psi), np.sin(task.mem.psi)
    out = np.zeros((n, PRIV_DIM))
    ref = task.ref_now()
    out[:, 0:3] = 2.5 * np.tanh(_yaw(ref - x[:, 0:3], c, s) / 10.0)
    v_ned = np.einsum("nij,nj->ni", rotmat(x[:, 6:10]), x[:, 3:6])
    out[:, 3:6] = 3.0 * np.tanh(_yaw(v_ned, c, s) / 30.0)
    if plant.randomize:
        r = plant.rnd
        out[:, 6:9] = _yaw(plant.wind, c, s) / 3.0
        out[:, 9] = plant.latency / max(r.max_latency_steps, 1)
        for b, (col, name) in enumerate(zip(PHYSICS_COLUMNS, PHYSICS_FRACTIONS, strict=True)):
            f = getattr(r, name)
            if f > 0:
                out[:, 10 + b] = (plant.ptable[:, col] / plant.base_ptable[:, col] - 1.0) / f
        if r.velocity_bias_m_s > 0:
            out[:, 17:20] = plant.vel_bias / r.velocity_bias_m_s
        if r.rate_bias_rad_s > 0:
            out[:, 20:23] = plant.rate_bias / r.rate_bias_rad_s
    T = cfg.max_steps
    rows = np.arange(n)
    for k, ahead in enumerate(PREVIEW_S):
        j = np.minimum(task.steps + int(round(ahead / cfg.dt)), T)
        out[:, 23 + 3 * k : 26 + 3 * k] = 0.1 * _yaw(task.refs[rows, j] - ref, c, s)
    out[:, 29] = 1.0 - np.minimum(task.steps, T) / T
    out[:, 30] = task.level
    return np.clip(out, -PRIV_BOUND, PRIV_BOUND).astype(np.float32)
