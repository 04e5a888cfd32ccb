"""``st3m bench land``: how the flights end on each position source, judged by the device's truth.

Each flight is :func:`st3m.link.session.fly_sim` (a ``st3m sim-device
--speed max --source S --seed N`` child, the ground station with its
navigation filter) through a trajectory that ends on the ground; the ground
station sinks the reference on below its estimated ground until the land
detector (:mod:`st3m.control.touchdown`, the C core's ``st3m_land``) says
LANDED, then disarms. Per flight, from the truth log and the flight log:

* ``touchdown_m_s``: the true descent speed at the first ground contact
  (:func:`st3m.link.land_bench.truth_touchdown`);
* ``contact_to_disarm_s``: from that contact to the device's DISARMED;
* ``probes`` / ``probes_in_air``: the detector's throttle probes, and those
  begun while the true gear was more than 5 cm above the ground (found
  airborne: harmless, but each costs a little height);
* ``false_landed``: a LANDED verdict (or DISARMED) while the truth was more
  than 5 cm up: the vehicle would fall;
* ``crash``: the ground station's crash judgement or a truth touchdown above
  2 m/s or not upright; ``ended``: who disarmed (``detector``, ``failsafe``,
  or ``none``).

Goal (issue 22): no crash and touchdown <= 1.5 m/s on a GPS-class source.
"""

from __future__ import annotations

import json as _json
import math
import tempfile
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["bench_land", "land", "judge_flight"]

TOUCHDOWN_GOAL_M_S = 1.5
AIR_M = 0.05  # m of true gear height above the ground: in the air


def _height_at(tel: list[tuple[int, float]], t_us: int) -> float:
    """The true gear height (m) of the last truth record at or before ``t_us`` (NaN before the first)."""
    h = math.nan
    for t, hh in tel:
        if t > t_us:
            break
        h = hh
    return h


def judge_flight(
    truth: list[dict[str, Any]], link: list[dict[str, Any]], gear_height_m: float
) -> dict[str, Any]:
    """The figures of one flight (module docstring) from its truth and flight log records."""
    from st3m.link.land_bench import truth_touchdown

    tel = [(int(r["t_us"]), -float(r["pos"][2]) - gear_height_m) for r in truth if r.get("k") == "tel"]
    td = truth_touchdown(truth, gear_height_m, after_us=1)
    states = [r for r in truth if r.get("k") == "event" and r.get("what") == "state"]
    disarm = next(
        (
            int(s["t_us"])
            for s in states
            if s["state"] == "DISARMED" and td["t_us"] is not None and s["t_us"] >= td["t_us"]
        ),
        None,
    )
    events = [r for r in link if r.get("k") == "event"]
    probes = [int(r["t_us"]) for r in events if r.get("what") == "land_probe" and "t_us" in r]
    detected = [
        int(r["t_us"]) for r in events if r.get("what") == "land_detected" and r.get("t_us") is not None
    ]
    in_air = sum(_height_at(tel, t) > AIR_M for t in probes)
    false_landed = sum(_height_at(tel, t) > AIR_M for t in detected)
    if disarm is not None and _height_at(tel, disarm) > AIR_M:
        false_landed = max(false_landed, 1)
    failsafe = any(s["state"].startswith("FAILSAFE") for s in states)
    vz = td["vz"]
    return {
        "touchdown_m_s": vz,
        "contact_to_disarm_s": None if disarm is None or td["t_us"] is None else (disarm - td["t_us"]) * 1e-6,
        "probes": len(probes),
        "probes_in_air": int(in_air),
        "false_landed": int(false_landed),
        "ended": "detector" if detected else ("failsafe" if failsafe and disarm is not None else "none"),
        "upright": td["upright"],
        "final_state": td["final_state"],
    }


def _fly_one(
    controller: str, trajectory: str, source: str, mode: str, seed: int, workdir: Path
) -> dict[str, Any]:
    from st3m.control.factory import make_controller
    from st3m.link.loop import LinkConfig
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    traj = load_trajectory(trajectory)
    tag = f"land-{controller}-{mode}-{trajectory}-{source}-{seed}"
    cfg = LinkConfig(port="", status=False, log=workdir / f"{tag}.jsonl", mode=mode)
    res, _ = fly_sim(make_controller(controller, veh), traj, veh, workdir, seed=seed,
                     device_args=["--source", source], link=cfg, tag=tag)  # fmt: skip
    truth = [_json.loads(x) for x in (workdir / f"{tag}.truth.jsonl").open() if x.strip()]
    link = [_json.loads(x) for x in res.log.open() if x.startswith('{"k":"event"')]
    r = judge_flight(truth, link, veh.geometry.gear_height_m)
    vz = r["touchdown_m_s"]
    r.update(
        seed=seed,
        reason=res.reason,
        crash=bool(res.crash) or (vz is not None and vz > 2.0) or not r["upright"],
    )
    return r


def _mean(xs: list) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def bench_land(
    controllers: list[str],
    trajectories: list[str],
    sources: list[str],
    seeds: int,
    mode: str = "ground",
    workdir: Path | None = None,
) -> dict[str, Any]:
    """Fly every (controller, trajectory, source, seed); per cell the figures and the goal."""
    from st3m.errors import St3mError
    from st3m.link.onboard import LINK_MODES
    from st3m.simdevice.source_quality import SOURCES

    if seeds < 1:
        raise St3mError(f"--seeds must be >= 1, got {seeds}")
    for s in sources:
        if s not in SOURCES:
            raise St3mError(f"--source is one of {', '.join(SOURCES)}, got {s!r}")
    if mode not in LINK_MODES:
        raise St3mError(f"--mode must be one of {', '.join(LINK_MODES)}, got {mode!r}")
    out: dict[str, Any] = {"seeds": seeds, "mode": mode, "cells": []}
    with tempfile.TemporaryDirectory(prefix="st3m-bench-land-") as tmp:
        wd = workdir or Path(tmp)
        for c in controllers:
            m = mode if c == "st3m" else "ground"  # only the ST3M policy flies on board
            for t in trajectories:
                for s in sources:
                    runs = [_fly_one(c, t, s, m, seed, wd) for seed in range(seeds)]
                    tds = [r["touchdown_m_s"] for r in runs if r["touchdown_m_s"] is not None]
                    cell = {
                        "controller": c,
                        "mode": m,
                        "trajectory": t,
                        "source": s,
                        "crashes": sum(r["crash"] for r in runs),
                        "touchdown_mean_m_s": _mean(tds),
                        "touchdown_max_m_s": max(tds) if tds else None,
                        "contact_to_disarm_mean_s": _mean([r["contact_to_disarm_s"] for r in runs]),
                        "probes_in_air": sum(r["probes_in_air"] for r in runs),
                        "false_landed": sum(r["false_landed"] for r in runs),
                        "by_detector": sum(r["ended"] == "detector" for r in runs),
                        "per_seed": runs,
                    }
                    td = cell["touchdown_max_m_s"]
                    cell["goal_met"] = (
                        cell["crashes"] == 0
                        and cell["false_landed"] == 0
                        and td is not None
                        and td <= TOUCHDOWN_GOAL_M_S
                    )
                    out["cells"].append(cell)
    return out


def land(
    json: JsonOpt = False,
    controller: Annotated[
        list[str] | None, typer.Option("--controller", help="Controller (repeatable): pid, st3m.")
    ] = None,
    trajectory: Annotated[
        list[str] | None, typer.Option("--trajectory", help="Trajectory ending on the ground (repeatable).")
    ] = None,
    source_names: Annotated[
        list[str] | None, typer.Option("--source", help="Source (repeatable): truth, gps, rtk, mocap.")
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", help="Seeds per cell (device IMU noise and source).")] = 5,
    mode: Annotated[str, typer.Option("--mode", help="ST3M's link mode: ground or onboard.")] = "ground",
    keep: Annotated[Path | None, typer.Option("--keep", help="Keep the flight and truth logs here.")] = None,
) -> None:
    """Touchdown speed, contact-to-disarm time and false land detections over the sim-device, per source."""
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
    res = bench_land(controller or ["pid", "st3m"], trajectory or ["transition", "climb-turn"],
                     source_names or ["truth", "gps"], seeds, mode, keep)  # fmt: skip
    if json:
        print_json(res)
        return
    c = console()
    c.print(f"st3m bench land: sim-device --speed max, {res['seeds']} seed(s), figures from the truth log; "
            f"goal: no crash, no false landed, touchdown <= {TOUCHDOWN_GOAL_M_S} m/s")  # fmt: skip
    head = (f"{'controller':10s} {'mode':7s} {'trajectory':11s} {'source':6s} {'crash':>5s} "
            f"{'td mean/max m/s':>16s} {'contact->disarm s':>17s} {'probes in air':>13s} "
            f"{'false landed':>12s} {'by detector':>11s}  goal")  # fmt: skip
    c.print(head)
    for r in res["cells"]:
        td = r["touchdown_max_m_s"]
        tds = "-" if td is None else f"{r['touchdown_mean_m_s']:.2f}/{td:.2f}"
        cd = r["contact_to_disarm_mean_s"]
        row = (f"{r['controller']:10s} {r['mode']:7s} {r['trajectory']:11s} {r['source']:6s} "
               f"{r['crashes']:5d} {tds:>16s} {'-' if cd is None else f'{cd:.2f}':>17s} "
               f"{r['probes_in_air']:13d} {r['false_landed']:12d} "
               f"{r['by_detector']:>9d}/{len(r['per_seed'])}  "
               f"{'ok' if r['goal_met'] else 'MISS'}")  # fmt: skip
        c.print(row)
