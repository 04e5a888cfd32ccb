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
    """Plot one or more flight logs (x, altitude, tracking error, pitch) and print their metrics."""
    from st3m.cli.link_cmd import print_metrics
    from st3m.eval.metrics import flight_metrics
    from st3m.eval.plot import plot_fig7
    from st3m.link.log import read_log, to_flight_log

    fls = [to_flight_log(read_log(p)) for p in logs]
    png = plot_fig7(fls, out or logs[0].with_suffix(".png"))
    print_metrics(
        {f"{fl.controller} ({p.name})": flight_metrics(fl)[0] for fl, p in zip(fls, logs, strict=True)}
    )
    typer.echo(f"plot: {png}")


def register(app: typer.Typer) -> None:
    app.command("plot")(plot)
