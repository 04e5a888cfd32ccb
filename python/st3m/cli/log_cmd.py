"""``st3m log export LOG... --csv/--mcap``: flight logs for pandas and Foxglove (see docs/flight-log.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.errors import St3mError

__all__ = ["register"]

log_app = typer.Typer(help="Flight logs: export them for other tools.", no_args_is_help=True)


@log_app.command("export")
def export(
    logs: Annotated[
        list[Path],
        typer.Argument(help="Flight logs (JSONL) written by `st3m link --log` or `st3m eval --log`."),
    ],
    csv: Annotated[bool, typer.Option("--csv", help="Write LOG.csv: one row per control tick.")] = False,
    mcap: Annotated[
        bool, typer.Option("--mcap", help="Write LOG.mcap: Foxglove's schemas for the 3D panel and plots.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Folder for the exports (default: beside each log).")
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replace exports that exist (refused without it).")
    ] = False,
) -> None:
    """Export flight logs as CSV (pandas) and/or MCAP (Foxglove).

    Damaged records are skipped and counted, as `st3m plot` does; existing outputs are refused
    unless --force.
    """
    from st3m.flight.logexport import write_csv, write_mcap
    from st3m.link.log import LogDamage, read_log
    from st3m.paths import check_output_dir, check_output_path

    if not (csv or mcap):
        raise St3mError("nothing to do: give --csv and/or --mcap")
    if out is not None:
        check_output_dir(out, "export folder")
    plan = []
    for p in logs:  # every output checked before any is written
        if not p.is_file():
            raise St3mError(f"flight log {p} not found (write one with `st3m link --log FILE`)")
        base = (out / p.name) if out is not None else p
        targets = ([base.with_suffix(".csv")] if csv else []) + ([base.with_suffix(".mcap")] if mcap else [])
        for t in targets:
            check_output_path(t, "export", example=t.name, overwrite=force)
        plan.append((p, targets))
    for p, targets in plan:
        damage = LogDamage()
        records = read_log(p, damage)
        if damage.count:
            typer.echo(f"warning: {p}: {damage}", err=True)
        for t in targets:
            if t.suffix == ".csv":
                n = write_csv(records, t)
                typer.echo(f"wrote {t} ({n} ticks)")
            else:
                counts = write_mcap(records, t)
                typer.echo(f"wrote {t} ({sum(counts.values())} messages on {len(counts)} channels)")


def register(app: typer.Typer) -> None:
    app.add_typer(log_app, name="log")
