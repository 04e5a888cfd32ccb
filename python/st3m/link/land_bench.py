"""Touchdown speeds of the ground station's controlled landing after a Ctrl-C, over seeded sim-devices.

``python -m st3m.link.land_bench --seeds 10 --at 18 --controller pid`` flies
the transition through ``st3m sim-device --speed max`` once per seed (the
device's IMU noise), asks the ground station to stop (the programmatic
Ctrl-C) at flight time ``--at`` (18 s: mid-cruise at 12 m/s, 10 m up), and
measures the touchdown from the device's truth log: the vertical speed of
the first sample within 5 cm of resting on the gear (and the one before),
as :mod:`st3m.flight.crash` judges a contact. It prints one line per seed and
the mean and worst, and whether every landing ended upright and DISARMED by
the ground station (ARMED -> DISARMED, not the firmware's failsafe).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from st3m.link.landing import CONTACT_BAND_M
from st3m.link.loop import GroundStation, LinkConfig, LinkResult
from st3m.simdevice.launch import SimDeviceProcess, free_udp_port

__all__ = ["truth_touchdown", "fly_and_interrupt", "main"]


def truth_touchdown(truth: list[dict[str, Any]], gear_height_m: float, after_us: int = 0) -> dict[str, Any]:
    """The first ground contact after ``after_us`` in a sim-device truth log.

    -> ``{"vz": m/s down, "t_us": ..., "upright": R22 > 0 at rest, "final_state": ...}``;
    ``vz`` is None when the vehicle never came down to the ground.
    """
    tel = [r for r in truth if r.get("k") == "tel" and r["t_us"] >= after_us]
    vz = t_c = None
    airborne = False
    prev = 0.0
    for r in tel:
        h = -r["pos"][2] - gear_height_m
        if h > 0.3:
            airborne = True
        elif airborne and h <= CONTACT_BAND_M:
            vz, t_c = max(r["vel"][2], prev), r["t_us"]
            break
        prev = r["vel"][2]
    q = tel[-1]["quat"] if tel else [1.0, 0.0, 0.0, 0.0]
    r22 = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
    states = [r for r in truth if r.get("k") == "event" and r.get("what") == "state"]
    return {
        "vz": vz,
        "t_us": t_c,
        "upright": r22 > 0.0,
        "final_state": states[-1]["state"] if states else None,
        "final_previous": states[-1]["previous"] if states else None,
        "failsafe": any(s["state"].startswith("FAILSAFE") for s in states if s["t_us"] >= after_us),
        "failsafe_before": sum(s["state"] == "FAILSAFE_HOLD" for s in states if s["t_us"] < after_us),
    }


def fly_and_interrupt(
    controller,
    trajectory,
    vehicle,
    workdir: Path,
    seed: int,
    at_s: float,
    speed: str = "max",
    link: LinkConfig | None = None,
) -> tuple[LinkResult, list[dict[str, Any]], float | None]:
    """One flight with a programmatic Ctrl-C at flight time ``at_s`` -> (result, truth records, t_int_us)."""
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p = workdir / f"land-{seed}.truth.jsonl"
    args = ["--speed", speed, "--side-channel", udp, "--seed", str(seed), "--truth-log", str(truth_p)]
    with SimDeviceProcess(args) as dev:
        cfg = link or LinkConfig(port="", status=False)
        from dataclasses import replace

        cfg = replace(cfg, port=dev.pty, position_source=udp, yes=True, log=workdir / f"land-{seed}.jsonl")
        gs = GroundStation(cfg, vehicle, controller, trajectory)
        sent: dict[str, Any] = {}

        def watch() -> None:
            while gs.sup.flight_t < at_s and "end" not in sent:
                time.sleep(0.002)
            if "end" not in sent:
                sent["t_us"] = gs.sup.t0_us + int(gs.sup.flight_t * 1e6) if gs.sup.t0_us is not None else None
                gs.request_stop()

        th = threading.Thread(target=watch, daemon=True)
        th.start()
        try:
            res = gs.run()
        finally:
            sent["end"] = True
            th.join(2.0)
        dev.stop()
    truth = [json.loads(x) for x in truth_p.open() if x.strip()]
    return res, truth, sent.get("t_us")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m st3m.link.land_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="number of seeded runs (0 .. N-1)")
    ap.add_argument("--at", type=float, default=18.0, help="flight time of the Ctrl-C, s")
    ap.add_argument("--controller", default="pid", help="pid or st3m")
    ap.add_argument("--trajectory", default="transition")
    args = ap.parse_args(argv)
    from st3m.control.factory import make_controller
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    traj = load_trajectory(args.trajectory)
    gear = veh.geometry.gear_height_m
    speeds: list[float] = []
    ok = True
    with tempfile.TemporaryDirectory() as d:
        for seed in range(args.seeds):
            res, truth, t_int = fly_and_interrupt(
                make_controller(args.controller, veh), traj, veh, Path(d), seed, args.at
            )
            td = truth_touchdown(truth, gear, t_int or 0)
            good = (
                td["vz"] is not None
                and td["upright"]
                and td["final_state"] == "DISARMED"
                and td["final_previous"] == "ARMED"
                and not td["failsafe"]
            )
            ok = ok and good
            if td["vz"] is not None:
                speeds.append(td["vz"])
            gs_td = res.touchdown_m_s
            print(
                f"seed {seed}: touchdown {td['vz'] if td['vz'] is None else round(td['vz'], 3)} m/s "
                f"(truth), {None if gs_td is None else round(gs_td, 3)} m/s (ground station); "
                f"upright {td['upright']}; "
                f"{td['final_previous']} -> {td['final_state']}; failsafe after the Ctrl-C {td['failsafe']} "
                f"(before: {td['failsafe_before']} holds, late commands on a loaded machine); "
                f"reason {res.reason}; crash {res.crash or 'none'}",
                flush=True,
            )
    if speeds:
        print(
            f"touchdown vertical speed over {len(speeds)} runs ({args.controller}, "
            f"Ctrl-C at t = {args.at:g} s): mean {np.mean(speeds):.3f} m/s, worst {np.max(speeds):.3f} m/s"
        )
    print("all landed upright and DISARMED by the ground station" if ok else "NOT all landings were clean")
    return 0 if ok and speeds and math.isfinite(max(speeds)) else 1


if __name__ == "__main__":
    sys.exit(main())
