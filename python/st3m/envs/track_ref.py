"""Random feasible references for the tracking task: one episode's reference positions at 100 Hz.

:func:`draw_reference` gives ``(T + 1, 3)`` NED positions (10 ms apart) of one of four kinds:

* ``HOVER`` - HRM's random walk (the paper's task as a special case): a hover point that jumps by
  ``Rand(-k, k)`` per axis every 4 s (``k`` grows with the curriculum); with probability
  ``hold_p`` instead one point held the whole episode (what the hover acceptance asks: reach it and
  stay, where a steady offset from the airframe, wind or a sensor bias must be integrated away);
* ``FLY`` - segments of 2-5 s, each with a new speed (0 .. ``v_max``) reached at a random
  acceleration (1 .. ``a_max``, jerk-limited), a yaw rate (turns and, from one segment to the next,
  S-bends) capped by the lateral acceleration ``a_lat_max`` and a climb or descent rate
  (``+-climb_max``); any initial heading; a share starts already moving;
* ``TAKEOFF`` - from the ground (gear height) up to 5-15 m at up to ``climb_max``, then a hold;
* ``LANDING`` - from a hover at 5-15 m to the ground at a new point up to 15 m away.

The envelope is an :class:`Envelope`; :func:`envelope_at` is the curriculum's (level 0 .. 1:
0 gentle, 1 the full 16 m/s, 3.75 m/s^2, +-3 m/s flight envelope). Everything is seeded by the
``numpy`` generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["Envelope", "envelope_at", "draw_reference", "HOVER", "FLY", "TAKEOFF", "LANDING",
           "KIND_NAMES", "FULL_ENVELOPE"]  # fmt: skip

HOVER, FLY, TAKEOFF, LANDING = 0, 1, 2, 3
KIND_NAMES = ("hover", "fly", "takeoff", "landing")
_MAX_SEG = 16
MIN_ALT_M = 4.0  # m, flying references stay above this (they climb away from it)
MAX_ALT_M = 50.0


@dataclass(frozen=True)
class Envelope:
    """The flight envelope references are drawn from (units in the names)."""

    v_max_m_s: float = 16.0
    a_max_m_s2: float = 3.75
    a_lat_max_m_s2: float = 4.0  # turns: speed * yaw rate
    yaw_rate_max_rad_s: float = 0.6
    climb_max_m_s: float = 3.0
    hover_k_m: float = 5.0  # HRM jump range per axis
    start_offset_m: float = 1.0  # the vehicle starts within this of the reference


FULL_ENVELOPE = Envelope()


def envelope_at(level: float, full: Envelope = FULL_ENVELOPE) -> Envelope:
    """The curriculum's envelope at ``level`` in [0, 1] (the paper's k, generalised): speed,
    acceleration, turn rate and climb grow linearly from a gentle start to ``full``."""
    c = min(max(float(level), 0.0), 1.0)

    def lerp(lo: float, hi: float) -> float:
        return lo + (hi - lo) * c

    return Envelope(
        v_max_m_s=lerp(3.0, full.v_max_m_s),
        a_max_m_s2=lerp(1.0, full.a_max_m_s2),
        a_lat_max_m_s2=lerp(1.0, full.a_lat_max_m_s2),
        yaw_rate_max_rad_s=lerp(0.2, full.yaw_rate_max_rad_s),
        climb_max_m_s=lerp(0.5, full.climb_max_m_s),
        hover_k_m=lerp(1.0, full.hover_k_m),
        start_offset_m=lerp(0.3, full.start_offset_m),
    )


def draw_reference(rng: np.random.Generator, kind: int, env: Envelope, steps: int, dt: float,
                   gear_height_m: float, hold_p: float = 0.0
                   ) -> tuple[np.ndarray, float, np.ndarray]:  # fmt: skip
    """One reference: ``(pos (steps + 1, 3) m NED, heading psi0 rad, v0 (3,) m/s NED)``.

    ``v0`` is the reference's velocity at the start (non-zero for a flying start). ``hold_p``: the
    share of ``HOVER`` references that hold one point (0 draws nothing more, so the stream of draws
    is that of the recipes without holds)."""
    psi0 = rng.uniform(-math.pi, math.pi)
    u = rng.uniform(0.0, 1.0, (_MAX_SEG, 8))
    alt = rng.uniform(6.0, 25.0)
    start = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), -alt])
    pos = np.empty((steps + 1, 3))
    if kind == HOVER:
        hold = hold_p > 0.0 and rng.uniform() < hold_p
        _hover(pos, start, u, 0.0 if hold else env.hover_k_m, int(round(4.0 / dt)))
        return pos, psi0, np.zeros(3)
    if kind == TAKEOFF:
        start[2] = -gear_height_m
        top = rng.uniform(5.0, 15.0)
        rate = rng.uniform(0.5, 1.0) * env.climb_max_m_s
        _move(
            pos,
            start,
            start + np.array([0.0, 0.0, -top]),
            rng.uniform(0.5, 2.0) / dt,
            max(top / rate * 1.875, 1.0) / dt,
        )  # a quintic's peak rate is 1.875 x its mean
        return pos, psi0, np.zeros(3)
    if kind == LANDING:
        alt = rng.uniform(5.0, 15.0)
        start[2] = -alt
        r, ang = rng.uniform(0.0, 15.0), rng.uniform(-math.pi, math.pi)
        end = start + np.array([r * math.cos(ang), r * math.sin(ang), alt - gear_height_m])
        rate = rng.uniform(0.4, 1.0) * max(env.climb_max_m_s, 1.0)
        dur = max(alt / rate, r / 4.0, 2.0) * 1.875
        _move(pos, start, end, rng.uniform(0.5, 2.0) / dt, dur / dt)
        return pos, psi0, np.zeros(3)
    flying = rng.uniform() < 0.3
    s0 = rng.uniform(0.0, env.v_max_m_s) if flying else 0.0
    _fly(pos, start, psi0, s0, u, env.v_max_m_s, env.a_max_m_s2, env.a_lat_max_m_s2,
         env.yaw_rate_max_rad_s, env.climb_max_m_s, dt)  # fmt: skip
    return pos, psi0, np.array([s0 * math.cos(psi0), s0 * math.sin(psi0), 0.0])


@nb.njit(cache=True)
def _hover(pos, start, u, k, cycle):
    p = start.copy()
    seg = 0
    for i in range(pos.shape[0]):
        if i > 0 and i % cycle == 0 and seg < u.shape[0]:
            for j in range(3):
                p[j] += (2.0 * u[seg, j] - 1.0) * k
            p[2] = min(max(p[2], -40.0), -3.0)
            seg += 1
        pos[i] = p


@nb.njit(cache=True)
def _move(pos, a, b, t0, dur):
    """Hold at ``a`` for ``t0`` steps, then a quintic smoothstep to ``b`` over ``dur`` steps, hold."""
    for i in range(pos.shape[0]):
        x = min(max((i - t0) / dur, 0.0), 1.0)
        s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        for j in range(3):
            pos[i, j] = a[j] + (b[j] - a[j]) * s


@nb.njit(cache=True)
def _fly(pos, start, psi, s, u, v_max, a_max, a_lat, r_max, climb, dt):
    p = start.copy()
    acc = 0.0
    r = 0.0
    w = 0.0  # climb rate, m/s up
    seg, seg_end = 0, 0
    s_t, a_t, r_t, w_t = s, 1.0, 0.0, 0.0
    for i in range(pos.shape[0]):
        if i >= seg_end and seg < u.shape[0]:
            q = u[seg]
            seg_end = i + int((2.0 + 3.0 * q[0]) / dt)
            if q[1] < 0.75:
                s_t = v_max * q[2]
            a_t = 1.0 + (a_max - 1.0) * q[3]
            r_t = (2.0 * q[4] - 1.0) * r_max if q[5] < 0.6 else 0.0
            w_t = (2.0 * q[6] - 1.0) * climb if q[7] < 0.5 else 0.0
            seg += 1
        alt = -p[2]
        wt = w_t
        if alt < MIN_ALT_M and wt < 0.0:
            wt = -wt
        if alt > MAX_ALT_M and wt > 0.0:
            wt = -wt
        a_cmd = min(max((s_t - s) / 0.7, -a_t), a_t)
        acc += (a_cmd - acc) * dt / 0.3  # jerk-limited
        s = max(s + acc * dt, 0.0)
        cap = min(r_max, a_lat / max(s, 1.0))
        r += (min(max(r_t, -cap), cap) - r) * dt / 0.5
        w += (wt - w) * dt / 0.7
        psi += r * dt
        pos[i, 0] = p[0]
        pos[i, 1] = p[1]
        pos[i, 2] = p[2]
        p[0] += s * math.cos(psi) * dt
        p[1] += s * math.sin(psi) * dt
        p[2] -= w * dt
