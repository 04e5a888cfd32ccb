"""``st3m bench ...``: commands that print speed figures (never timed tests).

:func:`register` builds the group and adds every subcommand by name: ``sim``
and ``train`` from this module, ``protocol``, ``policy`` and ``link`` from
their own modules.
"""

from __future__ import annotations

import typer

from st3m.cli.bench_failsafe_cmd import failsafe
from st3m.cli.bench_land_cmd import land
from st3m.cli.bench_link_cmd import link
from st3m.cli.bench_nav_cmd import nav
from st3m.cli.bench_onboard_cmd import onboard
from st3m.cli.bench_policy_cmd import policy
from st3m.cli.bench_protocol_cmd import protocol
from st3m.cli.bench_source_cmd import source
from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["register", "sim", "train", "train_profile"]


def sim(json: JsonOpt = False, n: int = typer.Option(4096, help="Batch size.")) -> None:
    """Env-steps/s of the batched physics, the task and the single env, per CPU-second of one core."""
    from st3m.sim.bench import bench_sim

    res = bench_sim(n=n)
    if json:
        print_json(res)
        return
    c = console()
    c.print(f"batched physics, N={n}, full model : {res['physics_full_steps_per_s']:>12,.0f} env-steps/s")
    c.print(f"batched physics, N={n}, paper model: {res['physics_paper_steps_per_s']:>12,.0f} env-steps/s")
    c.print(f"plain reference kernel, paper model : {res['physics_paper_reference_steps_per_s']:>12,.0f} "
            f"env-steps/s (ours at {res['physics_paper_vs_reference']:.2f}x)")  # fmt: skip
    c.print(f"batched HRM task (obs+reward), N={n}: {res['batched_task_steps_per_s']:>12,.0f} env-steps/s")
    track = res["batched_track_task_steps_per_s"]
    c.print(f"batched track task, N={n}         : {track:>12,.0f} env-steps/s")
    c.print(f"single gymnasium env              : {res['single_env_steps_per_s']:>12,.0f} steps/s")


def train(
    json: JsonOpt = False,
    timesteps: int = typer.Option(3_000_000, help="Most hover (k = 0) training steps."),
    check_every: int = typer.Option(100_000, help="Run the hover acceptance every this many steps."),
    seed: int = typer.Option(0),
    reward_scale: float = typer.Option(
        None, help="PPO's reward scale (default: st3m train's); 1.0 measures training on the raw reward."
    ),
    baseline: bool = typer.Option(True, help="Also time the first wave's settings, after the others."),
    presets: bool = typer.Option(True, help="Also time each `st3m train --preset` (st3m.train.presets)."),
) -> None:
    """Hover training until the policy first passes the hover acceptance: wall time, steps, steps/s."""
    from st3m.errors import St3mError
    from st3m.train.bench import bench_train
    from st3m.train.presets import PRESETS

    if timesteps < 1 or check_every < 1:
        raise St3mError("--timesteps and --check-every must be >= 1")
    extra = {} if reward_scale is None else {"reward_scale": reward_scale}
    r = bench_train(timesteps=timesteps, seed=seed, check_every=check_every, baseline=baseline,
                    presets=tuple(PRESETS) if presets else (), **extra)  # fmt: skip
    if json:
        print_json(r)
        return
    c = console()
    _print_run(c, "default", r)
    for name, p in r.get("presets", {}).items():
        _print_run(c, f"preset {name}", p)
        if baseline:
            c.print(f"preset {name} / first wave: {p['speedup']:.2f}x the steps/s")
    if baseline:
        _print_run(c, "first wave", r["baseline"])
        c.print(f"default / first wave: {r['speedup']:.2f}x the steps/s")


def train_profile(
    json: JsonOpt = False,
    timesteps: int = typer.Option(300_000, help="Hover training steps to time (after a short warm-up)."),
    seed: int = typer.Option(0),
    baseline: bool = typer.Option(True, help="Also split the first wave's settings, after the others."),
    presets: bool = typer.Option(True, help="Also split each `st3m train --preset` (st3m.train.presets)."),
) -> None:
    """Where PPO's time goes: the batched task, SB3's rollout overhead and the update (wall and CPU s)."""
    from st3m.train.bench import FIRST_WAVE
    from st3m.train.presets import PRESETS
    from st3m.train.profile import profile_train

    profile_train(timesteps=2048, seed=seed, n_envs=8, n_steps=256)  # compiles the task's kernels
    runs = {"default": profile_train(timesteps=timesteps, seed=seed)}
    for name in PRESETS if presets else ():
        runs[f"preset {name}"] = profile_train(timesteps=timesteps, seed=seed, **PRESETS[name])
    if baseline:
        runs["first_wave"] = profile_train(timesteps=timesteps, seed=seed, **FIRST_WAVE)
    if json:
        print_json(runs)
        return
    c = console()
    for name, r in runs.items():
        cfg = r["config"]
        c.print(f"[bold]{name}[/bold]: {cfg['n_envs']} envs x {cfg['n_steps']} steps, "
                f"batch {cfg['batch_size']}, {cfg['n_epochs']} epochs, "
                f"{cfg['torch_threads']} torch thread(s); load average "
                f"{r['load_avg_start']:.1f}-{r['load_avg_end']:.1f}")  # fmt: skip
        c.print(f"  {r['timesteps']:,} steps: {r['steps_per_s']:,.0f} steps/s wall, "
                f"{r['cpu_steps_per_s']:,.0f} per CPU second")  # fmt: skip
        for kind in ("wall", "cpu"):
            s = r[kind]
            c.print(f"  {kind:4s}: task {s['task_s']:6.2f} s ({s['task_fraction']:4.0%})  rollout overhead "
                    f"{s['rollout_overhead_s']:6.2f} s ({s['rollout_overhead_fraction']:4.0%})  update "
                    f"{s['update_s']:6.2f} s ({s['update_fraction']:4.0%})")  # fmt: skip


def _print_run(c, name: str, r: dict) -> None:
    cfg = r["config"]
    c.print(f"[bold]{name}[/bold]: {cfg['n_envs']} envs x {cfg['n_steps']} steps, batch {cfg['batch_size']}, "
            f"{cfg['n_epochs']} epochs, lr {cfg['learning_rate']:g} -> {cfg['learning_rate_final']:g}; "
            f"load average {r['load_avg_start']:.1f}-{r['load_avg_end']:.1f}")  # fmt: skip
    for ch in r["checks"]:
        c.print(f"  {ch['timesteps']:>10,} steps  {ch['train_wall_s']:6.1f} s "
                f"({ch['train_cpu_s']:6.1f} CPU s)  acceptance {ch['successes']:3d}/100  "
                f"crashed {ch['crashed']}")  # fmt: skip
    c.print(
        f"hover training ({name}): {r['timesteps']:,} steps in {r['wall_s']:.1f} s = "
        f"{r['steps_per_s']:,.0f} steps/s "
        f"({r['n_envs']} vehicles, PPO, {r['torch_threads']} torch thread(s), reward scale "
        f"{r['config']['reward_scale']}, {r['config']['tanh_kernel']} tanh; acceptance runs not counted)"
    )
    if r["passed_at_wall_s"] is None:
        c.print("hover acceptance: not passed within the budget")
    else:
        c.print(f"hover acceptance first passed at {r['passed_at_timesteps']:,} steps, "
                f"{r['passed_at_wall_s']:.1f} s of training ({r['passed_at_cpu_s']:.1f} CPU s)")  # fmt: skip


def register(app: typer.Typer) -> None:
    """Add ``st3m bench`` and its subcommands to ``app``."""
    bench = typer.Typer(help="Benchmarks that print speed figures.", no_args_is_help=True)
    for name, command in (("sim", sim), ("train", train), ("train-profile", train_profile),
                          ("protocol", protocol), ("policy", policy),
                          ("link", link), ("failsafe", failsafe), ("nav", nav),
                          ("onboard", onboard), ("source", source), ("land", land)):  # fmt: skip
        bench.command(name)(command)
    app.add_typer(bench, name="bench")
