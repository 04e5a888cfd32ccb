"""``st3m bench ...``: commands that print speed figures (never timed tests)."""

from __future__ import annotations

import typer

from st3m.cli.common import JsonOpt, console, print_json

bench_app = typer.Typer(help="Benchmarks that print speed figures.", no_args_is_help=True)


@bench_app.command("sim")
def sim(json: JsonOpt = False, n: int = typer.Option(4096, help="Batch size.")) -> None:
    """Env-steps/s of the batched physics and of the single gymnasium env, one core."""
    from st3m.sim.bench import bench_sim

    res = bench_sim(n=n)
    if json:
        print_json(res)
        return
    c = console()
    c.print(f"batched physics, N={n}, full model : {res['physics_full_steps_per_s']:>12,.0f} env-steps/s")
    c.print(f"batched physics, N={n}, paper model: {res['physics_paper_steps_per_s']:>12,.0f} env-steps/s")
    c.print(f"batched HRM task (obs+reward), N={n}: {res['batched_task_steps_per_s']:>12,.0f} env-steps/s")
    c.print(f"single gymnasium env              : {res['single_env_steps_per_s']:>12,.0f} steps/s")


@bench_app.command("train")
def train(
    json: JsonOpt = False,
    timesteps: int = typer.Option(2_000_000, help="Hover (k = 0) training steps."),
    seed: int = typer.Option(0),
) -> None:
    """Wall time and steps/s of a hover training run, then its hover acceptance."""
    from st3m.train.bench import bench_train

    r = bench_train(timesteps=timesteps, seed=seed)
    if json:
        print_json(r)
        return
    c = console()
    c.print(
        f"hover training: {r['timesteps']:,} steps in {r['wall_s']:.1f} s = {r['steps_per_s']:,.0f} steps/s "
        f"({r['n_envs']} vehicles, PPO, 1 torch thread)"
    )
    verdict = "PASS" if r["acceptance_passed"] else "FAIL"
    c.print(f"hover acceptance: {r['acceptance_successes']}/{r['acceptance_episodes']} -> {verdict}")


def register(app: typer.Typer) -> None:
    app.add_typer(bench_app, name="bench")
