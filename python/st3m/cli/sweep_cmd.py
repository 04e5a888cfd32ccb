"""``st3m sweep``: seeds and TrainConfig fields on Ray Tune, each trial scored on the tuning set
(st3m.train.sweep)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, console, print_json
from st3m.paths import check_output_dir


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return "-" if v is None else str(v)


def sweep_command(
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="field=value: a TrainConfig field the same in every trial (repeat it)."),
    ] = None,
    grids: Annotated[
        list[str] | None,
        typer.Option("--grid", help="field=a,b,c: every value, in every combination (repeat it)."),
    ] = None,
    choices: Annotated[
        list[str] | None, typer.Option("--choice", help="field=a,b,c: one value drawn per trial.")
    ] = None,
    uniforms: Annotated[
        list[str] | None, typer.Option("--uniform", help="field=lo:hi: drawn uniformly per trial.")
    ] = None,
    loguniforms: Annotated[
        list[str] | None, typer.Option("--loguniform", help="field=lo:hi: drawn log-uniformly per trial.")
    ] = None,
    seeds: Annotated[
        int, typer.Option("--seeds", help="N > 0: a grid over seed = 0 .. N-1 (e.g. --seeds 8).")
    ] = 0,
    samples: Annotated[
        int, typer.Option("--samples", help="Draws of the random part; each is run at every grid point.")
    ] = 1,
    search: Annotated[
        str,
        typer.Option("--search", help="random (Tune's variant generator) or optuna (TPE; --choice etc.)."),
    ] = "random",
    out: Annotated[Path, typer.Option("--out", help="Folder of sweeps; this one goes in OUT/NAME.")] = Path(
        "runs/sweeps"
    ),
    name: Annotated[str, typer.Option("--name", help="The sweep's name (its folder in --out).")] = "sweep",
    address: Annotated[
        str | None,
        typer.Option(
            "--address",
            help="A running Ray cluster (auto or host:port; --out must be storage every node can write). "
            "Default: Ray on this machine's cores, started and stopped with the sweep.",
        ),
    ] = None,
    max_concurrent: Annotated[
        int, typer.Option("--max-concurrent", help="Trials at once (0: as many as the CPUs allow).")
    ] = 0,
    cpus_per_trial: Annotated[float, typer.Option("--cpus-per-trial", help="CPUs reserved per trial.")] = 1.0,
    score_seeds: Annotated[
        int,
        typer.Option("--score-seeds", help="Randomised vehicles per tuning flight (tune-planner's --seeds)."),
    ] = 5,
    score_seed: Annotated[int, typer.Option("--score-seed", help="Base seed of that randomisation.")] = 100,
    report_every: Annotated[
        int, typer.Option("--report-every", help="Steps between a trial's reports while it trains.")
    ] = 100_000,
    score_every: Annotated[
        int, typer.Option("--score-every", help="Steps between tuning scores while training (0: at the end).")
    ] = 0,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="Finish the interrupted sweep OUT/NAME with its own settings (Tune restore)."
        ),
    ] = False,
    json: JsonOpt = False,
) -> None:
    """Train one policy per trial on Ray Tune; score each on the tuning trajectories like tune-planner."""
    from st3m.errors import St3mError
    from st3m.train.sweep import SweepSettings, check_sweep, run_sweep
    from st3m.train.sweep_space import make_space

    given = [sets, grids, choices, uniforms, loguniforms]
    space = settings = None
    if resume:
        if any(given) or seeds:
            raise St3mError("--resume finishes the sweep with its own space; drop --set/--grid/--choice/...")
    else:
        if not (any(given) or seeds):
            raise St3mError("nothing to sweep: give --seeds N, --grid, --choice, --uniform or --loguniform")
        space = make_space(sets or [], grids or [], choices or [], uniforms or [], loguniforms or [], seeds)
        if not space.varied() and samples < 2:
            raise St3mError("every field is fixed (--set only): add --seeds N, --grid or --samples N")
        settings = SweepSettings(samples=samples, search=search, max_concurrent=max_concurrent,
                                 cpus_per_trial=cpus_per_trial, score_seeds=score_seeds,
                                 score_seed=score_seed, report_every=report_every,
                                 score_every=score_every)  # fmt: skip
    if not name or Path(name).name != name:
        raise St3mError(f"--name must be a plain folder name, got {name!r}")
    check_output_dir(out, "sweep folder")
    c = console()

    def show(row: dict) -> None:
        if json:
            return
        skip = ("trial_id", "timesteps", "k", "mean_return", "score", "crashed")
        varied = " ".join(f"{k}={_fmt(v)}" for k, v in row.items() if k not in skip)
        line = (f"{row['trial_id']} {varied}: {_fmt(row['timesteps'])} steps, k {_fmt(row['k'])}, "
                f"return {_fmt(row['mean_return'])}")  # fmt: skip
        if row.get("score") is not None and not math.isnan(row["score"]):
            line += f", tuning score {row['score']:.3f}"
            if row.get("crashed"):
                line += f" ({row['crashed']} crashed)"
        c.print(line)

    if not resume:
        check_sweep(out, name, space, settings)
        if not json:
            c.print("PID reference flights on the tuning trajectories, then the trials ...")
    rep = run_sweep(out, name, space, settings, address=address, resume=resume, progress=show)
    if json:
        print_json(rep)
    else:
        _table(c, rep)
    if any(r["status"] != "finished" for r in rep["trials"]):
        raise typer.Exit(1)


def _table(c, rep: dict) -> None:
    from rich.table import Table

    best = rep["best"]
    t = Table(title=f"sweep {rep['experiment']} (tuning score: lower is better)")
    # k and steps/s are in results.csv; the table keeps to what chooses a trial (80 columns for a few
    # varied fields). Cells are never cut: a narrow terminal wraps the headers instead.
    heads = {"timesteps": "steps", "train_wall_s": "wall s", "crashed": "crash"}
    cols = [*rep["varied"], "score", "crashed", "timesteps", "train_wall_s", "status"]
    rows = []
    for r in rep["trials"]:
        mark = "*" if best is not None and r["trial_id"] == best["trial_id"] else ""
        rows.append([r["trial_id"] + mark, *[_fmt(r.get(col)) for col in cols]])
    for i, col in enumerate(["trial", *cols]):
        width = max([len(row[i]) for row in rows], default=1)
        t.add_column(heads.get(col, col), justify="left" if i == 0 else "right", min_width=width)
    for row in rows:
        t.add_row(*row)
    c.print(t)
    exp = Path(rep["experiment"])
    c.print(
        f"results: {exp / 'results.csv'}, {exp / 'results.json'}; "
        f"TensorBoard: tensorboard --logdir {exp / 'runs'}"
    )
    left = [r["trial_id"] for r in rep["trials"] if r["status"] != "finished"]
    if left:
        c.print(f"{len(left)} trial(s) not finished; finish them: st3m sweep --resume --out {exp.parent} "
                f"--name {exp.name}")  # fmt: skip
    if best is None:
        c.print("no trial finished (results.json holds the errors)")
        return
    crash = "" if best["crashed"] == 0 else f", {best['crashed']} crashed: no trial flew the tuning set whole"
    c.print(f"best (*): {best['trial_id']}, tuning score {best['score']:.3f}{crash}; "
            f"export it: st3m export --onnx --c --model {best['run']}")  # fmt: skip


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep_command)
