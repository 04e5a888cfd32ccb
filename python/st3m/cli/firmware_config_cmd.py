"""``st3m firmware-config``: write (or check) the firmware's generated vehicle header."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import VehicleOpt, console
from st3m.paths import check_output_path


def firmware_config(
    vehicle: VehicleOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Header to write or check (default: the committed st3m_vehicle_config.h)."
        ),
    ] = None,
    check: Annotated[
        bool,
        typer.Option("--check", help="Do not write; exit 1 if the header is stale for the vehicle file."),
    ] = False,
) -> None:
    """Generate st3m_vehicle_config.h from the vehicle file, hover throttle and tilt from its trim."""
    from st3m.firmware.config_header import HEADER_PATH, generated_args, stale_reason, write_header
    from st3m.sim.params import load_vehicle

    v = load_vehicle(vehicle)
    path = out if out is not None else HEADER_PATH
    c = console()
    if check:
        why = stale_reason(v, path)
        if why is not None:
            typer.secho(
                f"stale: {why}; regenerate with `st3m firmware-config`", err=True, fg=typer.colors.RED
            )
            raise typer.Exit(1)
        c.print(f"{path} is up to date for {v.name}")
        return
    check_output_path(path, "vehicle header", example="st3m_vehicle_config.h")
    p = write_header(v, path=path)
    h, mu = generated_args(p.read_text(encoding="utf-8"))
    c.print(f"wrote {p} ({v.name}: hover throttle {h:g}, hover tilt {mu:g} rad, from the trim)")


def register(app: typer.Typer) -> None:
    app.command("firmware-config")(firmware_config)
