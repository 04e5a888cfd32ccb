"""``st3m demo``: sim-device + ground station; ST3M, PID and track through the real protocol; a plot."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import PolicyOpt, VehicleOpt
from st3m.paths import check_output_dir, check_output_path

__all__ = ["register"]


def demo(
    policy: PolicyOpt = None,
    trajectory: Annotated[str, typer.Option("--trajectory", help="Trajectory to fly.")] = "transition",
    speed: Annotated[
        str, typer.Option("--speed", help="sim-device speed: 'max' (lockstep) or a factor.")
    ] = "max",
    out: Annotated[Path, typer.Option("--out", help="Folder for the plot and the flight logs.")] = Path(
        "out"
    ),
    vehicle: VehicleOpt = None,
    seed: Annotated[int, typer.Option("--seed", help="sim-device seed (IMU noise).")] = 0,
    auth: Annotated[
        bool,
        typer.Option(
            "--auth/--no-auth",
            help="Authenticated link (default): a fresh key per run, the sim-device provisioned with it.",
        ),
    ] = True,
) -> None:
    """Fly ST3M, the PID and track through sim-device + link (the real protocol); print Table II side by
    side, save the plot.

    The link is authenticated by default (SPEC.md section 8): a fresh random key
    for this run, never written outside a private temporary folder.
    """
    from st3m.cli.link_cmd import print_metrics
    from st3m.cli.simdevice_cmd import parse_speed
    from st3m.control.factory import DEFAULT_POLICY, DEFAULT_TRACK_POLICY, make_controller
    from st3m.eval.plot import plot_fig7
    from st3m.link.log import read_log, to_flight_log
    from st3m.link.loop import LinkConfig
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    check_output_dir(out, "demo folder")
    for name in ("demo.png", "demo-st3m.jsonl", "demo-pid.jsonl", "demo-track.jsonl"):  # replaced each run
        check_output_path(out / name, "demo output")
    veh = load_vehicle(vehicle) if vehicle else load_vehicle()
    traj = load_trajectory(trajectory)
    pol = policy or DEFAULT_POLICY
    names = ["st3m", "pid"]
    if not Path(pol).is_file():
        typer.secho(
            f"no policy at {pol}: flying the PID alone "
            "(train with `st3m train`, export with `st3m export --onnx`)",
            fg=typer.colors.YELLOW,
            err=True,
        )
        names = ["pid"]
    if DEFAULT_TRACK_POLICY.is_file():
        names.append("track")
    spd = parse_speed(speed)
    key = None
    if auth:
        from st3m.protocol.keys import key_id, new_key

        key = new_key()
        typer.echo(f"demo: authenticated link, a fresh key for this run (id {key_id(key)}); --no-auth for v1")
    else:
        typer.echo("demo: unauthenticated link (protocol v1)")
    results, logs = {}, []
    for name in names:
        ctrl = make_controller(name, veh, policy=pol if name == "st3m" else None)
        typer.echo(f"demo: flying {traj.name} with {name} through sim-device + link (speed {speed}) ...")
        t0 = time.monotonic()
        res, dev = fly_sim(ctrl, traj, veh, out, speed=spd, seed=seed,
                           link=LinkConfig(port="", status=False, log=out / f"demo-{name}.jsonl"),
                           tag=f"demo-{name}", key=key)  # fmt: skip
        wall = time.monotonic() - t0
        fw = (dev or {}).get("firmware", {})
        typer.echo(
            f"demo: {name}: {res.reason} in {wall:.1f} s wall; {res.counters['telemetry']} telemetry, "
            f"{res.counters['commands_sent']} commands; device {fw.get('frames_ok', '?')} frames ok, "
            f"{fw.get('crc_errors', '?')} CRC errors, {fw.get('auth_rejected', '?')} refused (authentication)"
        )
        results[name] = res.metrics
        if res.log is not None:
            logs.append(to_flight_log(read_log(res.log)))
    print_metrics(results)
    if logs:
        png = plot_fig7(logs, out / "demo.png")
        typer.echo(f"demo: plot {png}; flight logs {', '.join(str(out / f'demo-{n}.jsonl') for n in names)}")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
