"""``st3m vehicle show``: print the resolved parameters of a vehicle file."""

from __future__ import annotations

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json
from st3m.sim.params import load_vehicle

vehicle_app = typer.Typer(help="Inspect vehicle files.", no_args_is_help=True)


@vehicle_app.command("show")
def show(vehicle: VehicleOpt = None, json: JsonOpt = False) -> None:
    """Print every parameter of the vehicle, derived values included."""
    v = load_vehicle(vehicle)
    d = v.to_dict()
    if json:
        print_json(d)
        return
    from rich.table import Table

    t = Table(title=f"{v.name}  ({v.source})")
    t.add_column("section")
    t.add_column("key")
    t.add_column("value", justify="right")
    for sec, vals in d.items():
        if sec in ("vehicle", "source"):
            continue
        for key, val in vals.items():
            t.add_row(sec, key, f"{val:.6g}" if isinstance(val, float) else str(val))
    console().print(t)


def register(app: typer.Typer) -> None:
    app.add_typer(vehicle_app, name="vehicle")
