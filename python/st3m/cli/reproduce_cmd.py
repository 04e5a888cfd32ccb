"""``st3m reproduce``: regenerate docs/reproduction.md (Table II, Fig. 6, Fig. 8) from measurements."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import VehicleOpt, console
from st3m.errors import St3mError

# The training runs Fig. 6 plots are not shipped (hundreds of MB of checkpoints); these make them
# (the shipped policy's recipe, export/README.md; about 6 min each on 2 cores).
TRAIN_RECIPE = ("st3m train --timesteps 8000000 --reward-scale 1 --tanh-kernel torch "
                "--cruise-max-steps 1000 --out runs/st3m")  # fmt: skip
TRAIN_RECIPE_DIRECT = TRAIN_RECIPE.replace("--out runs/st3m", "--direct --out runs/direct")


def reproduce(
    policy: Annotated[
        Path | None,
        typer.Option(
            "--policy",
            help="ONNX policy to evaluate (default: the one shipped with st3m).",
            show_default=False,
        ),
    ] = None,
    progressive: Annotated[
        Path, typer.Option("--progressive", help="Run folder of the progressive training (Fig. 6).")
    ] = Path("runs/st3m"),
    direct: Annotated[
        Path | None, typer.Option("--direct", help="Run folder of the direct k = K training (Fig. 6).")
    ] = Path("runs/direct"),
    seeds: Annotated[int, typer.Option("--seeds")] = 5,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Folder for reproduction.md and figures/.")] = Path(
        "docs"
    ),
    vehicle: VehicleOpt = None,
) -> None:
    """Measure Table II, Fig. 6 and Fig. 8 and write them to docs/reproduction.md.

    Needs the training runs Fig. 6 plots, which are not shipped: runs/st3m (from `st3m train
    --timesteps 8000000 --reward-scale 1 --tanh-kernel torch --cruise-max-steps 1000 --out
    runs/st3m`) and, optionally, runs/direct (the same with --direct --out runs/direct), in the
    current folder or given with --progressive / --direct.
    """
    from st3m.eval.reproduce import ReproConfig, write_report
    from st3m.paths import SHIPPED_POLICY
    from st3m.sim.params import load_vehicle

    if not (progressive / "progress.csv").is_file():  # before minutes of flights
        raise St3mError(
            f"st3m reproduce needs the training run Fig. 6 plots, which is not shipped: "
            f"{progressive / 'progress.csv'} not found; make it with `{TRAIN_RECIPE}` "
            f"(and `{TRAIN_RECIPE_DIRECT}` for the direct curve), or give its folder with --progressive"
        )
    given = policy
    if policy is None:
        policy = SHIPPED_POLICY
    if direct is not None and not (direct / "progress.csv").is_file():
        console().print(f"[yellow]{direct}/progress.csv not found: Fig. 6 shows the progressive run only[/]")
        direct = None
    cfg = ReproConfig(policy=policy, progressive_run=progressive, direct_run=direct, seeds=seeds, seed=seed)
    cmd = (
        "st3m reproduce"
        + (f" --policy {given}" if given else "")
        + f" --progressive {progressive}"
        + (f" --direct {direct}" if direct else "")
    )
    path = write_report(load_vehicle(vehicle), cfg, out, cmd)
    console().print(f"wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("reproduce")(reproduce)
