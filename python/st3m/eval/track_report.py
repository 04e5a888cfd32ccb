"""The "Beyond the paper" section of ``docs/reproduction.md``: the track controller on the suite.

:func:`track_section` flies the PID, ST3M and track through the held-out suite
(:mod:`st3m.eval.suite`, randomised) and renders the rows with the ratios to the PID, plus what the
track method changes from the paper and why. ``st3m reproduce`` appends it when the track policy is
installed.
"""

from __future__ import annotations

from typing import Any

from st3m.eval.suite import GOALS, meets_goals, ratios

__all__ = ["suite_rows", "track_section", "TRACK_NOTES"]

TRACK_NOTES = [
    "### What the track method changes from the paper, and why",
    "",
    "- **Observation v2** (`st3m-obs-v2`, `st3m.envs.observation`): the paper's state terms plus the",
    "  position error to the reference *now*, the reference's velocity and acceleration, the velocity",
    "  error and a bounded error integral, all in the yaw frame the vehicle should fly in. The paper's",
    "  policy only knows where its hover target is, so it lags anything that moves; ST3M patches that",
    "  with three wrappers outside the network. v2 makes them unnecessary.",
    "- **Memory inside the builder.** The reference velocity and acceleration are filtered",
    "  differences of the reference positions (what the ground station has), the heading turns",
    "  towards the reference's motion above 1-3 m/s, and the integral is clipped: one update rule",
    "  (`track_update`) for training, evaluation and the ground station, so the exported ONNX plus",
    "  the builder is the whole controller.",
    "- **Task** (`st3m.envs.track_task`, `st3m.envs.track_ref`): random feasible references, not",
    "  hover targets: HRM's random walk (the paper's task as a special case), take-offs, descents",
    "  towards landings, 0-16 m/s transitions at 1-3.75 m/s^2, climbs and descents up to 3 m/s, turns",
    "  and S-bends capped by the lateral acceleration, any heading; the same randomised world as HRM.",
    "- **Curriculum**: the paper's k generalised to an envelope level 0..1 (speed, acceleration,",
    "  turn rate, climb, jump size), raised by 0.2 when the last 200 episodes track within 1 m on",
    "  average with under 10 % crashes (`st3m.train.track`). The shipped policy was trained with it",
    "  (`--curriculum`); the recipe now starts at level 1 (`--direct`, the default: it tracked and held",
    "  hovers better on the tuning set, `docs/tuning/track_recipe_trials.toml`).",
    "- **Reward** (`st3m.envs.track_reward`): position and velocity tracking, uprightness (attitude",
    "  economy), attitude rate, action rate and heading, bounded terms; a crash costs 20.",
    "- **Planner**: BalancePath puts the targets on the reference (lead 0, as for the PID): the",
    "  policy sees where the reference goes, so it needs no lead.",
    "- **On board**: the track policy flies on the Teensy too (`st3m link --mode onboard`, the",
    "  vehicle's parameter `onboard_controller` = track; `firmware/lib/st3m_core/src/st3m_onboard_track.h`:",
    "  observation v2 with its memory built in C, bound to this builder by",
    "  `tests/test_firmware_obs_track.py`); the link-loss fallback keeps the ST3M policy (observation v1).",
    "",
]


def _c(r: dict[str, Any], q: dict[str, float | None], k: str, nd: int) -> str:
    v = r.get(k)
    if v is None:
        return "-"
    x = q.get(k)
    return f"{v:.{nd}f}" + ("" if x is None else f" ({x:.2f}x)")


def suite_rows(out: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown rows of a :func:`st3m.eval.suite.run_suite` result, ratios to the PID in brackets."""
    lines = [
        "| trajectory | controller | mean P_err (m) | max P_err (m) | mean abs pitch (deg) "
        "| rate RMS (rad/s) | crashed | goals |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for tname, res in out.items():
        rat = ratios(res)
        for name, r in res.items():
            q = rat[name]
            goal = "-" if name == "pid" else ("met" if meets_goals(r, q) else "**missed**")
            cells = [_c(r, q, "pos_err_mean_m", 3), _c(r, q, "pos_err_max_m", 3),
                     _c(r, q, "pitch_mean_abs_deg", 2), _c(r, q, "rate_rms_rad_s", 3)]  # fmt: skip
            lines.append(
                f"| {tname} | {name} | "
                + " | ".join(cells)
                + f" | {r['n_crashed']}/{r['n_seeds']} | {goal} |"
            )
    return lines


def track_section(vehicle, seeds: int = 5, seed: int = 0) -> list[str]:
    """Fly the suite (PID, ST3M, track; randomised) and render the section's lines."""
    from st3m.control.factory import make_controller
    from st3m.eval.suite import run_suite

    ctrls = [make_controller(n, vehicle) for n in ("pid", "st3m", "track")]
    out = run_suite(ctrls, vehicle, seeds=seeds, randomize=True, seed=seed)
    goals = ", ".join(f"{k} <= {g:g}x" for k, g in GOALS)
    return [
        "## Beyond the paper: the track controller on the held-out suite",
        "",
        f"`st3m eval --suite --seeds {seeds} --randomize` (seed {seed}); ratios to the PID in brackets;",
        f"goals: {goals}, no crash. No controller was tuned on these trajectories.",
        "",
        *suite_rows(out),
        "",
        *TRACK_NOTES,
    ]
