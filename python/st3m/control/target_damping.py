"""Velocity damping for a hover chaser: shift the target against the vehicle's velocity error.

The learned hover policy sees where its target is, not how fast it moves. On
a moving target it overshoots and swings about it: in the 12 m/s cruise of
the transition (docs/reproduction.md, Fig. 7) the shipped policy's pitch
swings by about +-5 deg and its altitude by 1-2 m. The ST3M
controller adds a derivative term around the policy, on the target, as the
target integrator (:mod:`st3m.control.target_integral`) adds an integral one:

    shift = clip(k_d (v_target - v), +-s_max)   (per axis; k_d horizontal and vertical)
    the policy chases target + shift

``v`` is the vehicle's velocity (NED, from the estimate) and ``v_target`` the
hover targets' velocity (their motion over the last tick). A vehicle faster
than its target sees the target pulled back, and eases off before it
overshoots; one that falls behind sees it pushed ahead. On a still target
the shift only opposes the vehicle's own motion (damping about the hover
point); in steady tracking (``v = v_target``) it is zero, so the integrator's
and BalancePath's work is unchanged.

The gains are tuned on the ST3M tuning trajectories (``ST3M_TUNING``, 5
randomised seeds from seed 100, BalancePath lead 0.45 s, integrator 0.4/s,
2 m at the time (0.5/s since: ``st3m.control.target_integral``), heading
follow on) with a hover acceptance at seed 1000, as the
integrator's are:

    python -m st3m.control.target_damping      # prints the sweep

(The sweep flies the controller's current settings, since then lead 0.38 s
and integrator 0.5/s, so a re-run prints slightly different numbers from the
table below.)

The choice is the lowest ``st3m tune-planner`` score among settings that
pass that acceptance (95 of 100). On the shipped policy (score; acceptance
held; mean |pitch| deg, max / mean error m on three of the four tuning
trajectories):

    k_d h, v (s)  score  held  tune-transition    tune-turn          tune-cruise
    off           2.459  100   5.38 3.55 / 1.44   8.10 4.71 / 2.21   5.45 4.06 / 1.55
    0.2  0        2.157  100   4.27 3.46 / 1.16   7.31 4.37 / 2.09   4.62 3.31 / 1.15
    0.6  0        2.030  100   4.28 3.36 / 1.13   7.07 3.67 / 1.86   4.51 3.24 / 0.99
    1    0        1.980  100   4.28 3.31 / 1.14   7.09 3.05 / 1.67   4.45 3.31 / 0.99
    1.5  0        1.951   99   4.31 3.27 / 1.19   7.03 2.49 / 1.49   4.42 3.49 / 1.05
    2    0        1.952   97   4.34 3.25 / 1.25   7.05 2.29 / 1.42   4.42 3.53 / 1.12
    3    0        1.990   84   4.39 3.23 / 1.37   7.14 2.39 / 1.43   4.42 3.45 / 1.20
    0    0.3      2.245  100   4.41 3.10 / 1.13   8.09 4.71 / 2.26   4.78 3.32 / 1.27
    1.5  0.3      1.907   99   4.31 2.80 / 1.11   7.03 2.48 / 1.50   4.36 3.39 / 1.05
    1.5  0.6      1.876   99   4.32 2.51 / 1.06   7.03 2.48 / 1.51   4.33 3.25 / 1.06
    1.5  1        1.853   99   4.34 2.33 / 1.03   7.01 2.47 / 1.51   4.34 3.07 / 1.08
    1.5  1.5      1.844   99   4.37 2.28 / 1.04   7.02 2.45 / 1.50   4.37 2.88 / 1.11   <- shipped
    1.5  2.5      1.844   97   4.38 2.18 / 1.09   7.01 2.46 / 1.48   4.42 2.67 / 1.19

(1.5 s / 2.5 s ties at three decimals; the higher acceptance decides.
The table predates the controller's land detector, which moves the scores
by about 0.001.) The
clip barely matters: 1.5, 0 with 4 m scores 1.946. Higher gains cost hover
precision (84 of 100 held at 3 s) and buy little more. The search went: the
horizontal gain at the old lead 0.6 s (best near 1-1.5 s), then the lead
(0.45 s: the shift already pushes a lagging vehicle's target ahead), this
table at 0.45 s, the integrator's sweep, and the lead once more (0.38 s;
the table in ``st3m.eval.controllers``). ``st3m eval --no-damping`` turns
it off.

Scores are ratios to the PID of the time, since re-tuned
(``st3m.control.pid_tune``); this sweep was not re-run against it (the lead's
was, and kept its choice: ``st3m.eval.controllers``).
"""

from __future__ import annotations

from dataclasses import dataclass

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
    t = np.asarray(targets, dtype=np.float64)
    err = np.asarray(target_vel, dtype=np.float64) - np.asarray(vel, dtype=np.float64)
    gain = np.array([config.gain_h_s, config.gain_h_s, config.gain_v_s])
    shift = np.clip(np.where(np.isfinite(err), gain * err, 0.0), -config.shift_max_m, config.shift_max_m)
    return t + shift


def _sweep() -> None:  # pragma: no cover - a tuning aid, run by hand
    from st3m.control.factory import make_controller
    from st3m.eval.acceptance import hover_acceptance
    from st3m.eval.planner_tune import pid_reference, score_on_tuning, tuning_cells
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    ref = pid_reference(vehicle)
    pairs = [(0.2, 0.0), (0.6, 0.0), (1.0, 0.0), (1.5, 0.0), (2.0, 0.0), (3.0, 0.0), (0.0, 0.3), (1.5, 0.3)]
    pairs += [(1.5, 0.6), (1.5, 1.0), (1.5, 1.5), (1.5, 2.5)]
    grid = [None] + [TargetDamping(h, v) for h, v in pairs] + [TargetDamping(1.5, 0.0, 4.0)]
    print(
        "k_d h, v (s) | acceptance (seed 1000) | score | per tuning trajectory: mean |pitch| deg, max/mean m"
    )
    for cfg in grid:
        ctl = make_controller("st3m", vehicle, damping=cfg)  # cfg None: off
        acc = hover_acceptance(ctl, vehicle, seed=1000)
        name = "off" if cfg is None else f"{cfg.gain_h_s:g}, {cfg.gain_v_s:g} (clip {cfg.shift_max_m:g} m)"
        row = [name, f"{acc['successes']}/100"]
        print(" | ".join(row + tuning_cells(score_on_tuning(ctl, vehicle, ref))), flush=True)


if __name__ == "__main__":  # pragma: no cover
    _sweep()
