"""``st3m eval --suite``: six held-out trajectories, one table per run with the ratios to the PID.

The suite is for judging only: no controller, gain or policy is tuned on it (the tuning trajectories
are ``st3m.planning.trajectories.TUNING``/``ST3M_TUNING``; the track policy trains on random
references, :mod:`st3m.envs.track_ref`). Each entry is a trajectory and, for the gusty hover, a
stronger wind (that entry is always flown randomised: the gusts are its point).

============================  =================================================================
name                          what
============================  =================================================================
transition                    the paper-like take-off, transition to 16 m/s, cruise, back, land
suite-climb-transition        take-off, a transition to 12 m/s climbing 12 m (2.8 m/s at most), cruise
suite-diagonal-sbend          heading 132 deg, 12 m/s, an S-bend (2 x 45 deg, radius 60 m)
suite-figure-eight            a figure-eight at 8 m/s (two full turns of radius 22 m)
suite-landing                 from a hover at 12 m to the ground 30 m away
suite-gusty-hover             30 s hover in 6 m/s wind with 2.5 m/s gusts (tau 1 s)
============================  =================================================================

:data:`TUNING_SET` holds the tuning trajectories (``ST3M_TUNING``) in the same form, so that
``st3m eval --tuning-set`` can compare training seeds or recipes with the same table and verdicts
without ever looking at the suite.

The goals (issue 17) a controller is judged against, per trajectory and as ratios to the PID:
mean position error <= 0.8x, max <= 1.0x, mean |pitch| <= 1.0x, attitude-rate RMS <= 1.0x, no crash.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.eval.run import evaluate
from st3m.planning.trajectories import ST3M_TUNING, Trajectory, _Builder, builtin, smoothstep5
from st3m.sim.params import VehicleParams
from st3m.sim.randomization import Randomization

__all__ = ["SUITE", "TUNING_SET", "SuiteEntry", "run_suite", "ratios", "GOALS", "meets_goals"]


@dataclass(frozen=True)
class SuiteEntry:
    make: Callable[[], Trajectory]
    randomization: Randomization | None = None  # None: the default draws
    always_randomize: bool = False


def _climbing_speed_change(b: _Builder, dur: float, v0: float, v1: float, heading: float, dz: float) -> None:
    """A straight speed change (as ``_Builder.speed_change``) while climbing ``dz`` m rest-to-rest."""
    p0 = b.last.copy()
    d = np.array([math.cos(heading), math.sin(heading), 0.0])

    def f(tau: np.ndarray) -> np.ndarray:
        i5 = tau**4 * (2.5 - 3.0 * tau + tau * tau)
        p = p0 + (dur * (v0 * tau + (v1 - v0) * i5))[:, None] * d
        p[:, 2] -= dz * smoothstep5(tau)
        return p

    b._add(dur, f)


def _climb_transition() -> Trajectory:
    b = _Builder((0.0, 0.0, 0.0))
    b.hold(1.0)
    b.move(4.0, (0.0, 0.0, -6.0))
    b.hold(2.0)
    _climbing_speed_change(b, 8.0, 0.0, 12.0, 0.0, 12.0)  # +12 m while speeding up: 2.8 m/s at most
    b.speed_change(8.0, 12.0, 12.0, 0.0)
    b.speed_change(6.0, 12.0, 0.0, 0.0)
    b.hold(3.0)
    return b.build("suite-climb-transition", on_ground=True)


def _diagonal_sbend() -> Trajectory:
    hdg = math.radians(132.0)
    b = _Builder((0.0, 0.0, -15.0))
    b.hold(2.0)
    b.speed_change(6.0, 0.0, 12.0, hdg)
    b.speed_change(3.0, 12.0, 12.0, hdg)
    hdg = b.arc(12.0, 60.0, math.radians(45.0), hdg, 0.0)
    hdg = b.arc(12.0, 60.0, -math.radians(45.0), hdg, 0.0)
    b.speed_change(3.0, 12.0, 12.0, hdg)
    b.speed_change(6.0, 12.0, 0.0, hdg)
    b.hold(3.0)
    return b.build("suite-diagonal-sbend")


def _figure_eight() -> Trajectory:
    b = _Builder((0.0, 0.0, -12.0))
    b.hold(2.0)
    hdg = 0.3
    b.speed_change(4.0, 0.0, 8.0, hdg)
    hdg = b.arc(8.0, 22.0, 2 * math.pi, hdg, 0.0)
    hdg = b.arc(8.0, 22.0, -2 * math.pi, hdg, 0.0)
    b.speed_change(4.0, 8.0, 0.0, hdg)
    b.hold(3.0)
    return b.build("suite-figure-eight")


def _landing() -> Trajectory:
    b = _Builder((0.0, 0.0, -12.0))
    b.hold(2.0)
    b.move(10.0, (24.0, -18.0, -4.0))
    b.move(5.0, (24.0, -18.0, 0.0))
    b.hold(3.0)
    return b.build("suite-landing")


def _gusty_hover() -> Trajectory:
    b = _Builder((3.0, -2.0, -10.0))
    b.hold(30.0)
    return b.build("suite-gusty-hover")


GUSTS = Randomization(wind_max_m_s=6.0, gust_sigma_m_s=2.5, gust_tau_s=1.0)

SUITE: dict[str, SuiteEntry] = {
    "transition": SuiteEntry(lambda: builtin("transition")),
    "suite-climb-transition": SuiteEntry(_climb_transition),
    "suite-diagonal-sbend": SuiteEntry(_diagonal_sbend),
    "suite-figure-eight": SuiteEntry(_figure_eight),
    "suite-landing": SuiteEntry(_landing),
    "suite-gusty-hover": SuiteEntry(_gusty_hover, GUSTS, always_randomize=True),
}

# The tuning trajectories, for choosing among seeds and recipes (never for judging).
TUNING_SET: dict[str, SuiteEntry] = {name: SuiteEntry(make) for name, make in ST3M_TUNING.items()}

# key, goal ratio to the PID (<=)
GOALS = (("pos_err_mean_m", 0.8), ("pos_err_max_m", 1.0), ("pitch_mean_abs_deg", 1.0),
         ("rate_rms_rad_s", 1.0))  # fmt: skip


def ratios(res: dict[str, Any], base: str = "pid") -> dict[str, dict[str, float | None]]:
    """Each controller's metrics over the ``base`` controller's (None where a value is missing/zero)."""
    out: dict[str, dict[str, float | None]] = {}
    b = res.get(base)
    for name, r in res.items():
        row: dict[str, float | None] = {}
        for k, _ in GOALS:
            x, y = r.get(k), (b or {}).get(k)
            row[k] = x / y if x is not None and y else None
        out[name] = row
    return out


def meets_goals(r: dict[str, Any], ratio: dict[str, float | None]) -> bool:
    """All four ratio goals met and no seed crashed."""
    ok = all(ratio[k] is not None and ratio[k] <= g for k, g in GOALS)
    return ok and r["n_crashed"] == 0


def run_suite(
    controllers: list[Controller],
    vehicle: VehicleParams,
    seeds: int = 5,
    randomize: bool = False,
    seed: int = 0,
    names: list[str] | None = None,
    progress: Callable[[str, float, int], None] | None = None,
    entries: dict[str, SuiteEntry] | None = None,
) -> dict[str, dict[str, Any]]:
    """Fly every controller through every trajectory of ``entries`` (default :data:`SUITE`;
    ``names``: a subset); returns ``{trajectory: {controller: summary}}``."""
    entries = SUITE if entries is None else entries
    out: dict[str, dict[str, Any]] = {}
    for tname in names or list(entries):
        e = entries[tname]

        def tick(done: float, total: int, tname: str = tname) -> None:
            if progress is not None:
                progress(tname, done, total)

        rnd = randomize or e.always_randomize
        res, _ = evaluate(controllers, e.make(), vehicle, seeds=seeds, randomize=rnd, seed=seed,
                          progress=tick, randomization=e.randomization)  # fmt: skip
        out[tname] = {k: {kk: vv for kk, vv in v.items() if kk != "per_seed"} for k, v in res.items()}
    return out
