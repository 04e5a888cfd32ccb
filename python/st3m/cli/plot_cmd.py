"""``st3m plot LOG...``: the whole flight of one or several flight logs on one figure."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["register"]


def plot(
    logs: Annotated[list[Path], typer.Argument(help="Flight logs written by `st3m link --log`.")],
    out: Annotated[Path | None, typer.Option("--out", help="PNG to write (default: LOG with .png).")] = None,
) -> None:
    """Plot one or more flight logs, overlaid, and print their metrics.

    Top view (north-east), altitude, tracking error, speed, roll, pitch, yaw, link quality, throttle
    and tilt commands; logs of `st3m link --log` and of `st3m eval --log` alike.

    Damaged records (a bad byte, a corrupt line, a tick missing a field) are
    skipped and counted; a log with nothing usable is refused.
    """
    from st3m.cli.link_cmd import print_metrics
    from st3m.eval.plot import check_figure_path
    from st3m.flight.metrics import flight_metrics
    from st3m.flight.plot import plot_flights
    from st3m.link.log import LogDamage, read_log, to_flight_log

    png = check_figure_path(out or logs[0].with_suffix(".png"))  # before reading: a bad --out costs nothing
    fls, recs = [], []
    for p in logs:
        damage = LogDamage()
        recs.append(read_log(p, damage))
        fls.append(to_flight_log(recs[-1], damage=damage))
        if damage.count:
            typer.echo(f"warning: {p}: {damage}", err=True)
    print_metrics(
        {f"{fl.controller} ({p.name})": flight_metrics(fl)[0] for fl, p in zip(fls, logs, strict=True)}
    )
    labels = [f"{fl.controller} ({p.name})" for fl, p in zip(fls, logs, strict=True)]
    plot_flights(list(zip(labels, recs, strict=True)), png)  # after the metrics: a failed write loses none
    typer.echo(f"plot: {png}")


def register(app: typer.Typer) -> None:
    app.command("plot")(plot)
