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
gain. ``k_i`` sets how fast (0.3/s: a time constant of about 3 s, much
slower than the policy's own position loop, so the two do not fight); the
error clip bounds the integration rate after a target jump, ``b_max``
bounds windup.

An axis integrates only while the target holds still along it (its speed
along the axis below ``still_speed_m_s``). While a target moves, the
distance to it is the chase lag BalancePath plans for (its lead puts the
target ahead on purpose), not an offset to remove, so the bias on that axis
is held. In cruise the along-track axis holds and the vertical one keeps
correcting the altitude.

The values are tuned on the ST3M tuning trajectories (``ST3M_TUNING``, 5
randomised seeds from seed 100, BalancePath lead 0.45 s, velocity damping
1.5 s / 1.5 s, heading follow on) and a hover acceptance run with seed 1000
(the acceptance itself uses seed 0):

    python -m st3m.control.target_integral      # prints the sweep

(The sweep flies the controller's current settings, since then lead 0.38 s,
so a re-run prints slightly different numbers from the table below.)

The choice is the lowest ``st3m tune-planner`` score (geometric mean of the
ST3M / PID ratios of Table II's measures over the four trajectories) among
settings that pass that acceptance (95 of 100). On the shipped policy (score;
acceptance held; mean |pitch| deg, max / mean error m on tune-transition and
tune-cruise):

    k_i 1/s  clip m  still m/s  score  held  tune-transition    tune-cruise
    off                         2.240   16   4.30 2.88 / 1.37   4.35 6.84 / 2.53
    0.2      1       0.5        1.987  100   4.31 2.51 / 1.32   4.37 3.08 / 1.81
    0.3      1       0.5        1.937  100   4.32 2.46 / 1.26   4.37 2.96 / 1.49
    0.4      1       0.5        1.886   99   4.36 2.29 / 1.14   4.37 2.89 / 1.29
    0.5      1       0.5        1.854   99   4.39 2.34 / 1.02   4.38 2.86 / 1.15
    0.3      2       0.5        1.877  100   4.34 2.22 / 1.16   4.36 2.95 / 1.24
    0.4      2       0.5        1.844   99   4.37 2.28 / 1.04   4.37 2.88 / 1.11
    0.4      3       0.5        1.844   99   4.37 2.28 / 1.04   4.37 2.88 / 1.11
    0.5      2       0.5        1.826   98   4.39 2.32 / 0.96   4.37 2.85 / 1.03   <- shipped
    0.4      2       0.2        1.868   99   4.37 2.33 / 1.08   4.39 2.88 / 1.13
    0.4      2       1          1.833   99   4.35 2.20 / 1.00   4.36 2.88 / 1.09
    0.4      2       always     2.441   99   4.31 3.86 / 1.66   4.35 4.07 / 2.09

(The table predates the controller's land detector, which moves the scores
by about 0.001. 0.4/s, 2 m was the choice before the velocity damping, at lead 0.6 s,
scoring 2.442 there; 0.3/s, 1 m before ``tune-cruise`` joined the set.)
The still-axis gate matters: integrating every axis always ("always")
loses a third of the gain. Without the integrator the policy holds only 16
of 100 acceptance episodes within 0.2 m: its steady offset stays.

Scores are ratios to the PID of the time, since re-tuned
(``st3m.control.pid_tune``); this sweep was not re-run against it (the lead's
was, and kept its choice: ``st3m.eval.controllers``).
"""

from __future__ import annotations

from dataclasses import dataclass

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
        p = np.asarray(pos, dtype=np.float64)
        n = p.shape[0]
        t = np.broadcast_to(np.asarray(targets, dtype=np.float64), (n, 3))
        if self.bias.shape[0] != n:
            self.reset(n)
        c = self.cfg
        moving = np.abs(np.asarray(target_vel, dtype=np.float64)) > c.still_speed_m_s
        e = t - p
        ok = np.isfinite(e) & ~moving  # a bad estimate never poisons the bias
        step = c.gain_per_s * self.dt * np.clip(np.where(ok, e, 0.0), -c.error_clip_m, c.error_clip_m)
        self.bias = np.clip(self.bias + step, -c.bias_max_m, c.bias_max_m)
        return t + self.bias


def _sweep() -> None:  # pragma: no cover - a tuning aid, run by hand
    from dataclasses import replace

    from st3m.control.factory import make_controller
    from st3m.eval.acceptance import hover_acceptance
    from st3m.eval.planner_tune import pid_reference, score_on_tuning, tuning_cells
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    ref = pid_reference(vehicle)
    base = TargetIntegral()
    grid = [None] + [replace(base, gain_per_s=g, error_clip_m=e)
                     for g, e in ((0.2, 1.0), (0.3, 1.0), (0.4, 1.0), (0.5, 1.0), (0.3, 2.0), (0.4, 2.0),
                                  (0.4, 3.0), (0.5, 2.0))]  # fmt: skip
    grid += [replace(base, gain_per_s=0.4, error_clip_m=2.0, still_speed_m_s=s) for s in (0.2, 1.0, 1e9)]
    print("config | acceptance (seed 1000) | score | per tuning trajectory: mean |pitch| deg, max/mean m")
    for cfg in grid:
        ctl = make_controller("st3m", vehicle, integral=cfg)
        acc = hover_acceptance(ctl, vehicle, seed=1000)
        row = [str(cfg), f"{acc['successes']}/100"]
        print(" | ".join(row + tuning_cells(score_on_tuning(ctl, vehicle, ref))), flush=True)


if __name__ == "__main__":  # pragma: no cover
    _sweep()
