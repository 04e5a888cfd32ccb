"""Integral action for a hover chaser: shift the target the policy sees until the vehicle sits on it.

The learned hover policy is a memoryless map from the observation to the
command. Under a steady disturbance it does not know about (a heavier or
weaker airframe than nominal, a steady wind, a biased estimate; domain
randomisation draws all of them) it settles where its output balances the
disturbance: a steady offset from the target, 0.1-0.3 m for the shipped
policy, as a proportional-derivative loop would. The classic cure is an
integrator; the policy's observation has none, so the ST3M controller adds
one around it, on the target:

    b <- clip(b + k_i dt clip(target - p, +-e_max), +-b_max)   (per axis)
    the policy chases target + b

In steady state ``p = target``: the offset is gone whatever the policy's
gain. ``k_i`` sets how fast (0.5/s: a time constant of about 2 s, slower
than the policy's own position loop, so the two do not fight); the error
clip bounds the integration rate after a target jump, ``b_max`` bounds
windup.

An axis integrates only while the target holds still along it (its speed
along the axis below ``still_speed_m_s``). While a target moves, the
distance to it is the chase lag BalancePath plans for (its lead puts the
target ahead on purpose), not an offset to remove, so the bias on that axis
is held. In cruise the along-track axis holds and the vertical one keeps
correcting the altitude.

``st3m eval --no-integral`` turns it off. The shipped values were chosen on
the tuning trajectories with a hover acceptance by ``st3m tune-sweep
integral``; the record is ``docs/tuning/integral.toml`` (see ``docs/tuning.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from st3m.errors import St3mError

__all__ = ["TargetIntegral", "TargetIntegrator", "DEFAULT_INTEGRAL"]


@dataclass(frozen=True)
class TargetIntegral:
    """Parameters of the target integrator (see the module docstring)."""

    gain_per_s: float = 0.5  # 1/s, bias rate per metre of (clipped) error
    error_clip_m: float = 2.0  # m, the error is clipped to this per axis before integrating
    bias_max_m: float = 3.0  # m, per axis
    still_speed_m_s: float = 0.5  # m/s, an axis integrates only while the target moves slower along it

    def __post_init__(self) -> None:
        for name in ("gain_per_s", "error_clip_m", "bias_max_m", "still_speed_m_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"TargetIntegral.{name} must be a finite number >= 0, got {v!r}")


DEFAULT_INTEGRAL = TargetIntegral()  # what the ST3M controller flies with unless told otherwise


class TargetIntegrator:
    """The integrator's state for N vehicles; :meth:`__call__` returns the shifted targets."""

    def __init__(self, config: TargetIntegral, dt: float) -> None:
        if not dt > 0:
            raise St3mError(f"the control period must be > 0 s, got {dt!r}")
        self.cfg = config
        self.dt = float(dt)
        self.bias = np.zeros((0, 3))

    def reset(self, n: int) -> None:
        self.bias = np.zeros((n, 3))

    def __call__(self, targets: np.ndarray, pos: np.ndarray, target_vel: np.ndarray) -> np.ndarray:
        """(N, 3) targets, positions (m, NED) and the targets' velocities (m/s, NED) -> (N, 3) the
        targets to give the policy."""
        p = np.ascontiguousarray(pos, dtype=np.float64)
        n = p.shape[0]
        t, tv = _rows(targets, n), _rows(target_vel, n)
        if self.bias.shape[0] != n:
            self.reset(n)
        c = self.cfg
        out = np.empty((n, 3))
        _integrate(t, p, tv, self.bias, c.gain_per_s * self.dt, c.still_speed_m_s, c.error_clip_m,
                   c.bias_max_m, out)  # fmt: skip
        return out


def _rows(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` as contiguous float64 (n, 3), broadcast when it is not already (the common case is)."""
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (n, 3) and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n, 3)))


@nb.njit(cache=True)
def _integrate(t, p, tv, bias, gain_dt, still, e_max, b_max, out):
    """The rule of the module docstring per element (compiled; bias updated in place)."""
    for i in range(t.shape[0]):
        for j in range(3):
            e = t[i, j] - p[i, j]
            # integrate only a finite error on an axis the target holds still along (|NaN| > x is False)
            ok = math.isfinite(e) and not abs(tv[i, j]) > still
            x = min(max(e, -e_max), e_max) if ok else 0.0
            b = bias[i, j] + gain_dt * x
            bias[i, j] = min(max(b, -b_max), b_max)
            out[i, j] = t[i, j] + bias[i, j]


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
_integrate(*(np.zeros((1, 3)) for _ in range(4)), 0.0, 0.0, 0.0, 0.0, np.zeros((1, 3)))
