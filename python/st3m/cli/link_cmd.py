"""``st3m link``: the ground station (any pyserial port, policy or PID, flight log)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import PolicyOpt, VehicleOpt

__all__ = ["register", "print_metrics"]


def print_metrics(results: dict[str, dict | None]) -> None:
    """Table II side by side: {controller name: flight_metrics dict or None}."""
    from rich.console import Console
    from rich.table import Table

    from st3m.flight.metrics import METRIC_KEYS

    tab = Table(title="Table II metrics (through the link)")
    tab.add_column("metric")
    for name in results:
        tab.add_column({"st3m": "ST3M", "pid": "PID"}.get(name, name), justify="right")
    for k in METRIC_KEYS:
        row = []
        for m in results.values():
            v = None if m is None else m.get(k)
            row.append("-" if v is None else (("yes" if v else "no") if isinstance(v, bool) else f"{v:.3f}"))
        tab.add_row(k, *row)
    Console().print(tab)


def link(
    port: Annotated[
        str, typer.Option("--port", help="pyserial port: /dev/ttyACM0, a pty path, socket://HOST:PORT.")
    ],
    policy: PolicyOpt = None,
    controller: Annotated[
        str, typer.Option("--controller", help="st3m (the ONNX policy), pid or track (the tracking policy).")
    ] = "st3m",
    trajectory: Annotated[
        str,
        typer.Option("--trajectory", help="Built-in name (transition, steps, climb-turn) or a CSV t,x,y,z."),
    ] = "transition",
    position_source: Annotated[
        str, typer.Option("--position-source", help="udp://HOST:PORT (docs/position-source.md).")
    ] = "udp://127.0.0.1:14560",
    log: Annotated[Path | None, typer.Option("--log", help="Flight log, JSON lines.")] = None,
    yes: Annotated[bool, typer.Option("--yes", help="Arm without asking (scripts).")] = False,
    vehicle: VehicleOpt = None,
    baud: Annotated[int, typer.Option("--baud", help="Baud rate of a real UART.")] = 115200,
    tail: Annotated[float, typer.Option("--tail", help="Flight time allowed after the plan ends, s.")] = 15.0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No status line.")] = False,
    attitude: Annotated[
        str,
        typer.Option(
            "--attitude",
            help="aided: the navigation filter st3m_nav on the TELEMETRY IMU and the position "
            "samples at their measurement time (docs/position-source.md); onboard: the vehicle's "
            "own attitude (TELEMETRY quat) and the newest sample as it is.",
        ),
    ] = "aided",
    predict: Annotated[
        bool,
        typer.Option(
            "--predict",
            help="Ground mode with delay compensation: the controller sees the state predicted one "
            "measured round trip ahead (docs/radio-link.md).",
        ),
    ] = False,
    kill_on_interrupt: Annotated[
        bool,
        typer.Option(
            "--kill-on-interrupt",
            help="EMERGENCY USE: the first Ctrl-C stops the motors (DISARM) even in the air, and the "
            "vehicle FALLS. Without it Ctrl-C lands here; typing 'kill' + Enter stops the motors.",
        ),
    ] = False,
    start_radius: Annotated[
        float,
        typer.Option("--start-radius", help="Pre-arm: the vehicle must rest this close to the start, m."),
    ] = 1.0,
    min_battery: Annotated[
        float,
        typer.Option("--min-battery", help="Pre-arm: least battery voltage, V (when reported; 0: none)."),
    ] = 10.5,
    mode: Annotated[
        str,
        typer.Option(
            "--mode",
            help="onboard: the controller flies on the vehicle at 100 Hz, the ground station "
            "uplinks position and reference (NAV_UPLINK; the vehicle's firmware must carry it, "
            "and its parameter onboard_controller, which the ground cannot see, must name --controller: "
            "sim-device --onboard-controller); ground: the ground station computes every COMMAND. "
            "auto (default): onboard for st3m, ground for pid and track (a vehicle left at the default "
            "onboard_controller would fly the ST3M policy).",
        ),
    ] = "auto",
    key: Annotated[
        Path | None,
        typer.Option(
            "--key",
            help="Link key (st3m key new): sign commands, accept only telemetry that verifies "
            "(the vehicle must be provisioned with it: st3m key provision).",
        ),
    ] = None,
) -> None:
    """Fly a trajectory through the real protocol: telemetry, estimate, BalancePath, policy, COMMAND.

    Before arming, the pre-arm checks (level, still, at the start, fresh position, IMU healthy,
    battery) must pass. In the air, Ctrl-C (or SIGTERM) lands the vehicle where it is and disarms it
    on the ground; Ctrl-C again stops commanding (the vehicle's failsafe lands it). Type 'land' +
    Enter to land, 'kill' + Enter to stop the motors (the vehicle falls). A trajectory that ends in
    the air holds at its last point until you type 'land' (with --yes it lands by itself).
    """
    from st3m.control.factory import make_controller
    from st3m.errors import St3mError
    from st3m.link import GroundStation, LinkConfig
    from st3m.link.estimator import ATTITUDE_SOURCES
    from st3m.link.prearm import PrearmLimits
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    if controller not in ("st3m", "pid", "track"):
        raise St3mError(f"--controller is st3m, pid or track, got {controller!r}")
    if attitude not in ATTITUDE_SOURCES:
        raise St3mError(f"--attitude is {' or '.join(ATTITUDE_SOURCES)}, got {attitude!r}")
    if not (start_radius > 0 and start_radius < float("inf")):
        raise St3mError(f"--start-radius is a distance > 0 m, got {start_radius}")
    if not (0 <= min_battery <= 65.535):
        raise St3mError(f"--min-battery is a voltage in 0..65.5 V (0: no check), got {min_battery}")
    link_key = None
    if key is not None:
        from st3m.protocol.keys import read_key_file

        link_key = read_key_file(key)
    veh = load_vehicle(vehicle) if vehicle else load_vehicle()
    ctrl = make_controller(controller, veh, policy=policy)  # refuses a policy of another observation layout
    traj = load_trajectory(trajectory)
    from st3m.link.onboard import check_mode, default_mode

    link_mode = check_mode(default_mode(ctrl) if mode == "auto" else mode, ctrl)
    cfg = LinkConfig(port=port, position_source=position_source, log=log, yes=yes, baudrate=baud, tail_s=tail,
                     status=not quiet, attitude=attitude, kill_on_interrupt=kill_on_interrupt,
                     prearm=PrearmLimits(start_radius_m=start_radius,
                                         min_battery_mv=round(min_battery * 1000)),
                     console=sys.stdin.isatty(), key=link_key, predict=predict, mode=link_mode)  # fmt: skip

    def ask() -> bool:
        return typer.confirm(
            f"Arm the vehicle on {port} and fly {traj.name} with {controller}?", default=False
        )

    gs = GroundStation(cfg, veh, ctrl, traj, confirm=None if yes else ask)
    res = gs.run()
    if json_out:
        print(json.dumps({"reason": res.reason, "metrics": res.metrics, "counters": res.counters,
                          "touchdown_m_s": res.touchdown_m_s, "crash": res.crash}, indent=2))  # fmt: skip
    else:
        typer.echo(f"flight ended: {res.reason}" + (f"; log {log}" if log else ""))
        if res.touchdown_m_s is not None:
            typer.echo(f"hardest touchdown: {res.touchdown_m_s:.2f} m/s down")
        typer.echo(f"crashed: {'yes, ' + res.crash if res.crash else 'no'}")
        if res.metrics is not None:
            print_metrics({controller: res.metrics})
    if res.reason == "interrupted":
        raise typer.Abort()  # exit code 130 (main() maps Abort; it drops typer.Exit codes)
    if not res.ok:
        raise St3mError(
            f"the flight did not finish: {res.reason} (see the events above"
            + (f" and {log})" if log else ")")
        )


def register(app: typer.Typer) -> None:
    app.command("link")(link)
