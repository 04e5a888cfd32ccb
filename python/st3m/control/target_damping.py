"""Velocity damping for a hover chaser: shift the target against the vehicle's velocity error.

The learned hover policy sees where its target is, not how fast it moves. On
a moving target it overshoots and swings about it: in the 12 m/s cruise of
the transition (docs/reproduction.md, Fig. 7) the bare policy's pitch swings
by about +-5 deg and its altitude by 1-2 m. The ST3M controller adds a
derivative term around the policy, on the target, as the target integrator
(:mod:`st3m.control.target_integral`) adds an integral one:

    shift = clip(k_d (v_target - v), +-s_max)   (per axis; k_d horizontal and vertical)
    the policy chases target + shift

``v`` is the vehicle's velocity (NED, from the estimate) and ``v_target`` the
hover targets' velocity (their motion over the last tick). A vehicle faster
than its target sees the target pulled back, and eases off before it
overshoots; one that falls behind sees it pushed ahead. On a still target
the shift only opposes the vehicle's own motion (damping about the hover
point); in steady tracking (``v = v_target``) it is zero, so the integrator's
and BalancePath's work is unchanged. Higher gains cost hover precision.

``st3m eval --no-damping`` turns it off. The shipped gains were chosen on the
tuning trajectories with a hover acceptance by ``st3m tune-sweep damping``;
the record is ``docs/tuning/damping.toml`` (see ``docs/tuning.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.errors import St3mError

__all__ = ["TargetDamping", "DEFAULT_DAMPING", "damped_targets"]


@dataclass(frozen=True)
class TargetDamping:
    """Parameters of the velocity damping on the target (see the module docstring)."""

    gain_h_s: float = 1.5  # s, target shift per m/s of horizontal velocity error (north and east)
    gain_v_s: float = 1.5  # s, the same for the vertical axis
    shift_max_m: float = 2.0  # m, per axis

    def __post_init__(self) -> None:
        for name in ("gain_h_s", "gain_v_s", "shift_max_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"TargetDamping.{name} must be a finite number >= 0, got {v!r}")


DEFAULT_DAMPING = TargetDamping()  # what the ST3M controller flies with unless told otherwise


def damped_targets(
    config: TargetDamping, targets: np.ndarray, vel: np.ndarray, target_vel: np.ndarray
) -> np.ndarray:
    """(N, 3) targets (m), vehicle velocities and target velocities (m/s, all NED) -> (N, 3) the
    targets shifted by ``clip(k_d (target_vel - vel), +-shift_max)``. A non-finite velocity shifts
    nothing on its axis (a bad estimate never throws the target)."""
    f = np.ascontiguousarray
    t, v, tv = f(targets, dtype=np.float64), f(vel, dtype=np.float64), f(target_vel, dtype=np.float64)
    shape = t.shape
    if not t.shape == v.shape == tv.shape or t.ndim != 2:  # rows broadcast as numpy would
        shape = np.broadcast_shapes(t.shape, v.shape, tv.shape)
        t, v, tv = (f(np.broadcast_to(a, shape).reshape(-1, 3)) for a in (t, v, tv))
    out = np.empty(t.shape)
    _damp(t, v, tv, config.gain_h_s, config.gain_v_s, config.shift_max_m, out)
    return out.reshape(shape)


@nb.njit(cache=True)
def _damp(t, v, tv, gain_h, gain_v, s_max, out):
    """``t + clip(k_d (tv - v), +-s_max)`` per element, 0 where the error is not finite (compiled)."""
    for i in range(t.shape[0]):
        for j in range(3):
            err = tv[i, j] - v[i, j]
            x = (gain_v if j == 2 else gain_h) * err if math.isfinite(err) else 0.0
            out[i, j] = t[i, j] + min(max(x, -s_max), s_max)


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
_damp(*(np.zeros((1, 3)) for _ in range(3)), 0.0, 0.0, 0.0, np.zeros((1, 3)))
