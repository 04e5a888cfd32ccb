"""``st3m eval``: fly ST3M and/or the PID baseline through a trajectory and print the metrics."""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, PolicyOpt, VehicleOpt, console, print_json
from st3m.control.heading import DEFAULT_HEADING, HEADING_FOLLOW
from st3m.errors import St3mError


def eval_(
    controller: Annotated[
        str | None,
        typer.Option(
            "--controller",
            help="st3m, pid, track, both (= st3m,pid) or a comma list such as pid,st3m,track "
            "(default: both if a policy exists; --suite: pid,st3m,track).",
        ),
    ] = None,
    policy: PolicyOpt = None,
    track_policy: Annotated[
        Path | None,
        typer.Option("--track-policy", help="ONNX track policy (default: st3m/data/track_policy.onnx)."),
    ] = None,
    suite: Annotated[
        bool,
        typer.Option(
            "--suite",
            help="Fly the held-out evaluation suite (st3m.eval.suite) and print one "
            "table per trajectory with the ratios to the PID.",
        ),
    ] = False,
    tuning_set: Annotated[
        bool,
        typer.Option(
            "--tuning-set",
            help="As --suite, but over the tuning trajectories (tune-transition, tune-steps, "
            "tune-turn, tune-cruise): for choosing among training seeds or recipes, never for judging.",
        ),
    ] = False,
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
    log: Annotated[
        Path | None,
        typer.Option(
            "--log",
            help="Folder for each flight's time series, one flight log per controller and seed "
            "(CONTROLLER-TRAJECTORY-seedN.jsonl, the format of `st3m link --log`; existing ones are "
            "refused unless --force).",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace flight logs already in --log.")] = False,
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
    if suite and tuning_set:
        raise St3mError("--suite and --tuning-set are exclusive: the suite judges, the tuning set chooses")
    if controller is None and (suite or tuning_set):
        controller = "pid,st3m,track"
    if controller is None:
        have = (policy or DEFAULT_POLICY).is_file()
        controller = "both" if have else "pid"
        if not have and not json:
            c.print(f"[yellow]no policy at {policy or DEFAULT_POLICY}: evaluating the PID only[/]")
    names = controller_names(controller)
    from st3m.control.target_damping import DEFAULT_DAMPING
    from st3m.control.target_integral import DEFAULT_INTEGRAL

    integral = None if no_integral else DEFAULT_INTEGRAL
    damping = None if no_damping else DEFAULT_DAMPING
    follow = (DEFAULT_HEADING or HEADING_FOLLOW) if heading else None
    wrap = {"integral": integral, "heading": follow, "damping": damping}
    ctrls = [make_controller(n, v, policy=track_policy if n == "track" else policy, gains=gains, **wrap)
             for n in names]  # fmt: skip
    if suite or tuning_set:
        from st3m.cli.suite_table import print_suite
        from st3m.eval.suite import SUITE, TUNING_SET, run_suite

        what = "suite" if suite else "tuning set"
        with flight_progress(f"{what}: {' + '.join(names)}, {seeds} seed(s)") as tick:
            out = run_suite(ctrls, v, seeds=seeds, randomize=randomize, seed=seed,
                            progress=lambda name, d, t: tick(d, t),
                            entries=SUITE if suite else TUNING_SET)  # fmt: skip
        if json:
            print_json({"suite" if suite else "tuning_set": out, "seeds": seeds, "randomize": randomize,
                        "seed": seed})  # fmt: skip
        else:
            print_suite(out, seeds, randomize)
        return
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
    on_flight = None
    if log is not None:  # every file checked before the first flight
        on_flight = eval_log_writer(log, [cc.name for cc in ctrls], traj.name, seeds, force,
                                    {"vehicle": v.name, "vehicle_sha256": v.sha256, "randomize": randomize,
                                     "seed": seed, "gear_height_m": v.geometry.gear_height_m})  # fmt: skip
    with flight_progress(f"{traj.name}: {' + '.join(names)}, {seeds} seed(s)") as tick:
        res, logs = evaluate(ctrls, traj, v, seeds=seeds, randomize=randomize, seed=seed, K_m=K, lead_s=lead,
                             progress=tick, on_flight=on_flight)  # fmt: skip
    if json:
        print_json({"trajectory": traj.name, "seeds": seeds, "randomize": randomize, "results": res})
    else:
        _print_table(res, traj.name, seeds, randomize)
    if log is not None and not json:
        c.print(f"flight logs written to {log}/ ({len(ctrls) * seeds} files)")
    if plot is not None:  # after the results are out, so a failing write loses nothing
        from st3m.eval.plot import plot_fig7

        plot_fig7(logs, plot)
        if not json:
            c.print(f"plot written to {plot}")


def controller_names(spec: str) -> list[str]:
    """``--controller``: a name, ``both`` (st3m, pid) or a comma list -> the names, checked."""
    from st3m.control.factory import CONTROLLER_NAMES

    names = ["st3m", "pid"] if spec == "both" else [x.strip() for x in spec.split(",") if x.strip()]
    bad = [x for x in names if x not in CONTROLLER_NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise St3mError(f"--controller {spec!r}: give distinct names among {', '.join(CONTROLLER_NAMES)} "
                        "(comma-separated, e.g. pid,st3m,track) or both")  # fmt: skip
    return names


def eval_log_name(controller: str, trajectory: str, i: int, seeds: int) -> str:
    """The file of seed ``i`` of ``controller`` in ``st3m eval --log DIR``."""
    return f"{controller}-{trajectory}-seed{i:0{len(str(seeds - 1))}d}.jsonl"


def eval_log_writer(folder: Path, controllers: list[str], trajectory: str, seeds: int, force: bool,
                    meta: dict):  # fmt: skip
    """Check every flight log ``st3m eval --log`` will write (refused when one exists, unless
    ``force``) and return the ``on_flight(log, first)`` callback that writes each chunk's flights."""
    from st3m.flight.logexport import flight_records, write_jsonl
    from st3m.flight.metrics import flight_metrics
    from st3m.paths import check_output_dir, check_output_path

    check_output_dir(folder, "flight-log folder")
    for name in controllers:
        for i in range(seeds):
            check_output_path(folder / eval_log_name(name, trajectory, i, seeds), "flight log",
                              overwrite=force)  # fmt: skip

    def on_flight(flight, first: int) -> None:
        per = flight_metrics(flight)
        for j in range(flight.pos.shape[1]):
            path = folder / eval_log_name(flight.controller, trajectory, first + j, seeds)
            write_jsonl(flight_records(flight, j, {**meta, "seed_index": first + j}, per[j]), path)

    return on_flight


@contextmanager
def flight_progress(what: str):
    """A rich progress bar on stderr (stdout stays the table or the JSON) for the seeds flown; yields
    the ``progress(done, total)`` callback :func:`st3m.eval.run.evaluate` takes. Gone when finished."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
                   transient=True)  # fmt: skip
    task = bar.add_task(what, total=None)

    def tick(done: float, total: int) -> None:
        bar.update(task, completed=done, total=total)

    with bar:
        yield tick


def _f(x: float | None, nd: int) -> str:
    """A metric for the table; "-" when it is missing or not finite (summarize gives None then)."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{nd}f}"


# Headers in short words that wrap, so 80 columns never cut one ("contro…" before)
# (pitch: its absolute value; done: seeds that finished; a number too wide folds, never loses digits).
TABLE_HEADERS = ("mean pitch deg", "max pitch deg", "max err m", "mean err m", "rate RMS rad/s",
                 "finish s", "done", "crashed")  # fmt: skip


def _print_table(res: dict, name: str, seeds: int, randomize: bool) -> None:
    from rich import box
    from rich.table import Table

    tab = Table(title=f"{name}: {seeds} seed(s), randomisation {'on' if randomize else 'off'}",
                box=box.SIMPLE_HEAD, collapse_padding=True, pad_edge=False)  # fmt: skip
    tab.add_column("controller", no_wrap=True)
    for h in TABLE_HEADERS:
        tab.add_column(h, justify="right", min_width=max(map(len, h.split())), overflow="fold")
    for cname, r in res.items():
        tf = r["time_to_finish_s"]
        tab.add_row(cname, _f(r["pitch_mean_abs_deg"], 2), _f(r["pitch_max_abs_deg"], 2),
                    _f(r["pos_err_max_m"], 3), _f(r["pos_err_mean_m"], 3), _f(r["rate_rms_rad_s"], 3),
                    "-" if tf is None else f"{tf:.2f}", f"{r['n_finished']}/{r['n_seeds']}",
                    f"{r['n_crashed']}/{r['n_seeds']}")  # fmt: skip
    console().print(tab)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_)
