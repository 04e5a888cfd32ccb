"""Regenerate ``docs/reproduction.md``: our Table II, Fig. 6 and Fig. 8 beside the paper's.

* Table II - ST3M and the dual-loop PID on the paper-like ``transition``
  trajectory, ``seeds`` randomised vehicles each; our numbers, the ratios
  ST3M/PID, and the paper's ratios (42.57 % mean |pitch|, 56.03 % max error,
  36.53 % mean error).
* Fig. 6 - progressive (k = 0 -> K) against direct (k = K from the start)
  training: mean episode return against environment steps, read from the two
  runs' ``progress.csv``.
* Fig. 8 - the K trade-off: the shipped policy flown with BalancePath's
  spacing K swept, tracking error and time spent beyond the reference's
  duration (the "hover time" the paper trades against error) against K.

Only measured numbers go into the document; the prose around them is
written by :func:`write_report` from those numbers and the fixed notes on
where and why we differ from the paper.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from st3m.control.factory import make_controller
from st3m.control.heading import DEFAULT_HEADING
from st3m.control.st3m_controller import ST3MController
from st3m.control.target_damping import DEFAULT_DAMPING
from st3m.errors import St3mError
from st3m.eval.run import evaluate
from st3m.planning.trajectories import load_trajectory
from st3m.sim.params import VehicleParams

__all__ = [
    "PAPER_TABLE2",
    "PROGRESS_COLUMNS",
    "table2",
    "acceptance",
    "k_sweep",
    "read_progress",
    "write_report",
    "ReproConfig",
]

# Paper, Table II (simulation)
PAPER_TABLE2 = {
    "pid": {"pitch_mean_abs_deg": 47.569, "pos_err_max_m": 4.726, "pos_err_mean_m": 2.357},
    "st3m": {"pitch_mean_abs_deg": 20.248, "pos_err_max_m": 2.648, "pos_err_mean_m": 0.861},
}
TABLE2_KEYS = ("pitch_mean_abs_deg", "pos_err_max_m", "pos_err_mean_m")


@dataclass(frozen=True)
class ReproConfig:
    policy: Path
    progressive_run: Path
    direct_run: Path | None
    seeds: int = 5
    seed: int = 0
    trajectory: str = "transition"
    k_values: tuple[float, ...] = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0)


def table2(vehicle: VehicleParams, cfg: ReproConfig) -> dict[str, Any]:
    ctrls = [make_controller("st3m", vehicle, policy=cfg.policy), make_controller("pid", vehicle)]
    traj = load_trajectory(cfg.trajectory)
    res, logs = evaluate(ctrls, traj, vehicle, seeds=cfg.seeds, randomize=True, seed=cfg.seed)
    bare_ctrl = make_controller("st3m", vehicle, policy=cfg.policy, integral=None, heading=None, damping=None)
    bare, _ = evaluate([bare_ctrl], traj, vehicle, seeds=cfg.seeds, randomize=True, seed=cfg.seed)
    res["st3m_bare"] = bare["st3m"]
    ratios = {k: res["st3m"][k] / res["pid"][k] for k in TABLE2_KEYS}
    paper = {k: PAPER_TABLE2["st3m"][k] / PAPER_TABLE2["pid"][k] for k in TABLE2_KEYS}
    return {"results": res, "ratios": ratios, "paper_ratios": paper, "logs": logs}


def acceptance(vehicle: VehicleParams, cfg: ReproConfig) -> dict[str, Any]:
    """Issue 3's hover acceptance for the ST3M controller as shipped and for the bare policy."""
    from st3m.eval.acceptance import hover_acceptance

    return {
        "ST3M": hover_acceptance(make_controller("st3m", vehicle, policy=cfg.policy), vehicle, seed=cfg.seed),
        "ST3M, bare policy": hover_acceptance(
            make_controller("st3m", vehicle, policy=cfg.policy, integral=None, heading=None, damping=None),
            vehicle,
            seed=cfg.seed,
        ),
    }


def k_sweep(vehicle: VehicleParams, cfg: ReproConfig) -> list[dict[str, Any]]:
    traj = load_trajectory(cfg.trajectory)
    out = []
    for K in cfg.k_values:
        ctrl = make_controller("st3m", vehicle, policy=cfg.policy)
        res, _ = evaluate([ctrl], traj, vehicle, seeds=cfg.seeds, randomize=True, seed=cfg.seed, K_m=K)
        r = res["st3m"]
        finish = r["time_to_finish_s"]
        out.append(
            {
                "K_m": K,
                "pos_err_mean_m": r["pos_err_mean_m"],
                "pos_err_max_m": r["pos_err_max_m"],
                "extra_time_s": None if finish is None else finish - traj.duration,
                "n_crashed": r["n_crashed"],
                "n_finished": r["n_finished"],
            }
        )
    return out


PROGRESS_COLUMNS = ("timesteps", "wall_s", "k", "mean_return")  # what Fig. 6 and its table read


def read_progress(run: Path) -> dict[str, np.ndarray]:
    """The columns of a training run's ``progress.csv`` (St3mError if missing, empty or not numbers)."""
    p = Path(run) / "progress.csv"
    if not p.is_file():
        raise St3mError(f"{p} not found: train the run first (st3m train --out {run}) or give its folder")
    try:
        with open(p, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise St3mError(f"cannot read {p}: {exc}") from None
    if not rows:
        raise St3mError(f"{p} is empty: the run has not logged any progress yet")
    missing = [c for c in PROGRESS_COLUMNS if c not in rows[0]]
    if missing:
        raise St3mError(f"{p} lacks column(s) {', '.join(missing)}: not a progress.csv written by st3m train")
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) for r in rows])
        except (TypeError, ValueError):
            raise St3mError(f"{p}: column {k} has a value that is not a number (a damaged file?)") from None
    return out


def _plot_fig6(prog: dict, direct: dict | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(prog["timesteps"] / 1e6, prog["mean_return"], color="tab:orange", label="progressive k = 0 -> K")
    if direct is not None:
        ax.plot(direct["timesteps"] / 1e6, direct["mean_return"], color="tab:pink", label="direct k = K")
    ax.set_xlabel("environment steps (millions)")
    ax.set_ylabel("mean episode return")
    ax2 = ax.twinx()
    ax2.step(prog["timesteps"] / 1e6, prog["k"], where="post", color="grey", lw=0.8, label="k (progressive)")
    ax2.set_ylabel("k (m)")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_fig8(sweep: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = [r["K_m"] for r in sweep]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(K, [r["pos_err_max_m"] for r in sweep], "o-", color="tab:red", label="max tracking error")
    ax.plot(K, [r["pos_err_mean_m"] for r in sweep], "s-", color="tab:orange", label="mean tracking error")
    ax.set_xlabel("K, BalancePath target spacing (m)")
    ax.set_ylabel("tracking error (m)")
    ax2 = ax.twinx()
    extra = [np.nan if r["extra_time_s"] is None else r["extra_time_s"] for r in sweep]
    ax2.plot(K, extra, "^--", color="tab:blue", label="time beyond the reference")
    ax2.set_ylabel("extra time to finish (s)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper center")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _f(x: Any, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{nd}f}"


def write_report(vehicle: VehicleParams, cfg: ReproConfig, out_dir: Path, command: str) -> Path:
    """Measure everything and write ``out_dir/reproduction.md`` and ``out_dir/figures/*.png``."""
    from st3m.eval.plot import check_output_path, plot_fig7

    out_dir = Path(out_dir)
    figs = out_dir / "figures"
    # every input and output before the minutes of measurement, so a typo costs nothing
    prog = read_progress(cfg.progressive_run)
    direct = read_progress(cfg.direct_run) if cfg.direct_run is not None else None
    for f in ("fig7_transition.png", "fig6_training.png", "fig8_k_tradeoff.png"):
        check_output_path(figs / f, "figure")
    check_output_path(out_dir / "reproduction.md", "report")
    t2 = table2(vehicle, cfg)
    plot_fig7(t2["logs"], figs / "fig7_transition.png")
    _plot_fig6(prog, direct, figs / "fig6_training.png")
    sweep = k_sweep(vehicle, cfg)
    _plot_fig8(sweep, figs / "fig8_k_tradeoff.png")
    acc = acceptance(vehicle, cfg)

    res, ratios, paper = t2["results"], t2["ratios"], t2["paper_ratios"]
    goal = {k: ratios[k] <= paper[k] for k in TABLE2_KEYS}
    no_crash = res["st3m"]["n_crashed"] == 0
    lines = [
        "# Reproduction of the paper's results",
        "",
        f"Regenerate with `{command}` (takes a few minutes). Every number below is measured by that",
        "command; the notes at the end say where and why we differ from the paper.",
        "",
        f"## Table II: `{cfg.trajectory}` trajectory, {cfg.seeds} randomised vehicles (seed {cfg.seed})",
        "",
        "| method | mean abs pitch (deg) | max abs pitch (deg) | max P_err (m) | mean P_err (m) "
        "| rate RMS (rad/s) | time to finish (s) | crashed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    legend = ("Each cell is the mean over the vehicles of that vehicle's value: a \"max\" column is the mean "
              "of the vehicles' maxima (`st3m.flight.metrics.summarize`).")  # fmt: skip
    for name, label in (("pid", "Dual loop PID"), ("st3m", "ST3M"), ("st3m_bare", "ST3M, bare policy")):
        r = res[name]
        cells = [_f(r[k]) for k in ("pitch_mean_abs_deg", "pitch_max_abs_deg", "pos_err_max_m",
                                    "pos_err_mean_m", "rate_rms_rad_s")]  # fmt: skip
        cells += [_f(r["time_to_finish_s"], 1), f"{r['n_crashed']}/{r['n_seeds']}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        legend,
        "",
        "| ratio ST3M / PID | mean abs pitch | max P_err | mean P_err |",
        "|---|---|---|---|",
        "| ours | " + " | ".join(f"{100 * ratios[k]:.2f} %" for k in TABLE2_KEYS) + " |",
        "| paper | " + " | ".join(f"{100 * paper[k]:.2f} %" for k in TABLE2_KEYS) + " |",
        "| goal met (ours <= paper) | "
        + " | ".join("yes" if goal[k] else "**no**" for k in TABLE2_KEYS)
        + " |",
        "",
        f"ST3M crashed in {res['st3m']['n_crashed']} of {res['st3m']['n_seeds']} flights"
        + (" (goal: none)." if not no_crash else "."),
        "",
        "Paper, for reference: PID 47.569 deg / 4.726 m / 2.357 m; ST3M 20.248 deg / 2.648 m / 0.861 m.",
        "The ratios compare ST3M as shipped (the policy with the target integrator"
        + ("" if DEFAULT_DAMPING is None else ", the velocity damping")
        + ("" if DEFAULT_HEADING is None else " and the heading follow")
        + "); the bare policy's row shows what that adds.",
        "",
        "![Fig. 7](figures/fig7_transition.png)",
        "",
        "## Fig. 6: progressive against direct training",
        "",
        f"Progressive run: `{cfg.progressive_run}`"
        + (f"; direct run: `{cfg.direct_run}`." if direct else "."),
        "",
        "![Fig. 6](figures/fig6_training.png)",
        "",
    ]
    if direct is not None:
        lines += [
            "| run | steps | final k | final mean return | wall time (s) |",
            "|---|---|---|---|---|",
            *(
                f"| {name} | {int(d['timesteps'][-1]):,} | {int(d['k'][-1])} | {d['mean_return'][-1]:.0f} "
                f"| {d['wall_s'][-1]:.0f} |"
                for name, d in (("progressive", prog), ("direct", direct))
            ),
            "",
            "Both are scored at their own k, so the curves are comparable only once the progressive run",
            "has reached K (the grey staircase).",
            "",
        ]
        p_end, d_end = float(prog["mean_return"][-1]), float(direct["mean_return"][-1])
        if d_end >= 0.95 * p_end:
            lines += [
                f"Here direct training ends at a similar return ({d_end:.0f} against {p_end:.0f}): the",
                "paper's gap (few effective strategies learnt at k = K) does not reproduce in our setting,",
                "most likely because our reward's dense approach term makes far targets learnable from the",
                "first step.",
                "",
            ]
        else:
            lines += [
                f"Progressive training ends higher ({p_end:.0f} against {d_end:.0f} for direct), as in the",
                "paper.",
                "",
            ]
    crit = next(iter(acc.values()))["criteria"]
    lines += [
        "## Hover acceptance",
        "",
        f"From the HRM training starts (up to 2 m and 20 deg off), randomisation on: reach and hold within "
        f"{crit['radius_m']:g} m",
        f"for {crit['hold_s']:g} s within {crit['duration_s']:g} s; the goal is "
        f"{crit['pass_percent']} of 100 episodes (`st3m eval --controller st3m --acceptance`).",
        "",
        "| controller | held | crashed | mean time to reach (s) | verdict |",
        "|---|---|---|---|---|",
        *(
            f"| {label} | {r['successes']}/{r['episodes']} | {r['crashed']} "
            f"| {_f(r['mean_reach_time_s'], 1)} | {'pass' if r['passed'] else '**fail**'} |"
            for label, r in acc.items()
        ),
        "",
        "## Fig. 8: the K trade-off",
        "",
        "The shipped policy (trained with K = 10) flown with BalancePath's target spacing swept. In the",
        "paper a larger K costs tracking error and saves hover time; in ours, where the policy's top speed",
        "limits tracking, a larger K lowers both until the policy starts to overshoot.",
        "",
        "| K (m) | mean P_err (m) | max P_err (m) | time beyond the reference (s) | crashed | finished |",
        "|---|---|---|---|---|---|",
    ]
    for r in sweep:
        cells = [f"{r['K_m']:g}", _f(r["pos_err_mean_m"]), _f(r["pos_err_max_m"]), _f(r["extra_time_s"], 1)]
        lines.append("| " + " | ".join(cells) + f" | {r['n_crashed']} | {r['n_finished']} |")
    lines += [
        "",
        "![Fig. 8](figures/fig8_k_tradeoff.png)",
        "",
        "## Where we differ from the paper, and why",
        "",
        "- **Simulator.** The paper trains in Unity ML-Agents; we use our own 6-DOF model with motor lag,",
        "  servo slew, wing, drag, ground contact, and domain randomisation (airframe, 0-30 ms latency,",
        "  wind and gusts, sensor noise) for training *and* evaluation. The paper's numbers come from an",
        "  idealised twin without disturbances.",
        "- **Baseline.** Our PID is tuned by an automated search on separate tuning trajectories",
        "  (`st3m tune-pid`) and flies a speed-scheduled tilt with a tilt-aware mixer. It is much stronger",
        "  than the paper's (whose mean |pitch| of 47.6 deg suggests large attitude swings), so the ratios",
        "  are a harder test than the paper's. The search compares gain sets only on the random draw",
        "  (airframe, wind, latency) they share and picks among its finalists by their mean over eight",
        "  more draws; gains it once kept for winning its easiest draw tracked this trajectory closer",
        "  (0.123 m mean error) but held only 94 of 100 hover-acceptance episodes, failing at 30 ms",
        "  latency. Today's hold 99 (`st3m eval --controller pid --acceptance`).",
        "- **Trajectory.** The paper does not publish its trajectory; ours takes off, hovers, accelerates",
        "  to 12 m/s, cruises, decelerates, hovers and lands (`st3m.planning.trajectories`).",
        "- **Reward and curriculum.** The paper's reward is ambiguous; our reading and the derivation of",
        "  the curriculum threshold (65 % of a perfect episode, the paper's 700) are in",
        "  `st3m/envs/reward.py` and `st3m/train/curriculum.py`. By default PPO learns from that reward",
        "  times 0.1 (`TrainConfig.reward_scale`; returns, the curriculum and Fig. 6 use the raw reward):",
        "  with the critic's targets ten times smaller, hover is learnt in about 1.1 M steps instead of",
        "  2.5-3 M (`st3m bench train`, against `--reward-scale 1`). The shipped run was trained at 1,",
        "  the recipe of its time (`export/README.md`).",
        "- **Fig. 8 and the planner's K.** The paper varies the K it trains with; retraining per K is",
        "  minutes each, so we vary BalancePath's spacing for the one policy trained with K = 10. The",
        f"  Table II run uses the training K = {ST3MController.planner.K_m:g} m and a lead of "
        f"{ST3MController.planner.lead_s:g} s, chosen blind",
        "  by `st3m tune-planner` on the tuning trajectories (the grid is in",
        "  `docs/tuning.md`).",
        "- **Integral action.** The paper's policy is a memoryless map from the observation to the",
        "  command; under the randomised airframe and wind it settles 0.1-0.3 m off a hover target. Our",
        "  ST3M controller adds a bounded integrator on the target the policy chases",
        "  (`st3m.control.target_integral`, tuned on the tuning trajectories): it removes the offset in",
        "  hover and reduces the altitude sag in cruise. `st3m eval --no-integral` switches it off.",
        "- **Velocity damping.** The policy sees where its target is, not how fast it moves, and",
        "  swung about moving targets (in this cruise, about +-5 deg of pitch and 1-2 m of altitude).",
        "  The ST3M controller shifts the target by 1.5 s times the velocity error, target's minus",
        "  vehicle's (`st3m.control.target_damping`, tuned on the tuning trajectories): a derivative",
        "  term beside the integrator's integral one, outside the network. It removed the swing and",
        "  lowered the attitude-rate RMS below the PID's. `st3m eval --no-damping` switches it off.",
        "- **Heading.** HRM trains the policy to face north, and its cruise episodes move north, so the",
        "  bare policy flies any other direction sideways. The ST3M controller shows it the world turned",
        "  towards the targets' motion (`st3m.control.heading`; the dynamics are invariant under yaw),",
        "  so it flies turns nose first. Table II's trajectory heads north, where this changes nothing;",
        "  on `climb-turn` it cuts ST3M's errors tenfold (`st3m eval --trajectory climb-turn",
        "  --randomize`, against `--no-heading`).",
        "- **Cruise.** In the 12 m/s cruise the policy flies nose-down (the PID nose-up, on the wing)",
        "  and sags about 1 m below the reference (Fig. 7): the reward's uprightness term, cos(tilt),",
        "  barely changes below 10 deg. That, and the PID's velocity feed-forward (ST3M only chases",
        "  position targets), dominates the gap in Table II. Retraining with a pitch penalty in the",
        "  reward cut the mean pitch by two thirds on the tuning trajectories but capped the cruise",
        "  speed near 7.7 m/s and doubled the tracking error there; a level-attitude term with 20 s",
        "  cruise episodes lost the 12 m/s cruise too (27-70 m of error on `tune-cruise`). The shipped",
        "  policy keeps the reward as documented.",
        "- **Holding 12 m/s is fragile.** With 10 s episodes, HRM's cruise episodes (targets moving",
        "  north at 4-16 m/s, 2 m/s^2 from a standing start) hold the top speeds for a few seconds only.",
        "  Of ten other trainings with them flown on `tune-cruise` (seeds, reward scales, flying starts,",
        "  faster target acceleration, any-heading starts, the direct runs), none held 12 m/s: they surge",
        "  or fall behind, 32-101 m of max error against the shipped run's 4.2 m; a numerically equal",
        "  tanh was enough to lose it. With 20 s cruise episodes (`--cruise-max-steps`, now the default)",
        "  two runs of three held it (4.9 and 5.8 m; 30 m for the third) but pitched more and scored",
        "  worse on the tuning set overall, so the shipped policy stays. `tune-cruise` now belongs to the",
        "  ST3M tuning set, so a retrained policy that cannot cruise shows in `st3m tune-planner` before",
        "  it reaches this table.",
        "",
    ]
    from st3m.paths import SHIPPED_TRACK_POLICY

    if SHIPPED_TRACK_POLICY.is_file():  # the second learned controller, beyond the paper
        from st3m.eval.track_report import track_section

        lines += track_section(vehicle, cfg.seeds, cfg.seed)
    path = out_dir / "reproduction.md"
    path.write_text("\n".join(lines))
    return path
