"""``st3m bench source``: flights through the sim-device on each position source, judged by the truth.

Each flight is :func:`st3m.link.session.fly_sim`: a ``st3m sim-device
--speed max --source S --seed N`` child and the ground station with the
navigation filter (``--attitude aided``), the same path as the link tests.
The figures come from the device's truth log, never the ground station's
estimate:

* ``crash``: the ground station's crash judgement (:mod:`st3m.flight.crash`
  on its estimate) or a hard touchdown in the truth (> 2 m/s);
* ``touchdown_m_s``: the truth's descent speed at the first ground contact
  after the flight (:func:`st3m.link.land_bench.truth_touchdown`);
* ``track_mean_m`` / ``track_max_m``: the distance between the TRUE position
  and the reference the ground station flew to (each FLY tick's ``ref``,
  matched to the truth record of the same vehicle time);
* ``att_rms_deg`` / ``att_max_deg`` (and ``tilt_rms_deg``, ``yaw_rms_deg``):
  the angle between the attitude the controllers flew on (each FLY tick's
  ``quat``: the navigation filter's) and the TRUE attitude at the same vehicle
  time; tilt is the angle between the body z axes, yaw the heading difference.

``truth`` is the ideal-position baseline of each controller and trajectory.
Goals (issue 22): a GPS-class source (``gps``, ``rtk``): no crash, touchdown
<= 1.5 m/s, mean tracking error <= 1.5 x the source's horizontal sigma + the
ideal's; ``mocap``: mean tracking error <= 1.1 x the ideal's.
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

__all__ = ["bench_source", "source", "judge", "truth_attitude", "truth_tracking"]

TOUCHDOWN_GOAL_M_S = 1.5
GPS_SIGMA_FACTOR = 1.5
MOCAP_FACTOR = 1.1
ATT_RMS_GOAL_DEG = 2.0  # issue 22: the filter's attitude error within 2 deg RMS through the transition


def truth_tracking(link_log: Path, truth_log: Path) -> tuple[float, float, int]:
    """(mean, max m, ticks) of |true position - reference| over the FLY ticks of a flight."""
    truth: dict[int, list[float]] = {}
    with truth_log.open() as f:
        for line in f:
            if line.startswith('{"k":"tel"'):
                r = _json.loads(line)
                truth[int(r["t_us"]) & 0xFFFFFFFF] = r["pos"]
    err = []
    with link_log.open() as f:
        for line in f:
            if not line.startswith('{"k":"tick"'):
                continue
            r = _json.loads(line)
            p = truth.get(int(r["t_us"]))
            if r.get("phase") == "fly" and p is not None and r.get("ref") is not None:
                err.append(float(np.linalg.norm(np.asarray(p) - np.asarray(r["ref"]))))
    if not err:
        return math.nan, math.nan, 0
    return float(np.mean(err)), float(np.max(err)), len(err)


def _down(q) -> np.ndarray:
    """Body z axis in NED of q = (w, x, y, z) body -> NED."""
    w, x, y, z = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def attitude_errors(q_est, q_true) -> tuple[float, float, float]:
    """(total, tilt, yaw) angle between two attitudes q = (w, x, y, z) body -> NED, rad."""
    a = np.asarray(q_est, dtype=float)
    b = np.asarray(q_true, dtype=float)
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    total = 2.0 * math.acos(min(1.0, abs(float(np.dot(a, b)))))
    tilt = math.acos(max(-1.0, min(1.0, float(np.dot(_down(a), _down(b))))))
    yaw = abs((_yaw(a) - _yaw(b) + math.pi) % (2 * math.pi) - math.pi)
    return total, tilt, yaw


def truth_attitude(link_log: Path, truth_log: Path) -> dict[str, float]:
    """RMS and max attitude error (deg) of the FLY ticks' attitude against the truth's (module docstring)."""
    truth: dict[int, list[float]] = {}
    with truth_log.open() as f:
        for line in f:
            if line.startswith('{"k":"tel"'):
                r = _json.loads(line)
                truth[int(r["t_us"]) & 0xFFFFFFFF] = r["quat"]
    errs = []
    with link_log.open() as f:
        for line in f:
            if not line.startswith('{"k":"tick"'):
                continue
            r = _json.loads(line)
            q = truth.get(int(r["t_us"]))
            if r.get("phase") == "fly" and q is not None and r.get("quat") is not None:
                errs.append(attitude_errors(r["quat"], q))
    if not errs:
        nan = math.nan
        return {"att_rms_deg": nan, "att_max_deg": nan, "tilt_rms_deg": nan, "tilt_max_deg": nan,
                "yaw_rms_deg": nan}  # fmt: skip
    e = np.degrees(np.array(errs))
    rms = np.sqrt(np.mean(e**2, axis=0))
    return {
        "att_rms_deg": float(rms[0]),
        "att_max_deg": float(e[:, 0].max()),
        "tilt_rms_deg": float(rms[1]),
        "tilt_max_deg": float(e[:, 1].max()),
        "yaw_rms_deg": float(rms[2]),
    }


def _fly_one(
    controller: str, trajectory: str, source: str, seed: int, workdir: Path, sensors: tuple[str, ...] = ()
) -> dict[str, Any]:
    from st3m.control.factory import make_controller
    from st3m.link.land_bench import truth_touchdown
    from st3m.link.loop import LinkConfig
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    traj = load_trajectory(trajectory)
    tag = "-".join([controller, trajectory, source, *(s.strip("-") for s in sensors), str(seed)])
    cfg = LinkConfig(port="", status=False, log=workdir / f"{tag}.jsonl")
    res, dev = fly_sim(make_controller(controller, veh), traj, veh, workdir, seed=seed,
                       device_args=["--source", source, *sensors], link=cfg, tag=tag)  # fmt: skip
    truth_log = workdir / f"{tag}.truth.jsonl"
    mean, mx, n = truth_tracking(res.log, truth_log)
    att = truth_attitude(res.log, truth_log)
    truth = [_json.loads(line) for line in truth_log.open()]
    td = truth_touchdown(truth, veh.geometry.gear_height_m, after_us=1)
    vz = td["vz"]
    crashed = bool(res.crash) or (vz is not None and vz > 2.0) or not td["upright"]
    return {
        "seed": seed,
        "reason": res.reason,
        "crash": crashed,
        "crash_reason": res.crash or "",
        "touchdown_m_s": vz,
        "track_mean_m": mean,
        "track_max_m": mx,
        "ticks": n,
        "final_state": td["final_state"],
        **att,
    }


def judge(source: str, sigma_h_m: float, agg: dict[str, Any], ideal_mean_m: float) -> dict[str, Any]:
    """Each goal of ``source`` (module docstring) -> {goal: (limit, measured, met)}."""
    goals: dict[str, Any] = {}
    td = agg["touchdown_max_m_s"]
    if source in ("gps", "rtk"):
        lim = GPS_SIGMA_FACTOR * sigma_h_m + ideal_mean_m
        goals["no_crash"] = (0, agg["crashes"], agg["crashes"] == 0)
        goals["touchdown_m_s"] = (TOUCHDOWN_GOAL_M_S, td, td is not None and td <= TOUCHDOWN_GOAL_M_S)
        goals["track_mean_m"] = (lim, agg["track_mean_m"], agg["track_mean_m"] <= lim)
        goals["att_rms_deg"] = (ATT_RMS_GOAL_DEG, agg["att_rms_deg"], agg["att_rms_deg"] <= ATT_RMS_GOAL_DEG)
    elif source == "mocap":
        lim = MOCAP_FACTOR * ideal_mean_m
        goals["no_crash"] = (0, agg["crashes"], agg["crashes"] == 0)
        goals["track_mean_m"] = (lim, agg["track_mean_m"], agg["track_mean_m"] <= lim)
        goals["att_rms_deg"] = (ATT_RMS_GOAL_DEG, agg["att_rms_deg"], agg["att_rms_deg"] <= ATT_RMS_GOAL_DEG)
    return goals


def bench_source(
    controllers: list[str],
    trajectories: list[str],
    sources: list[str],
    seeds: int,
    workdir: Path | None = None,
    sensors: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Fly every (controller, trajectory, source, seed); per cell the mean figures and the goals.

    ``sensors``: sim-device flags of the height sensors fitted on every flight but the
    ideal baseline (``--baro``, ``--rangefinder``)."""
    from st3m.errors import St3mError
    from st3m.simdevice.source_quality import SOURCES, preset

    if seeds < 1:
        raise St3mError(f"--seeds must be >= 1, got {seeds}")
    for s in sources:
        if s not in SOURCES:
            raise St3mError(f"--source is one of {', '.join(SOURCES)}, got {s!r}")
    if "truth" not in sources and any(s != "truth" for s in sources):
        sources = ["truth", *sources]  # the ideal baseline every goal is measured against
    out: dict[str, Any] = {"seeds": seeds, "cells": []}
    with tempfile.TemporaryDirectory(prefix="st3m-bench-source-") as tmp:
        wd = workdir or Path(tmp)
        for c in controllers:
            for t in trajectories:
                ideal = None
                for s in sources:
                    fit = () if s == "truth" else sensors
                    runs = [_fly_one(c, t, s, seed, wd, fit) for seed in range(seeds)]
                    tds = [r["touchdown_m_s"] for r in runs if r["touchdown_m_s"] is not None]
                    agg = {
                        "controller": c,
                        "trajectory": t,
                        "source": s,
                        "sensors": list(fit),
                        "crashes": sum(r["crash"] for r in runs),
                        "touchdown_mean_m_s": float(np.mean(tds)) if tds else None,
                        "touchdown_max_m_s": float(np.max(tds)) if tds else None,
                        "track_mean_m": float(np.mean([r["track_mean_m"] for r in runs])),
                        "track_max_m": float(np.max([r["track_max_m"] for r in runs])),
                        "att_rms_deg": float(np.sqrt(np.mean([r["att_rms_deg"] ** 2 for r in runs]))),
                        "att_max_deg": float(np.max([r["att_max_deg"] for r in runs])),
                        "tilt_rms_deg": float(np.sqrt(np.mean([r["tilt_rms_deg"] ** 2 for r in runs]))),
                        "yaw_rms_deg": float(np.sqrt(np.mean([r["yaw_rms_deg"] ** 2 for r in runs]))),
                        "per_seed": runs,
                    }
                    if s == "truth":
                        ideal = agg["track_mean_m"]
                    else:
                        agg["goals"] = judge(
                            s, preset(s).sigma_h_m, agg, ideal if ideal is not None else math.nan
                        )
                    out["cells"].append(agg)
    return out


def source(
    json: JsonOpt = False,
    controller: Annotated[
        list[str] | None, typer.Option("--controller", help="Controller (repeatable): pid, st3m.")
    ] = None,
    trajectory: Annotated[
        list[str] | None, typer.Option("--trajectory", help="Trajectory (repeatable).")
    ] = None,
    source_names: Annotated[
        list[str] | None,
        typer.Option("--source", help="Source (repeatable): truth, gps, rtk, mocap (truth is always flown)."),
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", help="Seeds per cell (device IMU noise and source).")] = 5,
    keep: Annotated[Path | None, typer.Option("--keep", help="Keep the flight and truth logs here.")] = None,
    baro: Annotated[
        bool, typer.Option("--baro", help="Fit the sim-device's barometer (not on truth).")
    ] = False,
    rangefinder: Annotated[
        bool, typer.Option("--rangefinder", help="Fit the sim-device's range finder (not on truth).")
    ] = False,
) -> None:
    """Fly each controller and trajectory over the sim-device on each position source; truth-judged goals."""
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
    fit = tuple(f for f, on in (("--baro", baro), ("--rangefinder", rangefinder)) if on)
    res = bench_source(controller or ["pid", "st3m"], trajectory or ["transition", "climb-turn"],
                       source_names or ["truth", "gps", "rtk", "mocap"], seeds, keep, fit)  # fmt: skip
    if json:
        print_json(res)
        return
    c = console()
    c.print(f"st3m bench source: sim-device --speed max, ground station with st3m_nav, "
            f"{res['seeds']} seed(s); figures from the truth log")  # fmt: skip
    c.print(f"{'controller':10s} {'trajectory':11s} {'source':6s} {'crash':>5s} {'td mean/max m/s':>16s} "
            f"{'track mean/max m':>17s} {'att RMS/max deg':>16s} {'tilt/yaw RMS':>13s}  goals")  # fmt: skip
    for r in res["cells"]:
        td = r["touchdown_max_m_s"]
        tds = "-" if td is None else f"{r['touchdown_mean_m_s']:.2f}/{td:.2f}"
        goals = r.get("goals", {})
        gtxt = ", ".join(
            f"{k} {'ok' if met else 'MISS'} ({got if got is None else round(got, 3)} vs {round(lim, 3)})"
            for k, (lim, got, met) in goals.items()
        )
        c.print(f"{r['controller']:10s} {r['trajectory']:11s} {r['source']:6s} {r['crashes']:5d} {tds:>16s} "
                f"{r['track_mean_m']:8.3f}/{r['track_max_m']:8.3f} "
                f"{r['att_rms_deg']:7.2f}/{r['att_max_deg']:7.2f} "
                f"{r['tilt_rms_deg']:6.2f}/{r['yaw_rms_deg']:6.2f}  {gtxt or 'ideal baseline'}")  # fmt: skip
