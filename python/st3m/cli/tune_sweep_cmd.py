"""``st3m tune-sweep heading|damping|integral``: re-run one of the ST3M controller's wrapper sweeps."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, PolicyOpt, VehicleOpt, console, print_json


def tune_sweep(
    name: Annotated[str, typer.Argument(help="The sweep: heading, damping or integral.")],
    policy: PolicyOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the results as a tuning record (TOML with provenance) here."),
    ] = None,
    vehicle: VehicleOpt = None,
    json: JsonOpt = False,
) -> None:
    """Fly one wrapper's grid on the tuning trajectories (minutes per setting); print or record it."""
    from st3m.errors import St3mError
    from st3m.eval.tuning.planner import tuning_cells
    from st3m.eval.tuning.record import command_line, provenance, record_toml, write_record
    from st3m.eval.tuning.sweeps import ACCEPTANCE_SEED, SWEEPS, run_sweep, sweep_record
    from st3m.paths import check_output_path
    from st3m.sim.params import load_vehicle

    if name not in SWEEPS:
        raise St3mError(f"unknown sweep {name!r}; use one of {', '.join(SWEEPS)}")
    if out is not None:
        check_output_path(out, "tuning record", f"{name}.toml")  # before the flights
    sweep = SWEEPS[name]
    v = load_vehicle(vehicle)
    c = console()

    def show(row: dict) -> None:
        if not json:
            held = [f"held {row['held']}/100"] if "held" in row else []
            cells = tuning_cells(
                {
                    "score": row["score"],
                    "per_trajectory": {
                        k: dict(
                            zip(
                                ("pitch_mean_abs_deg", "pos_err_max_m", "pos_err_mean_m"), row[k], strict=True
                            )
                        )
                        for k in row
                        if isinstance(row[k], list)
                    },
                }
            )
            c.print(" | ".join([row["config"], *held, *cells]))

    rows = run_sweep(sweep, v, policy, progress=show)
    result = sweep_record(sweep, rows)
    if out is not None:
        settings = {"policy": str(policy or "export/policy.onnx"), "seeds": 5, "seed": 100}
        if sweep.acceptance:
            settings["acceptance_seed"] = ACCEPTANCE_SEED
        prov = provenance(command_line(f"st3m tune-sweep {name}"), v, **settings)
        title = f"{name} sweep of the ST3M controller (st3m tune-sweep)"
        write_record(out, record_toml(title, prov, result, rows))
    if json:
        print_json({"result": result, "rows": rows})
        return
    c.print(f"best: {result['best']} (score {result['best_score']:.3f})")


def register(app: typer.Typer) -> None:
    app.command("tune-sweep")(tune_sweep)
