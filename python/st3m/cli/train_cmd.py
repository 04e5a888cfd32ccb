"""``st3m train``: Stage I, PPO with the progressive curriculum (see st3m.train.run)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import VehicleOpt, console
from st3m.errors import St3mError
from st3m.paths import check_output_dir
from st3m.sim.params import DEFAULT_VEHICLE


def train_command(
    vehicle: VehicleOpt = None,
    k_max: Annotated[
        int | None,
        typer.Option(
            "--k-max", help="K: final target random-walk range, m (default 10; resumed: the run's K)."
        ),
    ] = None,
    direct: Annotated[
        bool | None,
        typer.Option(
            "--direct/--curriculum",
            help="--direct trains at the full range from the start (hover: k = K; track: envelope level "
            "1), --curriculum grows it (default: the task's recipe: hover the curriculum, track direct).",
        ),
    ] = None,
    timesteps: Annotated[
        int | None,
        typer.Option(
            "--timesteps",
            min=1,
            help="Environment steps to train (resumed: on top of the checkpoint's; "
            "default: the task's, hover 12 M, track 5 M).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Run folder.")] = Path("runs/st3m"),
    n_envs: Annotated[
        int | None,
        typer.Option("--n-envs", min=1, help="Vehicles simulated in parallel (default: TrainConfig's)."),
    ] = None,
    no_randomize: Annotated[
        bool, typer.Option("--no-randomize", help="Turn domain randomisation off.")
    ] = False,
    resume: Annotated[
        Path | None,
        typer.Option(
            "--resume",
            help="Checkpoint zip to continue from (final_model.zip or checkpoints/*.zip): its curriculum, "
            "network kernel and vehicle go on; the run's reward scale and cruise length unless given.",
        ),
    ] = None,
    other_vehicle: Annotated[
        bool,
        typer.Option(
            "--other-vehicle",
            help="With --resume and --vehicle: fine-tune the policy for a vehicle other than the run's.",
        ),
    ] = False,
    reward_scale: Annotated[
        float | None,
        typer.Option(
            "--reward-scale", help="Scale of the reward PPO learns from (default 0.1, see TrainConfig)."
        ),
    ] = None,
    tanh_kernel: Annotated[
        str | None,
        typer.Option(
            "--tanh-kernel",
            help="How the hidden tanh is computed: sigmoid (default, fast) or torch (resumed: the "
            "checkpoint's).",
        ),
    ] = None,
    cruise_max_steps: Annotated[
        int | None,
        typer.Option(
            "--cruise-max-steps", help="Steps of a cruise episode at k = K (default 2000, 10 ms each)."
        ),
    ] = None,
    preset: Annotated[
        str | None,
        typer.Option(
            "--preset",
            help="Named PPO settings (st3m.train.presets: fast); the options given here win over it.",
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    asymmetric_critic: Annotated[
        bool | None,
        typer.Option(
            "--asymmetric-critic/--symmetric-critic",
            help="--task track: the value function also sees privileged inputs (true state, wind, "
            "latency, airframe; st3m.envs.track_privileged), the exported actor observation v2 only "
            "(default: TrackTrainConfig's).",
        ),
    ] = None,
    task: Annotated[
        str,
        typer.Option(
            "--task",
            help="hover (the paper's HRM, the ST3M policy) or track (the tracking policy, "
            "st3m.train.track; --timesteps then defaults to its recipe's 5 M).",
        ),
    ] = "hover",
) -> None:
    """Train the hover policy with HRM and the progressive curriculum k = 0 -> K (or, with --task track,
    the tracking policy on random references with the envelope curriculum)."""
    from st3m.train.resume import resumed_defaults
    from st3m.train.run import quick_config, train

    check_output_dir(out, "run folder", create=False)  # nothing is created when it is refused
    if task not in ("hover", "track"):
        raise St3mError(f"--task is hover or track, got {task!r}")
    if preset is not None and (task != "hover" or resume is not None):
        raise St3mError("--preset is for a new --task hover run (a resumed run keeps its PPO settings)")
    if task == "hover" and asymmetric_critic is not None:
        raise St3mError("--asymmetric-critic is for --task track (the hover recipe has no privileged inputs)")
    if task == "track":
        _train_track(vehicle, direct, timesteps, seed, out, n_envs, no_randomize, quiet,
                     resume=resume, reward_scale=reward_scale,
                     asymmetric_critic=asymmetric_critic)  # fmt: skip
        return

    given = {"reward_scale": reward_scale, "cruise_max_steps": cruise_max_steps, "k_max": k_max,
             "tanh_kernel": tanh_kernel, "vehicle": None if vehicle is None else str(vehicle)}  # fmt: skip
    # a resumed run continues its checkpoint (curriculum, kernel, vehicle) and keeps the run's settings
    # unless told otherwise; a new run takes TrainConfig's defaults. (train() refuses a missing one.)
    kept = resumed_defaults(resume, given) if resume is not None and resume.is_file() else {}
    if kept:
        console().print("resuming with the run's " + ", ".join(f"{k}={v}" for k, v in kept.items()))
    from st3m.train.presets import preset_overrides

    chosen = {} if preset is None else preset_overrides(preset)  # the options given win over a preset
    if n_envs is not None:
        given["n_envs"] = n_envs
    cfg = quick_config(
        **{
            "vehicle": str(DEFAULT_VEHICLE),
            **chosen,
            **kept,
            **{k: v for k, v in given.items() if v is not None},
        },
        direct=bool(direct),
        timesteps=12_000_000 if timesteps is None else timesteps,
        seed=seed,
        randomize=not no_randomize,
    )
    try:
        final = train(cfg, out, resume=resume, show_progress=not quiet, other_vehicle=other_vehicle)
    except KeyboardInterrupt:
        ck = Path(out) / "checkpoints" / "latest.zip"  # saved on Ctrl-C once training has started
        if ck.is_file():
            console().print(f"interrupted; the latest checkpoint is {ck} (continue: st3m train --out {out} "
                            f"--resume {ck})")  # fmt: skip
        raise typer.Abort() from None
    console().print(f"saved {final}  (export it: st3m export --onnx --c --model {out})")


def _train_track(vehicle, direct, timesteps, seed, out, n_envs, no_randomize, quiet, *, resume,
                 reward_scale, asymmetric_critic=None) -> None:  # fmt: skip
    from st3m.train.track import track_config, train_track

    if resume is not None:
        raise St3mError("--resume is for --task hover; a track run trains from scratch")
    kw = {"seed": seed, "randomize": not no_randomize}
    if direct is not None:
        kw["direct"] = direct
    if timesteps is not None:
        kw["timesteps"] = timesteps
    if n_envs is not None:
        kw["n_envs"] = n_envs
    if reward_scale is not None:
        kw["reward_scale"] = reward_scale
    if asymmetric_critic is not None:
        kw["asymmetric_critic"] = asymmetric_critic
    if vehicle is not None:
        kw["vehicle"] = str(vehicle)
    final = train_track(track_config(**kw), out, show_progress=not quiet)
    console().print(f"saved {final}  (export it: st3m export --onnx --c --model {out})")


def register(app: typer.Typer) -> None:
    app.command("train")(train_command)
