"""``st3m tune-pid``: reproducible automated gain search for the dual-loop PID baseline."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json


def tune_pid(
    budget: Annotated[
        int, typer.Option("--budget", help="Gain sets to evaluate (population x generations).")
    ] = 384,
    seed: Annotated[
        int, typer.Option("--seed", help="Seed of the search and of the randomised flights.")
    ] = 0,
    population: Annotated[int, typer.Option("--population", help="Gain sets flown at once.")] = 32,
    final_draws: Annotated[
        int, typer.Option("--final-draws", help="Further random draws each generation's winner flies.")
    ] = 8,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Gains file to write (default: the committed pid_gains.toml)."),
    ] = None,
    no_randomize: Annotated[
        bool, typer.Option("--no-randomize", help="Tune without domain randomisation.")
    ] = False,
    max_latency_ms: Annotated[
        int,
        typer.Option(
            "--max-latency-ms", help="Command delays drawn 0..this, ms (10 ms steps): the round trip."
        ),
    ] = 30,
    vehicle: VehicleOpt = None,
    json: JsonOpt = False,
) -> None:
    """Search PID gains on the tuning trajectories (not the evaluation ones); write them with provenance."""
    from st3m.control.pid import DEFAULT_GAINS_FILE, check_gains_path, gains_toml, save_gains
    from st3m.errors import St3mError
    from st3m.eval.tuning.pid import tune_pid as run
    from st3m.eval.tuning.record import command_line, provenance
    from st3m.sim.params import load_vehicle

    if budget < population or population < 4 or final_draws < 1:
        raise St3mError("need --population >= 4, --budget >= --population and --final-draws >= 1")
    dest = check_gains_path(out or DEFAULT_GAINS_FILE)  # before the search: a bad --out must not cost it
    v = load_vehicle(vehicle)
    c = console()

    def progress(g: int, n: int, best: float, med: float) -> None:
        if not json:
            c.print(f"generation {g}/{n}: best cost {best:.3f}, median {med:.3f}")

    gains, rep = run(v, budget=budget, seed=seed, population=population, randomize=not no_randomize,
                     progress=progress, final_draws=final_draws, max_latency_ms=max_latency_ms)  # fmt: skip
    prov = provenance(
        command_line("st3m tune-pid"),
        v,
        cost=rep["cost"],
        budget=rep["budget"],
        seed=seed,
        population=population,
        final_draws=rep["final_draws"],
        randomize=rep["randomize"],
        max_latency_ms=max_latency_ms,
        tuning_trajectories=rep["tuning_trajectories"],
        wall_time_s=round(rep["wall_time_s"], 1),
    )
    # the round trips it was tuned for; what it holds is measured by `st3m bench link --sweep-latency`
    latency = {"trained_round_trip_ms": [0, max_latency_ms] if not no_randomize else [0, 0]}
    try:
        save_gains(dest, gains, prov, latency)
    except St3mError as exc:
        # the search is done: never lose it. The gains go to stdout, ready to save as a file.
        sys.stdout.write(gains_toml(gains, prov, latency))
        sys.stdout.flush()
        raise St3mError(f"{exc}; the tuned gains file is printed on stdout instead") from None
    if json:
        print_json({"gains": gains.to_dict(), "report": rep, "out": str(dest)})
        return
    c.print(f"wrote {dest} (cost {rep['cost']:.3f}, {rep['budget']} gain sets, {rep['wall_time_s']:.0f} s)")


def register(app: typer.Typer) -> None:
    app.command("tune-pid")(tune_pid)
