"""``st3m tune-planner``: choose ST3M's BalancePath K and lead on the tuning trajectories."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, PolicyOpt, VehicleOpt, console, print_json


def _floats(text: str, what: str) -> list[float]:
    from st3m.errors import St3mError

    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise St3mError(f"{what} must be comma-separated numbers, e.g. 8,10,12; got {text!r}") from None
    if not vals or any(not v >= 0 for v in vals):
        raise St3mError(f"{what} needs at least one number >= 0; got {text!r}")
    return vals


def tune_planner(
    policy: PolicyOpt = None,
    K: Annotated[
        str,
        typer.Option("--K", help="K values to try, m, comma-separated (default: the policy's training K)."),
    ] = "10",
    lead: Annotated[
        str, typer.Option("--lead", help="Lead values to try, s, comma-separated.")
    ] = "0.3,0.45,0.6,0.8,1",
    seeds: Annotated[int, typer.Option("--seeds", help="Randomised vehicles per flight.")] = 5,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the randomisation.")] = 100,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the results as a tuning record (TOML with provenance) here."),
    ] = None,
    vehicle: VehicleOpt = None,
    json: JsonOpt = False,
) -> None:
    """Score (K, lead) pairs by the ST3M / PID ratios of Table II's measures on the tuning trajectories."""
    from st3m.control.factory import DEFAULT_POLICY
    from st3m.errors import St3mError
    from st3m.eval.tuning.planner import planner_record
    from st3m.eval.tuning.planner import tune_planner as run
    from st3m.eval.tuning.record import write_record
    from st3m.paths import check_output_path
    from st3m.sim.params import load_vehicle

    if seeds < 1:
        raise St3mError("--seeds must be >= 1")
    Ks, leads = _floats(K, "--K"), _floats(lead, "--lead")
    if any(k <= 0 for k in Ks):
        raise St3mError(f"--K values must be > 0 m; got {K!r}")
    pol = policy or DEFAULT_POLICY
    if not Path(pol).is_file():
        raise St3mError(f"no ST3M policy at {pol}: pass --policy FILE or export one (st3m export)")
    if out is not None:
        check_output_path(out, "tuning record", "planner.toml")  # before the flights
    v = load_vehicle(vehicle)
    c = console()

    def show(row: dict) -> None:
        if not json:
            flag = "" if row["crashed"] == 0 else f"  ({row['crashed']} crashed)"
            c.print(f"K {row['K_m']:5.1f} m  lead {row['lead_s']:4.2f} s  score {row['score']:.3f}{flag}")

    rep = run(v, pol, Ks, leads, seeds=seeds, seed=seed, progress=show)
    if out is not None:
        write_record(out, planner_record(rep, v, pol))
    if json:
        print_json(rep)
        return
    b = rep["best"]
    c.print(f"best: K = {b['K_m']:g} m, lead = {b['lead_s']:g} s "
            f"(geometric mean ST3M / PID {b['score']:.3f})")  # fmt: skip


def register(app: typer.Typer) -> None:
    app.command("tune-planner")(tune_planner)
