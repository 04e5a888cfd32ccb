"""``st3m train``: Stage I, PPO with the progressive curriculum (see st3m.train.run)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import VehicleOpt, console
from st3m.sim.params import DEFAULT_VEHICLE


def train_command(
    vehicle: VehicleOpt = None,
    k_max: Annotated[int, typer.Option("--k-max", help="K: final target random-walk range, m.")] = 10,
    direct: Annotated[
        bool, typer.Option("--direct", help="Train at k = K from the start (no curriculum).")
    ] = False,
    timesteps: Annotated[int, typer.Option("--timesteps", help="Environment steps in total.")] = 12_000_000,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Run folder.")] = Path("runs/st3m"),
    n_envs: Annotated[int, typer.Option("--n-envs", help="Vehicles simulated in parallel.")] = 128,
    no_randomize: Annotated[
        bool, typer.Option("--no-randomize", help="Turn domain randomisation off.")
    ] = False,
    resume: Annotated[
        Path | None,
        typer.Option(
            "--resume",
            help="Checkpoint zip to continue from; the run's reward scale, tanh kernel and cruise length "
            "carry over unless given.",
        ),
    ] = None,
    reward_scale: Annotated[
        float | None,
        typer.Option(
            "--reward-scale", help="Scale of the reward PPO learns from (default 0.1, see TrainConfig)."
        ),
    ] = None,
    tanh_kernel: Annotated[
        str | None,
        typer.Option(
            "--tanh-kernel", help="How the hidden tanh is computed: sigmoid (default, fast) or torch."
        ),
    ] = None,
    cruise_max_steps: Annotated[
        int | None,
        typer.Option(
            "--cruise-max-steps", help="Steps of a cruise episode at k = K (default 2000, 10 ms each)."
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Train the hover policy with HRM and the progressive curriculum k = 0 -> K."""
    from st3m.train.run import quick_config, resume_settings, train

    given = {"reward_scale": reward_scale, "tanh_kernel": tanh_kernel, "cruise_max_steps": cruise_max_steps}
    # a resumed run keeps its own settings unless told otherwise; a new run takes TrainConfig's
    saved = resume_settings(resume) if resume is not None and None in given.values() else {}
    kept = {k: v for k, v in saved.items() if given[k] is None}
    if kept:
        console().print("resuming with the run's " + ", ".join(f"{k}={v}" for k, v in kept.items()))
    cfg = quick_config(
        vehicle=str(vehicle or DEFAULT_VEHICLE),
        k_max=k_max,
        direct=direct,
        timesteps=timesteps,
        seed=seed,
        n_envs=n_envs,
        randomize=not no_randomize,
        **kept,
        **{k: v for k, v in given.items() if v is not None},
    )
    final = train(cfg, out, resume=resume, show_progress=not quiet)
    console().print(f"saved {final}  (export it: st3m export --onnx --c --model {out})")


def register(app: typer.Typer) -> None:
    app.command("train")(train_command)
