"""``st3m firmware-config``: write (or check) the firmware's generated headers: the vehicle's
(``st3m_vehicle_config.h``) and the on-board PID's (``st3m_pid_config.h``, from ``pid_gains.toml``)."""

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
    pid_out: Annotated[
        Path | None,
        typer.Option(
            "--pid-out",
            help="PID header to write or check (default: the committed st3m_pid_config.h, "
            "unless --out is given alone: then only that header).",
        ),
    ] = None,
    check: Annotated[
        bool,
        typer.Option(
            "--check", help="Do not write; exit 1 if a header is stale for the vehicle or gains file."
        ),
    ] = False,
) -> None:
    """Generate st3m_vehicle_config.h from the vehicle file (hover throttle and tilt from its trim) and
    st3m_pid_config.h from pid_gains.toml and the vehicle file."""
    from st3m.firmware import pid_header
    from st3m.firmware.config_header import HEADER_PATH, generated_args, stale_reason, write_header
    from st3m.sim.params import load_vehicle

    v = load_vehicle(vehicle)
    path = out if out is not None else HEADER_PATH
    pid_path = pid_out if pid_out is not None else (pid_header.PID_HEADER_PATH if out is None else None)
    c = console()
    if check:
        whys = [stale_reason(v, path)] + ([pid_header.stale_reason(v, path=pid_path)] if pid_path else [])
        stale = [why for why in whys if why]
        for why in stale:
            typer.secho(
                f"stale: {why}; regenerate with `st3m firmware-config`", err=True, fg=typer.colors.RED
            )
        if stale:
            raise typer.Exit(1)
        c.print(f"{path}{f' and {pid_path}' if pid_path else ''} are up to date for {v.name}")
        return
    check_output_path(path, "vehicle header", example="st3m_vehicle_config.h")
    if pid_path is not None:
        check_output_path(pid_path, "PID header", example="st3m_pid_config.h")
    p = write_header(v, path=path)
    h, mu = generated_args(p.read_text(encoding="utf-8"))
    c.print(f"wrote {p} ({v.name}: hover throttle {h:g}, hover tilt {mu:g} rad, from the trim)")
    if pid_path is not None:
        c.print(
            f"wrote {pid_header.write_header(v, path=pid_path)} (the on-board PID: pid_gains.toml, {v.name})"
        )


def register(app: typer.Typer) -> None:
    app.command("firmware-config")(firmware_config)
