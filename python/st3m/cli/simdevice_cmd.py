"""``st3m sim-device``: the firmware core behind a pty / TCP port, flying in the simulator."""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import VehicleOpt
from st3m.errors import St3mError

__all__ = ["register", "parse_speed", "READY_PREFIX"]

READY_PREFIX = "READY "


def parse_speed(s: str) -> float:
    """``"5"`` -> 5.0, ``"max"`` / ``"inf"`` -> inf."""
    if s.strip().lower() in ("max", "inf", "fast"):
        return math.inf
    try:
        v = float(s)
    except ValueError:
        raise St3mError(f"--speed takes a number (1 = real time) or 'max', got {s!r}") from None
    if not v > 0:
        raise St3mError(f"--speed must be > 0, got {s!r}")
    return v


def _check_time(option: str, value: float, allow_zero: bool) -> None:
    """A finite time, > 0 (or >= 0 with ``allow_zero``), else a clear error naming the option."""
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise St3mError(f"{option} takes a finite number {bound}, got {value:g}")


def sim_device(
    vehicle: VehicleOpt = None,
    speed: Annotated[
        str,
        typer.Option(help="Simulation time per wall time (1 = real time), or 'max' (implies --lockstep)."),
    ] = "1",
    pty_link: Annotated[
        Path | None, typer.Option("--pty-link", help="Stable symlink to the pty (kept across cuts).")
    ] = None,
    usb_pty_link: Annotated[
        Path | None,
        typer.Option(
            "--usb-pty-link", help="Stable symlink to the USB pty (setup and keys: st3m setup, st3m key)."
        ),
    ] = None,
    eeprom: Annotated[
        Path | None,
        typer.Option("--eeprom", help="The vehicle's stored parameters (a file; created on the first save)."),
    ] = None,
    tcp: Annotated[
        int | None, typer.Option("--tcp", help="Also listen on 127.0.0.1:PORT (0 = a free port).")
    ] = None,
    side_channel: Annotated[
        str | None,
        typer.Option(
            "--side-channel", help="Publish true position/velocity (NED, 100 Hz) to udp://127.0.0.1:PORT."
        ),
    ] = None,
    source: Annotated[
        str,
        typer.Option(
            "--source",
            help="What the side channel sends: truth, or the truth impaired like gps, rtk or mocap "
            "(seeded by --seed; docs/position-source.md, 'Source quality presets').",
        ),
    ] = "truth",
    baro: Annotated[
        bool, typer.Option("--baro", help="Fit a BMP388-class barometer (25 Hz; sent as ALT_SENSORS).")
    ] = False,
    rangefinder: Annotated[
        bool, typer.Option("--rangefinder", help="Fit a VL53L1X-class downward range finder (30 Hz, 4 m).")
    ] = False,
    latency_ms: Annotated[
        float, typer.Option("--latency-ms", help="One-way latency, ms of simulation time.")
    ] = 0.0,
    jitter_ms: Annotated[
        float,
        typer.Option(
            "--jitter-ms", help="Mean extra one-way delay (exponential, FIFO), ms; a radio's jitter."
        ),
    ] = 0.0,
    drop: Annotated[
        float, typer.Option("--drop", help="Probability that a frame is lost (each direction).")
    ] = 0.0,
    burst_loss: Annotated[
        float,
        typer.Option(
            "--burst-loss", help="Mean share of frames lost in bursts (Gilbert-Elliott, each direction)."
        ),
    ] = 0.0,
    burst_len: Annotated[
        float, typer.Option("--burst-len", help="Mean length of a loss burst, frames (>= 1).")
    ] = 4.0,
    corrupt: Annotated[
        float, typer.Option("--corrupt", help="Probability that a byte is corrupted (each direction).")
    ] = 0.0,
    cut_at: Annotated[
        float | None, typer.Option("--cut-at", help="Cut the link (close the ports) at T s.")
    ] = None,
    cut_for: Annotated[
        float | None, typer.Option("--cut-for", help="Length of the cut, s (default: forever).")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seeds the IMU noise and the impairments.")] = 0,
    lockstep: Annotated[
        bool | None,
        typer.Option(
            "--lockstep/--no-lockstep",
            help="Wait for the ground station's answer to each TELEMETRY (default: on unless --speed 1).",
        ),
    ] = None,
    trajectory: Annotated[
        str,
        typer.Option(
            "--trajectory",
            help="Power on at rest on the ground below this trajectory's first point.",
        ),
    ] = "transition",
    duration: Annotated[
        float | None, typer.Option("--duration", help="Stop after this much sim time, s.")
    ] = None,
    truth_log: Annotated[
        Path | None, typer.Option("--truth-log", help="JSON lines: true state, applied outputs, events.")
    ] = None,
    ideal_imu: Annotated[bool, typer.Option("--ideal-imu", help="No IMU bias or noise.")] = False,
    randomize: Annotated[
        bool,
        typer.Option(
            "--randomize", help="Draw the airframe, wind and gusts from the training randomisation (--seed)."
        ),
    ] = False,
    key: Annotated[
        Path | None,
        typer.Option(
            "--key",
            help="Act as provisioned with this link key (st3m key new): sign telemetry, "
            "apply only authenticated commands.",
        ),
    ] = None,
    session: Annotated[
        int | None,
        typer.Option("--session", help="Boot session S (non-zero u32), for tests; default: a random one."),
    ] = None,
    onboard_controller: Annotated[
        str | None,
        typer.Option(
            "--onboard-controller",
            help="Which controller flies in on-board mode: st3m|track|pid (st3m.firmware.core "
            "ONBOARD_CONTROLLERS; the vehicle's parameter onboard_controller; default: the stored one, "
            "st3m). `st3m link --mode onboard --controller X` needs the same X.",
        ),
    ] = None,
) -> None:
    """Run the firmware core (the Teensy's C code, host build) behind a serial port, its world the simulator.

    Prints the pty path (and the TCP URL), then a line 'READY {json}' with every
    address, then runs until Ctrl-C or --duration. The vehicle powers on
    disarmed, at rest on the ground below the trajectory's start. One TCP
    client is the link at a time (the first to connect; others are closed at
    once); clients may come and go in any order.
    """
    from st3m.paths import check_output_path
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle
    from st3m.simdevice import (
        DeviceConfig,
        Impairments,
        PtyPort,
        SideChannel,
        SimDevice,
        TcpPort,
        parse_udp_url,
    )

    spd = parse_speed(speed)
    from st3m.firmware.core import ONBOARD_CONTROLLERS

    if onboard_controller is not None and onboard_controller not in ONBOARD_CONTROLLERS:
        raise St3mError(
            f"--onboard-controller is one of {', '.join(ONBOARD_CONTROLLERS)}, got {onboard_controller!r}"
        )
    _check_time("--latency-ms", latency_ms, allow_zero=True)
    _check_time("--jitter-ms", jitter_ms, allow_zero=True)
    if cut_at is not None:
        _check_time("--cut-at", cut_at, allow_zero=True)
    if cut_for is not None:
        _check_time("--cut-for", cut_for, allow_zero=False)
    if duration is not None:
        _check_time("--duration", duration, allow_zero=False)
    if tcp is not None and not 0 <= tcp <= 65535:
        raise St3mError(f"--tcp takes a TCP port in 0-65535 (0 = a free one), got {tcp}")
    from st3m.simdevice.source_quality import SOURCES
    from st3m.simdevice.source_quality import preset as source_preset

    if source not in SOURCES:
        raise St3mError(f"--source is one of {', '.join(SOURCES)}, got {source!r}")
    quality = None if source == "truth" else source_preset(source)
    if quality is not None and not side_channel:
        raise St3mError(
            f"--source {source} impairs the side channel: give --side-channel udp://HOST:PORT too"
        )
    if side_channel:
        parse_udp_url(side_channel)  # refused before any port is opened
    if truth_log:
        check_output_path(truth_log, "truth log", "truth.jsonl")
    if pty_link:
        check_output_path(pty_link, "pty link", "st3m-pty")
    if usb_pty_link:
        check_output_path(usb_pty_link, "USB pty link", "st3m-usb")
    if eeprom is not None and eeprom.is_dir():
        raise St3mError(f"--eeprom takes a file, got the directory {eeprom}")
    ls = (spd != 1.0) if lockstep is None else lockstep
    if math.isinf(spd):
        ls = True
    veh = load_vehicle(vehicle) if vehicle else load_vehicle()
    traj = load_trajectory(trajectory)
    imp = Impairments(
        latency_us=int(round(latency_ms * 1000)),
        drop=drop,
        corrupt=corrupt,
        jitter_us=int(round(jitter_ms * 1000)),
        burst_loss=burst_loss,
        burst_len=burst_len,
        cut_at_us=None if cut_at is None else int(round(cut_at * 1e6)),
        cut_for_us=None if cut_for is None else int(round(cut_for * 1e6)),
    )
    link_key = None
    if key is not None:
        from st3m.protocol.keys import read_key_file

        link_key = read_key_file(key)
    cfg = DeviceConfig(speed=spd, lockstep=ls, impairments=imp, seed=seed, duration_s=duration,
                       imu_noise=not ideal_imu, randomize=randomize, key=link_key,
                       session=session, eeprom=eeprom, baro=baro, rangefinder=rangefinder,
                       onboard_controller=onboard_controller)  # fmt: skip
    ports = [PtyPort(pty_link)]
    if tcp is not None:
        ports.append(TcpPort(tcp))
    side = SideChannel(side_channel, quality, seed + 7919) if side_channel else None
    usb = PtyPort(usb_pty_link)

    def say(msg: str) -> None:
        print(f"sim-device: {msg}", flush=True)

    dev = SimDevice(veh, cfg, ports, side, truth_log, start=tuple(traj.start), announce=say, usb=usb)
    ready = {"pty": ports[0].path, "pty_link": str(pty_link) if pty_link else None,
             "tcp": ports[1].url if tcp is not None else None, "side_channel": side_channel, "source": source,
             "speed": "max" if math.isinf(spd) else spd, "lockstep": ls,
             "authenticated": link_key is not None, "usb": usb.url,
             "params": dev.params_loaded.status_name}  # fmt: skip
    say(f"pty {ports[0].path}" + (f" (link {pty_link})" if pty_link else ""))
    if tcp is not None:
        say(f"tcp {ports[1].url}")
    say(f"usb {usb.url} (setup and keys only: st3m setup --port, st3m key provision --port); "
        f"stored parameters: {dev.params_loaded.status_name}"
        + ("" if dev.params_loaded.status == 0 else " (running on the defaults)"))  # fmt: skip
    if side_channel:
        what = (
            "truth, 100 Hz"
            if quality is None
            else f"{source}: {quality.rate_hz:g} Hz, {quality.delay_s * 1e3:g} ms"
        )
        say(f"side channel {side_channel} (position/velocity NED, {what}, docs/position-source.md)")
    if -dev.start_requested[2] > 0.05:  # the trajectory begins in the air
        say(f"trajectory {traj.name!r} starts {-dev.start_requested[2]:.1f} m up: the vehicle waits on the "
            "ground below its start, disarmed; the ground station takes off from there")  # fmt: skip
    if link_key is not None:
        from st3m.protocol.keys import key_id

        say(f"authenticated: key {key_id(link_key)}, session {dev.session:#010x}; "
            "unauthenticated, forged and replayed commands are refused")  # fmt: skip
    else:
        say("no key: protocol v1, unauthenticated (anyone on the link can command it)")
    say(f"vehicle {veh.name}, speed {ready['speed']}{', lockstep' if ls else ''}; Ctrl-C to stop")
    print(READY_PREFIX + json.dumps(ready), flush=True)
    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = dev.run(stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    fw, up, down = summary["firmware"], summary["uplink"], summary["downlink"]
    say(
        f"stopped at t = {summary['t_us'] / 1e6:.3f} s in {summary['state']}; "
        f"firmware: {fw['frames_ok']} frames ok, "
        f"{fw['crc_errors']} CRC / {fw['framing_errors']} framing errors, "
        f"{fw['rejected_commands']} rejected, {fw['auth_rejected']} refused by authentication; "
        f"impairments: {up['frames_dropped']}+{down['frames_dropped']} frames dropped, "
        f"{up['bytes_corrupted']}+{down['bytes_corrupted']} bytes corrupted (up+down)"
    )
    sys.stdout.flush()


def register(app: typer.Typer) -> None:
    app.command("sim-device")(sim_device)
