"""One flight through the real protocol: a sim-device child process and the ground station in this one.

Used by ``st3m demo`` and ``st3m bench link``; the tests use the same path.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.link.loop import GroundStation, LinkConfig, LinkResult
from st3m.planning.trajectories import BUILTIN, ST3M_TUNING, Trajectory, builtin
from st3m.sim.params import VehicleParams
from st3m.simdevice.launch import SimDeviceProcess, free_udp_port

__all__ = ["fly_sim", "device_summary", "onboard_device_args"]


def device_summary(truth_log: Path) -> dict[str, Any] | None:
    """The sim-device's final summary record from its truth log (None if it has none)."""
    if not truth_log.is_file():
        return None
    last = None
    with truth_log.open() as f:
        for line in f:
            if line.startswith('{"k":"summary"'):
                last = json.loads(line)
    return last


def _device_trajectory(trajectory: Trajectory, csv: Path) -> str:
    """What the sim-device's ``--trajectory`` takes for ``trajectory``: a built-in's name, else a CSV path.

    The device reads the trajectory only for where (and whether on the
    ground) the vehicle starts. A CSV trajectory's name is its file's stem, not
    a path the device could open, so any trajectory that does not start as the
    built-in of its name is written to ``csv`` (``Trajectory.to_csv`` keeps the
    ground start).
    """
    if trajectory.name in BUILTIN or trajectory.name in ST3M_TUNING:
        ref = builtin(trajectory.name)  # a CSV may be called transition.csv: the start decides
        if np.array_equal(ref.start, trajectory.start) and ref.start_on_ground == trajectory.start_on_ground:
            return trajectory.name
    trajectory.to_csv(csv)
    return str(csv)


def onboard_device_args(
    controller: Controller, link: LinkConfig | None, device_args: list[str] | None = None
) -> list[str]:
    """The sim-device's ``--onboard-controller`` matching an on-board flight of ``controller``.

    On board the vehicle's parameter decides which controller flies (the ground station cannot
    see it), so a harness that starts both sides sets it to the one flown; none for ground mode,
    or when the caller's ``device_args`` already choose."""
    from st3m.firmware.core import ONBOARD_CONTROLLERS

    name = getattr(controller, "name", None)
    flag = "--onboard-controller"
    chosen = any(a == flag or a.startswith(flag + "=") for a in device_args or [])
    if link is None or link.mode != "onboard" or chosen:
        return []
    return ["--onboard-controller", name] if name in ONBOARD_CONTROLLERS else []


def fly_sim(
    controller: Controller,
    trajectory: Trajectory,
    vehicle: VehicleParams,
    workdir: Path,
    speed: float = math.inf,
    seed: int = 0,
    device_args: list[str] | None = None,
    link: LinkConfig | None = None,
    tag: str | None = None,
    key: bytes | None = None,
) -> tuple[LinkResult, dict[str, Any] | None]:
    """Fly ``controller`` through ``trajectory`` against a fresh sim-device -> (result, device summary).

    With ``key`` (32 bytes) the device runs provisioned with it (``--key``, from a
    0600 file in a private temporary folder, removed afterwards) and the ground
    station flies authenticated (``LinkConfig.key``).
    """
    workdir.mkdir(parents=True, exist_ok=True)
    name = tag or getattr(controller, "name", "flight")
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth = workdir / f"{name}.truth.jsonl"
    args = ["--speed", "max" if math.isinf(speed) else str(speed), "--side-channel", udp, "--seed", str(seed),
            "--trajectory", _device_trajectory(trajectory, workdir / f"{name}.trajectory.csv"),
            "--truth-log", str(truth), *(device_args or [])]  # fmt: skip
    if vehicle.source and Path(vehicle.source).is_file():
        args += ["--vehicle", str(vehicle.source)]
    args += onboard_device_args(controller, link, device_args)
    keydir = None
    try:
        if key is not None:
            from st3m.protocol.keys import write_key_file

            keydir = Path(tempfile.mkdtemp(prefix="st3m-key-"))
            args += ["--key", str(write_key_file(keydir / "link.key", key))]
        with SimDeviceProcess(args) as dev:
            cfg = link or LinkConfig(port=dev.pty)
            cfg = replace(cfg, port=dev.pty, position_source=udp, yes=True,
                          log=cfg.log if cfg.log is not None else workdir / f"{name}.jsonl",
                          key=key if key is not None else cfg.key)  # fmt: skip
            gs = GroundStation(cfg, vehicle, controller, trajectory)
            res = gs.run()
            dev.stop()
    finally:
        if keydir is not None:
            shutil.rmtree(keydir, ignore_errors=True)
    return res, device_summary(truth)
