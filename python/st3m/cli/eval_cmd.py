"""``st3m eval``: fly ST3M and/or the PID baseline through a trajectory and print the metrics."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, PolicyOpt, VehicleOpt, console, print_json
from st3m.control.heading import DEFAULT_HEADING, HEADING_FOLLOW


def eval_(
    controller: Annotated[
        str | None, typer.Option("--controller", help="st3m, pid or both (default: both if a policy exists).")
    ] = None,
    policy: PolicyOpt = None,
    trajectory: Annotated[
        str, typer.Option("--trajectory", help="transition, steps, climb-turn or a CSV file t,x,y,z.")
    ] = "transition",
    seeds: Annotated[int, typer.Option("--seeds", help="Vehicles (seeds) flown at once.")] = 5,
    randomize: Annotated[bool, typer.Option("--randomize", help="Domain randomisation on.")] = False,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the randomisation.")] = 0,
    K: Annotated[float | None, typer.Option("--K", help="BalancePath K, metres (default 10).")] = None,
    lead: Annotated[
        float | None, typer.Option("--lead", help="BalancePath lead, s (default: per controller).")
    ] = None,
    gains: Annotated[
        Path | None, typer.Option("--gains", help="PID gains TOML (default: committed).")
    ] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Write the Fig. 7 plot to this PNG.")] = None,
    acceptance: Annotated[
        bool, typer.Option("--acceptance", help="Run the 100-episode hover acceptance instead.")
    ] = False,
    no_integral: Annotated[
        bool,
        typer.Option("--no-integral", help="Fly the ST3M policy without the target integrator."),
    ] = False,
    no_damping: Annotated[
        bool,
        typer.Option("--no-damping", help="Fly the ST3M policy without the velocity damping on the target."),
    ] = False,
    heading: Annotated[
        bool,
        typer.Option(
            "--heading/--no-heading",
            help="Turn the ST3M policy's frame towards the targets' motion (heading follow).",
        ),
    ] = DEFAULT_HEADING is not None,
    vehicle: VehicleOpt = None,
    json: JsonOpt = False,
) -> None:
    """Evaluate controllers on a trajectory: pitch, position error, rate RMS, time to finish, crashes."""
    from st3m.control.factory import DEFAULT_POLICY, make_controller
    from st3m.eval.run import evaluate
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    if plot is not None:  # before any flight: a bad path must not cost the results
        from st3m.eval.plot import check_figure_path

        check_figure_path(plot)
    v = load_vehicle(vehicle)
    c = console()
    if controller is None:
        have = (policy or DEFAULT_POLICY).is_file()
        controller = "both" if have else "pid"
        if not have and not json:
            c.print(f"[yellow]no policy at {policy or DEFAULT_POLICY}: evaluating the PID only[/]")
    names = ["st3m", "pid"] if controller == "both" else [controller]
    from st3m.control.target_damping import DEFAULT_DAMPING
    from st3m.control.target_integral import DEFAULT_INTEGRAL

    integral = None if no_integral else DEFAULT_INTEGRAL
    damping = None if no_damping else DEFAULT_DAMPING
    follow = (DEFAULT_HEADING or HEADING_FOLLOW) if heading else None
    wrap = {"integral": integral, "heading": follow, "damping": damping}
    ctrls = [make_controller(n, v, policy=policy, gains=gains, **wrap) for n in names]
    if acceptance:
        from st3m.eval.acceptance import hover_acceptance

        res = {cc.name: hover_acceptance(cc, v, seed=seed) for cc in ctrls}
        if json:
            print_json(res)
            return
        for name, r in res.items():
            verdict = "[green]PASS[/]" if r["passed"] else "[red]FAIL[/]"
            c.print(f"{name}: {r['successes']}/{r['episodes']} episodes held within "
                    f"{r['criteria']['radius_m']} m for {r['criteria']['hold_s']} s, "
                    f"{r['crashed']} crashed: {verdict}")  # fmt: skip
        return
    traj = load_trajectory(trajectory)
    res, logs = evaluate(ctrls, traj, v, seeds=seeds, randomize=randomize, seed=seed, K_m=K, lead_s=lead)
    if json:
        print_json({"trajectory": traj.name, "seeds": seeds, "randomize": randomize, "results": res})
    else:
        _print_table(res, traj.name, seeds, randomize)
    if plot is not None:  # after the results are out, so a failing write loses nothing
        from st3m.eval.plot import plot_fig7

        plot_fig7(logs, plot)
        if not json:
            c.print(f"plot written to {plot}")


def _f(x: float | None, nd: int) -> str:
    """A metric for the table; "-" when it is missing or not finite (summarize gives None then)."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{nd}f}"


def _print_table(res: dict, name: str, seeds: int, randomize: bool) -> None:
    from rich.table import Table

    tab = Table(title=f"{name}: {seeds} seed(s), randomisation {'on' if randomize else 'off'}")
    tab.add_column("controller")
    for h in ("mean |pitch| (deg)", "max |pitch| (deg)", "max err (m)", "mean err (m)", "rate RMS (rad/s)",
              "finish (s)", "crashed"):  # fmt: skip
        tab.add_column(h, justify="right")
    for cname, r in res.items():
        tf = r["time_to_finish_s"]
        tab.add_row(cname, _f(r["pitch_mean_abs_deg"], 2), _f(r["pitch_max_abs_deg"], 2),
                    _f(r["pos_err_max_m"], 3), _f(r["pos_err_mean_m"], 3), _f(r["rate_rms_rad_s"], 3),
                    "-" if tf is None else f"{tf:.2f} ({r['n_finished']}/{r['n_seeds']})",
                    f"{r['n_crashed']}/{r['n_seeds']}")  # fmt: skip
    console().print(tab)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_)
