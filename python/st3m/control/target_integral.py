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

The values are tuned on the tuning trajectories and a hover acceptance run
with seed 1000 (the acceptance itself uses seed 0):

    python -m st3m.control.target_integral      # prints the sweep

On the shipped policy (acceptance held / tune-transition max and mean error, m):
no integrator 27/100, 4.21/1.57; k_i 0.2: 100, 3.58/1.57; **0.3: 100, 3.41/1.54**; 0.4: 100,
3.29/1.48; 0.5: 99, 3.19/1.43 (with pitch growing from 4.4 to 5.1 deg on it). The still-axis gate
matters: integrating every axis always (still speed 1e9) gives 5.05/2.06 and 6.22 m mean error on
the turn against 5.53. Error clip 0.5-2 m and still speed 0.2-1 m/s change little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError

__all__ = ["TargetIntegral", "TargetIntegrator", "DEFAULT_INTEGRAL"]


@dataclass(frozen=True)
class TargetIntegral:
    """Parameters of the target integrator (see the module docstring)."""

    gain_per_s: float = 0.3  # 1/s, bias rate per metre of (clipped) error
    error_clip_m: float = 1.0  # m, the error is clipped to this per axis before integrating
    bias_max_m: float = 3.0  # m, per axis
    still_speed_m_s: float = 0.5  # m/s, an axis integrates only while the target moves slower along it
    # Speed schedule: one bias per node of the targets' horizontal speed, nodes every
    # ``schedule_step_m_s`` from 0 to ``schedule_max_m_s``, linearly interpolated; 0 = one bias.
    schedule_step_m_s: float = 0.0  # m/s
    schedule_max_m_s: float = 16.0  # m/s

    def __post_init__(self) -> None:
        for name in ("gain_per_s", "error_clip_m", "bias_max_m", "still_speed_m_s", "schedule_step_m_s",
                     "schedule_max_m_s"):  # fmt: skip
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise St3mError(f"TargetIntegral.{name} must be a finite number >= 0, got {v!r}")
        if self.schedule_step_m_s > 0 and self.schedule_max_m_s < self.schedule_step_m_s:
            raise St3mError(
                f"TargetIntegral.schedule_max_m_s ({self.schedule_max_m_s}) must be at least "
                f"schedule_step_m_s ({self.schedule_step_m_s}), or set schedule_step_m_s = 0 for one bias"
            )

    @property
    def speed_nodes(self) -> np.ndarray:
        """(J,) m/s, the horizontal target speeds that each hold a bias ([0] without a schedule)."""
        if self.schedule_step_m_s == 0:
            return np.zeros(1)
        j = int(np.floor(self.schedule_max_m_s / self.schedule_step_m_s + 1e-9))
        return self.schedule_step_m_s * np.arange(j + 1)

    def weights(self, speed: np.ndarray) -> np.ndarray:
        """(N,) horizontal speeds, m/s -> (N, J) interpolation weights over the nodes (rows sum to 1)."""
        nodes = self.speed_nodes
        if nodes.size == 1:
            return np.ones((np.shape(speed)[0], 1))
        s = np.clip(np.nan_to_num(np.asarray(speed, dtype=np.float64), nan=0.0), 0.0, nodes[-1])
        return np.maximum(0.0, 1.0 - np.abs(s[:, None] - nodes[None, :]) / self.schedule_step_m_s)


DEFAULT_INTEGRAL = TargetIntegral()  # what the ST3M controller flies with unless told otherwise


class TargetIntegrator:
    """The integrator's state for N vehicles; :meth:`__call__` returns the shifted targets."""

    def __init__(self, config: TargetIntegral, dt: float) -> None:
        if not dt > 0:
            raise St3mError(f"the control period must be > 0 s, got {dt!r}")
        self.cfg = config
        self.dt = float(dt)
        self.reset(0)

    def reset(self, n: int) -> None:
        self.table = np.zeros((n, self.cfg.speed_nodes.size, 3))  # the bias at each speed node
        self.bias = np.zeros((n, 3))  # the bias applied at the last call

    def __call__(self, targets: np.ndarray, pos: np.ndarray, target_vel: np.ndarray) -> np.ndarray:
        """(N, 3) targets, positions (m, NED) and the targets' velocities (m/s, NED) -> (N, 3) the
        targets to give the policy."""
        p = np.asarray(pos, dtype=np.float64)
        n = p.shape[0]
        t = np.broadcast_to(np.asarray(targets, dtype=np.float64), (n, 3))
        if self.bias.shape[0] != n:
            self.reset(n)
        c = self.cfg
        v = np.asarray(target_vel, dtype=np.float64)
        moving = np.abs(v) > c.still_speed_m_s
        e = t - p
        ok = np.isfinite(e) & ~moving  # a bad estimate never poisons the bias
        step = c.gain_per_s * self.dt * np.clip(np.where(ok, e, 0.0), -c.error_clip_m, c.error_clip_m)
        w = c.weights(np.hypot(v[:, 0], v[:, 1]))  # (N, J)
        self.table = np.clip(self.table + w[:, :, None] * step[:, None, :], -c.bias_max_m, c.bias_max_m)
        self.bias = np.einsum("nj,nja->na", w, self.table)
        return t + self.bias


def _sweep() -> None:  # pragma: no cover - a tuning aid, run by hand
    from dataclasses import replace

    from st3m.eval.acceptance import hover_acceptance
    from st3m.eval.run import evaluate, make_controller
    from st3m.planning.trajectories import TUNING, builtin
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    base = TargetIntegral()
    grid = [None] + [replace(base, gain_per_s=g) for g in (0.2, 0.3, 0.4, 0.5)]
    grid += [replace(base, error_clip_m=e) for e in (0.5, 2.0)]
    grid += [replace(base, still_speed_m_s=s) for s in (0.2, 1.0, 1e9)]
    print("config | acceptance (seed 1000) | per tuning trajectory: mean |pitch| deg, max / mean error m")
    for cfg in grid:
        ctl = make_controller("st3m", vehicle, integral=cfg)
        acc = hover_acceptance(ctl, vehicle, seed=1000)
        row = [str(cfg), f"{acc['successes']}/100"]
        for name in TUNING:
            res, _ = evaluate([ctl], builtin(name), vehicle, seeds=5, randomize=True, seed=100)
            r = res[ctl.name]
            row.append(
                f"{name} {r['pitch_mean_abs_deg']:.2f} {r['pos_err_max_m']:.2f}/{r['pos_err_mean_m']:.2f}"
            )
        print(" | ".join(row), flush=True)


if __name__ == "__main__":  # pragma: no cover
    _sweep()
