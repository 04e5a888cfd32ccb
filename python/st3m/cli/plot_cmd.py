"""``st3m plot LOG...``: draw ``st3m link`` flight logs like the evaluation's Fig. 7."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["register"]


def plot(
    logs: Annotated[list[Path], typer.Argument(help="Flight logs written by `st3m link --log`.")],
    out: Annotated[Path | None, typer.Option("--out", help="PNG to write (default: LOG with .png).")] = None,
) -> None:
    """Plot one or more flight logs (x, altitude, tracking error, pitch) and print their metrics.

    Damaged records (a bad byte, a corrupt line, a tick missing a field) are
    skipped and counted; a log with nothing usable is refused.
    """
    from st3m.cli.link_cmd import print_metrics
    from st3m.eval.plot import check_figure_path, plot_fig7
    from st3m.flight.metrics import flight_metrics
    from st3m.link.log import LogDamage, read_log, to_flight_log

    png = check_figure_path(out or logs[0].with_suffix(".png"))  # before reading: a bad --out costs nothing
    fls = []
    for p in logs:
        damage = LogDamage()
        fls.append(to_flight_log(read_log(p, damage), damage=damage))
        if damage.count:
            typer.echo(f"warning: {p}: {damage}", err=True)
    print_metrics(
        {f"{fl.controller} ({p.name})": flight_metrics(fl)[0] for fl, p in zip(fls, logs, strict=True)}
    )
    plot_fig7(fls, png)  # after the metrics are out, so a failing write loses nothing
    typer.echo(f"plot: {png}")


def register(app: typer.Typer) -> None:
    app.command("plot")(plot)
