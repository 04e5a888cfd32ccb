"""``st3m trim``: hover trim at a tilt angle, or level cruise trim at an airspeed."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json
from st3m.errors import St3mError
from st3m.sim.params import load_vehicle
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import cruise_trim, hover_trim, paper_closed_form


def trim(
    vehicle: VehicleOpt = None,
    mu: Annotated[float | None, typer.Option("--mu", help="Hover at this mean rear tilt, deg.")] = None,
    airspeed: Annotated[
        float | None, typer.Option("--airspeed", help="Level cruise at this airspeed, m/s.")
    ] = None,
    paper: Annotated[bool, typer.Option("--paper", help="Use the paper's idealised model.")] = False,
    json: JsonOpt = False,
) -> None:
    """Solve for an equilibrium of the simulator's own physics and print it."""
    if mu is not None and airspeed is not None:
        raise St3mError("give either --mu (hover) or --airspeed (cruise), not both")
    v = load_vehicle(vehicle)
    opts = SimOptions.paper() if paper else SimOptions()
    if airspeed is not None:
        t = cruise_trim(v, airspeed, opts)
    else:
        t = hover_trim(v, opts, None if mu is None else math.radians(mu))
    d = t.to_dict()
    if paper and mu is None and airspeed is None:
        d["paper_closed_form"] = paper_closed_form(v)
    if json:
        print_json(d)
        return
    from rich.table import Table

    tab = Table(title=f"{t.kind} trim of {v.name}" + (" (paper model)" if paper else ""))
    tab.add_column("quantity")
    tab.add_column("value", justify="right")
    tab.add_row("airspeed (m/s)", f"{t.airspeed_m_s:.2f}")
    tab.add_row("roll (deg)", f"{math.degrees(t.roll):.4f}")
    tab.add_row("pitch (deg)", f"{math.degrees(t.pitch):.4f}")
    for i, w in enumerate(t.omega, 1):
        tab.add_row(f"Omega_{i} (rad/s)", f"{w:.2f}  (throttle {t.throttle[i - 1]:.4f})")
    for i, m in enumerate(t.mu, 1):
        tab.add_row(f"mu_{i} (deg)", f"{math.degrees(m):.4f}")
    tab.add_row("residual", f"{t.residual:.1e}")
    console().print(tab)


def register(app: typer.Typer) -> None:
    app.command("trim")(trim)
