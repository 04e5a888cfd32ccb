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
randomised seeds from seed 100, BalancePath lead 0.6 s) and a hover
acceptance run with seed 1000 (the acceptance itself uses seed 0):

    python -m st3m.control.target_integral      # prints the sweep

The choice is the lowest ``st3m tune-planner`` score (geometric mean of the
ST3M / PID ratios of Table II's measures over the four trajectories) among
settings that pass that acceptance. On the shipped policy (score;
acceptance held; max / mean error m on tune-transition and tune-cruise):

    k_i 1/s  clip m   score  held  tune-transition  tune-cruise
    off               3.159  25    4.21 / 1.57      18.20 / 4.72
    0.2      1        2.641  100   3.58 / 1.57       5.66 / 2.45
    0.3      1        2.554  100   3.41 / 1.54       4.87 / 1.98
    0.4      1        2.510  100   3.29 / 1.48       4.60 / 1.71
    0.5      1        2.471  99    3.19 / 1.43       4.51 / 1.49
    0.3      2        2.471  100   3.22 / 1.44       4.38 / 1.55
    0.4      2        2.442  100   3.16 / 1.39       4.18 / 1.37   <- shipped
    0.4      3        2.446  100   3.14 / 1.39       4.10 / 1.35
    0.5      2        2.459  99    3.17 / 1.41       4.00 / 1.35

(0.3 / 1 m was the choice before ``tune-cruise`` joined the set.) Higher
gains trade pitch for error: tune-transition's mean |pitch| goes from 4.6
deg at 0.3 / 1 m to 5.4 deg at 0.4 / 2 m. The still-axis gate matters: at
0.4 / 2 m, integrating every axis always (still speed 1e9) scores 3.388
(5.81 / 2.69 on tune-transition, 7.77 / 3.00 on tune-cruise); still speed
1 m/s scores 2.478, and 0.2 m/s 2.436, 0.2 % below the shipped 0.5 m/s
(seen only in a later re-run of the sweep; left for the next tuning pass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError

__all__ = ["TargetIntegral", "TargetIntegrator", "DEFAULT_INTEGRAL"]


@dataclass(frozen=True)
class TargetIntegral:
    """Parameters of the target integrator (see the module docstring)."""

    gain_per_s: float = 0.4  # 1/s, bias rate per metre of (clipped) error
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

    from st3m.eval.acceptance import hover_acceptance
    from st3m.eval.planner_tune import pid_reference, score_on_tuning, tuning_cells
    from st3m.eval.run import make_controller
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    ref = pid_reference(vehicle)
    base = TargetIntegral()
    grid = [None] + [replace(base, gain_per_s=g, error_clip_m=e)
                     for g, e in ((0.2, 1.0), (0.3, 1.0), (0.4, 1.0), (0.5, 1.0), (0.3, 2.0), (0.4, 2.0),
                                  (0.4, 3.0), (0.5, 2.0))]  # fmt: skip
    grid += [replace(base, still_speed_m_s=s) for s in (0.2, 1.0, 1e9)]
    print("config | acceptance (seed 1000) | score | per tuning trajectory: mean |pitch| deg, max/mean m")
    for cfg in grid:
        ctl = make_controller("st3m", vehicle, integral=cfg)
        acc = hover_acceptance(ctl, vehicle, seed=1000)
        row = [str(cfg), f"{acc['successes']}/100"]
        print(" | ".join(row + tuning_cells(score_on_tuning(ctl, vehicle, ref))), flush=True)


if __name__ == "__main__":  # pragma: no cover
    _sweep()
